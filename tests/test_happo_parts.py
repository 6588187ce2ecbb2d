"""The parts of the HAPPO trainer on their own: the shared critic's advantages, ValueNorm, the
observation normaliser, the per-type settings, and short runs of the configurations the other tests
leave out (the HAPPO authors' preset, no observation normalisation)."""

import numpy as np
import pytest
import torch

from mcs.agents.happo import HAPPOConfig, HAPPOTrainer, TypeSettings, ValueNorm
from mcs.agents.policy import RunningMeanStd
from mcs.envs.multiagent import UAVMCSVecEnv
from mcs.model.config import ScenarioConfig

TINY = ScenarioConfig(num_users=3, num_uavs=2, num_slots=5)


def _trainer(config: HAPPOConfig, seed: int = 0) -> HAPPOTrainer:
    return HAPPOTrainer(UAVMCSVecEnv(TINY, num_envs=config.num_envs, seed=seed), config, seed=seed)


def _advantage_per_agent(trainer: HAPPOTrainer) -> torch.Tensor:
    """(N, agents): the advantage each agent's surrogate sees, blocks in order."""
    advantages, _ = trainer.advantages()
    flat = advantages.reshape(trainer.rollout_length * trainer.env.num_envs, -1)
    return torch.cat([flat[:, block.heads] for block in trainer.blocks], dim=1)


def test_the_shared_critic_gives_every_agent_of_a_step_the_same_advantage():
    trainer = _trainer(HAPPOConfig(actor_kind="mlp", num_envs=4, critic="shared"))
    trainer.collect()
    assert trainer.critic.num_heads == 1 and trainer.gammas.tolist() == pytest.approx([0.99])
    per_agent = _advantage_per_agent(trainer)
    assert per_agent.shape == (4 * TINY.num_slots, TINY.num_users + TINY.num_uavs)
    assert torch.equal(per_agent, per_agent[:, :1].expand_as(per_agent))
    assert per_agent.std() > 0  # a real advantage, not a constant

    separate = _trainer(HAPPOConfig(actor_kind="mlp", num_envs=4))  # per-agent critics, for contrast
    separate.collect()
    per_agent = _advantage_per_agent(separate)
    assert (per_agent - per_agent[:, :1]).abs().max() > 1e-3


def test_value_norm_round_trip_and_state_dict():
    rng = np.random.default_rng(0)
    batch = torch.from_numpy(rng.normal([5.0, -3.0, 100.0], [2.0, 0.5, 30.0], size=(200, 3))).float()
    norm = ValueNorm(3, beta=0.99)
    norm.update(batch)
    normalized = norm.normalize(batch)
    # one update: the debiased averages are the batch's own mean and mean square
    torch.testing.assert_close(normalized.mean(0), torch.zeros(3), atol=1e-4, rtol=0)
    torch.testing.assert_close(normalized.std(0, unbiased=False), torch.ones(3), atol=1e-4, rtol=0)
    torch.testing.assert_close(norm.denormalize(normalized), batch, atol=1e-4, rtol=1e-5)

    norm.update(batch * 2.0)
    copy = ValueNorm(3, beta=0.99)
    copy.load_state_dict(norm.state_dict())
    for got, want in zip(copy.mean_var(), norm.mean_var(), strict=True):
        assert torch.equal(got, want)
    assert torch.equal(copy.normalize(batch), norm.normalize(batch))
    norm.update(batch)  # the copy holds its own tensors
    assert not torch.equal(copy.mean_var()[0], norm.mean_var()[0])


def test_running_mean_std_equals_numpy_over_the_concatenated_batches():
    rng = np.random.default_rng(1)
    batches = [rng.normal(3.0, 2.0, size=(n, 4)) for n in (7, 30, 1)] + [
        rng.normal(-1.0, 5.0, size=(2, 5, 4))
    ]
    stats = RunningMeanStd(4)
    for batch in batches:
        stats.update(batch)
    everything = np.concatenate([b.reshape(-1, 4) for b in batches])
    # the prior (mean 0, variance 1, pseudo-count 1e-4) moves the result by about 1e-4 / 48
    np.testing.assert_allclose(stats.mean, everything.mean(axis=0), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(stats.var, everything.var(axis=0), rtol=1e-5, atol=1e-5)
    assert stats.count == pytest.approx(len(everything) + 1e-4)


def test_type_settings_come_from_per_type_and_reach_the_optimisers():
    config = HAPPOConfig(
        actor_kind="mlp",
        num_envs=2,
        per_type={"user": {"actor_lr": 2e-3, "gamma": 0.0}, "uav": {"actor_lr": 3e-4, "gamma": 0.8}},
    )
    settings = config.type_settings(["user", "uav", "agent"])
    assert settings == {
        "user": TypeSettings(actor_lr=2e-3, gamma=0.0),
        "uav": TypeSettings(actor_lr=3e-4, gamma=0.8),
        "agent": TypeSettings(actor_lr=1e-3, gamma=0.99),
    }  # a type without an entry: the plain ones
    trainer = _trainer(config)
    assert {(b.group, b.optimizer.param_groups[0]["lr"]) for b in trainer.blocks} == {
        ("user", 2e-3),
        ("uav", 3e-4),
    }
    assert trainer.gammas.tolist() == pytest.approx([0.0] * TINY.num_users + [0.8] * TINY.num_uavs)


def test_per_type_is_checked_per_setting_and_read_under_every_spelling():
    for per_type, message in [
        ({"uav": {"gamma": 1.5}}, r"HAPPOConfig.per_type.uav.gamma must be a number in \[0, 1\], got 1.5"),
        (
            {"scout": {"actor_lr": 0.0}},
            r"HAPPOConfig.per_type.scout.actor_lr must be a finite number > 0, got 0.0",
        ),
        (
            {"scout": {"lr": 1e-3}},
            r"HAPPOConfig.per_type.scout has no setting\(s\) \['lr'\]: the settings per agent "
            r"type are \['actor_lr', 'gamma'\]",
        ),
        (
            {"scout": 0.5},
            r"HAPPOConfig.per_type.scout must be a dict of settings \(actor_lr, gamma\), got 0.5",
        ),
        ({"scout.x": {}}, r"HAPPOConfig.per_type: an agent type must be a non-empty str"),
        ([("uav", {})], r"HAPPOConfig.per_type must be a dict"),
    ]:
        with pytest.raises(ValueError, match=message):
            HAPPOConfig(per_type=per_type)
    # the presets keep their settings per type: the book's, and one discount and step for all (HARL)
    assert HAPPOConfig().type_settings(["user", "uav"]) == {
        "user": TypeSettings(actor_lr=1e-3, gamma=0.0),
        "uav": TypeSettings(actor_lr=1e-4, gamma=0.9),
    }
    for preset in (HAPPOConfig.harl(), HAPPOConfig.paper()):
        assert set(preset.type_settings(["user", "uav"]).values()) == {
            TypeSettings(actor_lr=5e-4, gamma=0.99)
        }
    # one setting by name: per_type.<type>.<setting>, or the older flat name; the other entries stay
    config = HAPPOConfig()
    one = config.replace(**{"per_type.uav.actor_lr": 3e-5})
    assert one == config.replace(actor_lr_uavs=3e-5) == config.with_type_settings("uav", actor_lr=3e-5)
    assert one.per_type == {"user": {"actor_lr": 1e-3, "gamma": 0.0}, "uav": {"actor_lr": 3e-5, "gamma": 0.9}}
    assert config.replace(**{"per_type.scout.gamma": 0.0}).per_type["scout"] == {"gamma": 0.0}
    with pytest.raises(
        ValueError, match="gamma_users and per_type.user.gamma both set the gamma of agent type 'user'"
    ):
        config.replace(gamma_users=0.1, **{"per_type.user.gamma": 0.2})
    with pytest.raises(ValueError, match="per_type and gamma_users both set the gamma of agent type 'user'"):
        config.replace(per_type={"user": {"gamma": 0.3}}, gamma_users=0.1)
    with pytest.raises(ValueError, match=r"per_type.<agent type>.<setting>"):
        config.replace(**{"per_type.uav": 0.5})
    # a configuration written with the older flat names (the records before per_type) reads back the same
    old = {k: v for k, v in config.to_dict().items() if k != "per_type"}
    old.update(gamma_users=0.0, gamma_uavs=0.9, actor_lr_users=1e-3, actor_lr_uavs=3e-5)
    assert HAPPOConfig.from_dict(old) == one and HAPPOConfig.from_dict(one.to_dict()) == one
    with pytest.raises(ValueError, match=r"HAPPOConfig has no field\(s\) \['gamma_usrs'\]"):
        HAPPOConfig.from_dict({"gamma_usrs": 0.0})


def _actor_parameters(trainer: HAPPOTrainer) -> dict[str, torch.Tensor]:
    return {
        f"{group}.{name}": tensor.detach().clone()
        for group, actors in trainer.policy.actors.items()
        for name, tensor in actors.state_dict().items()
    }


@pytest.mark.parametrize(
    "config",
    [
        HAPPOConfig.harl(actor_kind="mlp", num_envs=4),
        HAPPOConfig(actor_kind="mlp", num_envs=4, normalize_obs=False),
    ],
    ids=["harl", "normalize_obs=False"],
)
def test_a_few_iterations_change_every_actor_parameter(config):
    trainer = _trainer(config)
    before = _actor_parameters(trainer)
    for _ in range(2):
        trainer.train_iteration()
    after = _actor_parameters(trainer)
    assert trainer.iteration == 2 and trainer.episodes_done == 2 * config.num_envs
    assert set(after) == set(before)
    unchanged = [name for name in before if torch.equal(before[name], after[name])]
    assert unchanged == [], unchanged
    assert all(torch.isfinite(t).all() for t in after.values())
    if not config.normalize_obs:
        assert trainer.policy.obs_norm == {} and trainer.state_norm is None


def test_a_configuration_written_under_a_fields_older_name_reads_back_the_same():
    old = HAPPOConfig(actor_relative_features=False).to_dict()
    old["user_relative_features"] = old.pop("actor_relative_features")
    assert HAPPOConfig.from_dict(old) == HAPPOConfig(actor_relative_features=False)
