"""The HAPPO trainer: the sequential update, PPO as its one-agent case, seeding, learning, policies."""

import copy
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).parent))
from toy_envs import TYPED_SPACES, TargetEnv  # noqa: E402

from mcs.agents.happo import HAPPOConfig, HAPPOTrainer, StackedCritics  # noqa: E402
from mcs.agents.policy import load_policy  # noqa: E402
from mcs.agents.train import TrainingRun, make_config, train  # noqa: E402
from mcs.envs.evaluate import evaluate  # noqa: E402
from mcs.envs.multiagent import PettingZooVecEnv, UAVMCSVecEnv  # noqa: E402
from mcs.envs.pettingzoo_env import UAVMCSEnv  # noqa: E402
from mcs.model.config import ScenarioConfig  # noqa: E402

TINY = ScenarioConfig(num_users=3, num_uavs=2, num_slots=5)


def tiny_trainer(seed=0, **changes):
    """Users share one network (one block), 2 UAVs with their own: 3 agent blocks."""
    config = HAPPOConfig(actor_kind="mlp", num_envs=4, **changes).with_type_settings("uav", actor_lr=1e-3)
    return HAPPOTrainer(UAVMCSVecEnv(TINY, num_envs=4, seed=seed), config, seed=seed)


def block_log_ratio(trainer, block):
    """sum over the block's agents of log pi_now(a|o) - log pi_old(a|o) on the stored rollout, (N,)."""
    buf, N = trainer.buffer, trainer.rollout_length * trainer.env.num_envs
    group_actors = trainer.policy.actors[block.group]
    obs = buf.obs[block.group][:, :, block.agents].reshape(N, block.size, -1)
    actions = buf.actions[block.group][:, :, block.agents].reshape(N, block.size, -1)
    old = buf.log_probs[block.group][:, :, block.agents].reshape(N, block.size)
    with torch.no_grad():
        new, _ = group_actors.evaluate_block(block.agents, obs, actions)
    return (new - old).sum(-1)


def test_factor_is_the_product_of_the_earlier_blocks_ratios_without_gradient():
    trainer = tiny_trainer()
    assert [(b.group, b.size) for b in trainer.blocks] == [("user", 3), ("uav", 1), ("uav", 1)]
    trainer.train_iteration()
    order, factors = trainer.last_update["order"], trainer.last_update["factors"]
    assert sorted(order) == [0, 1, 2] and len(factors) == 3
    expected = torch.ones(trainer.rollout_length * trainer.env.num_envs)
    for position, index in enumerate(order):
        factor = factors[position]
        assert not factor.requires_grad and factor.grad_fn is None
        torch.testing.assert_close(factor, expected, rtol=1e-5, atol=1e-6)
        # each block's parameters stay as its own update left them, so its ratio can be recomputed now
        expected = expected * torch.exp(block_log_ratio(trainer, trainer.blocks[index]))
    torch.testing.assert_close(trainer.last_update["final_factor"], expected, rtol=1e-5, atol=1e-6)
    assert torch.equal(factors[0], torch.ones_like(factors[0]))
    assert (factors[2] - 1.0).abs().max() > 1e-3  # the earlier updates really moved the policy


def test_without_the_sequential_correction_every_block_sees_M_equal_one():
    trainer = tiny_trainer(sequential_correction=False)
    trainer.train_iteration()
    factors = trainer.last_update["factors"]
    assert len(factors) == 3
    for factor in factors + [trainer.last_update["final_factor"]]:
        assert torch.equal(factor, torch.ones_like(factor))
    # the blocks really moved, so the correction would have been far from 1
    moved = [block_log_ratio(trainer, block).abs().max() for block in trainer.blocks]
    assert min(moved) > 1e-3


def test_permutation_changes_between_iterations_and_is_seeded():
    def orders(seed):
        trainer = tiny_trainer(seed=seed, ppo_epochs=1, critic_epochs=1)
        result = []
        for _ in range(6):
            trainer.train_iteration()
            result.append(tuple(trainer.last_update["order"]))
        return result

    first = orders(0)
    assert len(set(first)) > 1
    assert orders(0) == first
    assert orders(1) != first


def test_one_agent_happo_is_ppo():
    """One HAPPO update with a single agent equals a minimal clipped-PPO step on the same batch."""
    config = HAPPOConfig(
        actor_kind="mlp",
        num_envs=4,
        rollout_length=10,
        gamma=0.9,
        ppo_epochs=3,
        entropy_coef=0.01,
        actor_lr=3e-3,
        max_grad_norm=0.5,
        actor_relative_features=False,
    )
    env = PettingZooVecEnv(lambda: TargetEnv(agents=("alpha",)), num_envs=4, seed=3)
    trainer = HAPPOTrainer(env, config, seed=3)
    trainer.collect()
    actor = trainer.policy.actors["alpha"].networks[0]
    reference = copy.deepcopy(actor)
    optimizer = torch.optim.Adam(reference.parameters(), lr=3e-3, eps=1e-5)
    buf = trainer.buffer
    obs, actions = buf.obs["alpha"].reshape(40, -1), buf.actions["alpha"].reshape(40, -1)
    old_log_prob = buf.log_probs["alpha"].reshape(40)
    advantages, _ = trainer.advantages()
    adv = advantages.reshape(40)
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    for _ in range(3):  # the PPO clipped objective, written out independently
        dist = torch.distributions.Normal(reference(obs), reference.std())
        log_prob = dist.log_prob(actions).sum(-1)
        ratio = torch.exp(log_prob - old_log_prob)
        surrogate = torch.min(ratio * adv, torch.clamp(ratio, 0.8, 1.2) * adv)
        loss = -surrogate.mean() - 0.01 * dist.entropy().sum(-1).mean()
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(reference.parameters(), 0.5)
        optimizer.step()
    trainer.update()
    assert trainer.last_update["order"] == [0]
    for (name, got), want in zip(actor.named_parameters(), reference.parameters(), strict=True):
        torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-6, msg=name)
    assert not torch.equal(actor.std_logit, torch.ones_like(actor.std_logit))  # the update moved it


def _typed_env() -> PettingZooVecEnv:
    """Four agents of three types with names of their own: scout_0, scout_1, relay_0, base_0."""
    return PettingZooVecEnv(
        lambda: TargetEnv(agents=tuple(TYPED_SPACES), spaces=TYPED_SPACES), num_envs=4, seed=1
    )


def _typed_trainer(**per_type_changes) -> HAPPOTrainer:
    per_type = {
        "scout": {"gamma": 0.0, "actor_lr": 2e-3},
        "relay": {"gamma": 0.5, "actor_lr": 3e-4},
        "base": {"actor_lr": 7e-4},
        **per_type_changes,
    }  # base: the general discount
    config = HAPPOConfig(
        actor_kind="mlp",
        num_envs=4,
        rollout_length=10,
        gamma=0.95,
        actor_lr=1e-3,
        per_type=per_type,
        share_actor_types=("scout",),
        actor_relative_features=False,
    )
    return HAPPOTrainer(_typed_env(), config, seed=1)


def test_settings_per_type_reach_the_agent_types_of_another_environment():
    trainer = _typed_trainer()
    assert [g.name for g in trainer.groups] == ["scout", "relay", "base"]
    # each type's step reaches its blocks' optimisers (the scouts share one network and one block)
    lrs = [(b.group, b.optimizer.param_groups[0]["lr"]) for b in trainer.blocks]
    assert lrs == [("scout", 2e-3), ("relay", 3e-4), ("base", 7e-4)]
    assert trainer.gammas.tolist() == pytest.approx([0.0, 0.0, 0.5, 0.95])  # value heads in agent order
    trainer.collect()
    _, returns = trainer.advantages()
    rewards = trainer.buffer.agent_rewards()
    torch.testing.assert_close(
        returns[..., :2], rewards[..., :2]
    )  # discount 0: a scout's return is its reward
    assert (returns[..., 2:] - rewards[..., 2:]).abs().max() > 0.1  # the others' include later rewards
    # another discount for the relay changes the relay's returns only (same seed, same rollout)
    other = _typed_trainer(relay={"gamma": 0.9, "actor_lr": 3e-4})
    other.collect()
    torch.testing.assert_close(other.buffer.agent_rewards(), rewards, rtol=0, atol=0)
    _, other_returns = other.advantages()
    assert torch.equal(other_returns[..., [0, 1, 3]], returns[..., [0, 1, 3]])
    assert not torch.allclose(other_returns[..., 2], returns[..., 2])
    trainer.update()
    trainer.train_iteration()
    assert [b.optimizer.param_groups[0]["lr"] for b in trainer.blocks] == [2e-3, 3e-4, 7e-4]
    # two rollouts of 10 steps in 4 environments: 16 episodes of 5 steps
    assert all(len(trainer.curves[f"{t}_reward"]) == 16 for t in ("scout", "relay", "base"))
    # the default's entries for the book's users and UAVs do nothing here and are not refused
    HAPPOTrainer(_typed_env(), HAPPOConfig(actor_kind="mlp", num_envs=4, rollout_length=5), seed=0)


def test_settings_for_an_agent_type_the_environment_lacks_are_refused():
    with pytest.raises(
        ValueError,
        match=r"HAPPOConfig.per_type names agent type\(s\) \['ghost'\] that the "
        r"environment lacks: its agent types are \['base', 'relay', 'scout'\]",
    ):
        _typed_trainer(ghost={"gamma": 0.5})
    config = HAPPOConfig(actor_kind="mlp", num_envs=4, rollout_length=5, share_actor_types=("scout", "ghost"))
    with pytest.raises(
        ValueError, match=r"share_actor_types names \['ghost'\], neither an agent type nor a group"
    ):
        HAPPOTrainer(_typed_env(), config, seed=0)


def test_stacked_critics_equal_separate_networks_and_clip_per_head():
    torch.manual_seed(0)
    critics = StackedCritics(3, 6, (5, 4))
    state = torch.randn(7, 6)
    values = critics(state)
    assert values.shape == (7, 3)
    for h in range(3):
        x = state
        for i, (w, b) in enumerate(zip(critics.weights, critics.biases, strict=True)):
            x = x @ w[h] + b[h]
            if i < len(critics.weights) - 1:
                x = torch.relu(x)
        torch.testing.assert_close(values[:, h], x[:, 0])
    (values * torch.tensor([1.0, 100.0, 0.001])).sum().backward()
    norms = critics.clip_grad_norm_per_head(1.0)
    after = sum(p.grad.reshape(3, -1).pow(2).sum(1) for p in critics.parameters()).sqrt()
    assert after.tolist() == pytest.approx([min(n, 1.0) for n in norms.tolist()], rel=1e-4)


def test_same_seed_same_curves_other_seed_other_curves():
    kwargs = {"cfg": TINY, "episodes": 12, "num_envs": 4, "per_type.uav.actor_lr": 1e-3}
    first = train("mlp-happo", seed=5, **kwargs).curves
    again = train("mlp-happo", seed=5, **kwargs).curves
    other = train("mlp-happo", seed=6, **kwargs).curves
    assert set(first) == {"user_reward", "uav_reward", "processed_mbit", "objective_mbit", "violation_rate"}
    assert all(len(v) == 12 for v in first.values())
    for name in first:
        np.testing.assert_array_equal(first[name], again[name])
    assert not np.array_equal(first["processed_mbit"], other["processed_mbit"])


@pytest.mark.slow
def test_toy_heterogeneous_agents_reach_the_optimum():
    env = PettingZooVecEnv(lambda: TargetEnv(), num_envs=8, seed=0)
    assert [(g.name, g.obs_dim, g.act_dim) for g in env.groups] == [("alpha", 3, 2), ("beta", 5, 1)]
    config = HAPPOConfig(
        actor_kind="mlp",
        gamma=0.0,
        actor_lr=3e-3,
        critic_lr=3e-3,
        num_envs=8,
        rollout_length=20,
        actor_relative_features=False,
    )
    trainer = HAPPOTrainer(env, config, seed=0)
    for _ in range(50):
        trainer.train_iteration()
    policy = trainer.snapshot()
    rng = np.random.default_rng(1)
    obs = {
        "alpha": rng.uniform(-1, 1, (500, 1, 3)).astype(np.float32),
        "beta": rng.uniform(-1, 1, (500, 1, 5)).astype(np.float32),
    }
    actions = policy.act_groups(obs)
    toy = TargetEnv()
    for name, untrained_error in (("alpha", 0.213), ("beta", 0.0625)):  # E||target||^2: the error of a = 0
        error = np.mean(np.sum((np.clip(actions[name], -1, 1) - toy.target(name, obs[name])) ** 2, axis=-1))
        assert error < 0.1 * untrained_error, (name, error)


def test_trainer_runs_on_the_pettingzoo_view_of_the_crowdsensing_env():
    env = PettingZooVecEnv(lambda: UAVMCSEnv(TINY), num_envs=2, seed=0)
    assert [(g.name, g.size, g.obs_dim, g.act_dim) for g in env.groups] == [
        ("user", 3, 11, 4),
        ("uav", 2, 16, 9),
    ]
    assert env.state_dim == 3 * 11 + 2 * 16 + 1  # env.state(): observations + slot / N
    trainer = HAPPOTrainer(env, HAPPOConfig(actor_kind="mlp", num_envs=2, rollout_length=5), seed=0)
    trainer.train_iteration()
    trainer.train_iteration()
    assert len(trainer.curves["user_reward"]) == 4  # 2 envs x 2 episodes of 5 slots
    assert np.all(np.isfinite(trainer.curves["uav_reward"]))


def test_save_load_round_trip_gives_identical_actions(tmp_path):
    result = train("ckan-happo", cfg=TINY, episodes=8, num_envs=4, seed=2)
    policy = result.policy
    env = UAVMCSVecEnv(TINY, num_envs=3, seed=9)
    obs, _ = env.reset(seed=9)
    before = policy.act(obs["user"], obs["uav"])
    policy.save(tmp_path / "policy.pt")
    loaded = load_policy(tmp_path / "policy.pt")
    after = loaded.act(obs["user"], obs["uav"])
    for b, a in zip(before, after, strict=True):
        assert b.shape == a.shape
        np.testing.assert_array_equal(b, a)
    assert loaded.meta["algo"] == "ckan-happo" and loaded.meta["config"]["actor_kind"] == "ckan"
    assert loaded.meta["scenario"] == TINY.to_dict()
    assert loaded.num_parameters() == policy.num_parameters()


@pytest.mark.slow
def test_short_ckan_run_on_the_paper_scenario_beats_the_untrained_policy():
    cfg = ScenarioConfig()
    run = TrainingRun("ckan-happo", cfg, episodes=640, seed=0)
    untrained = run.result().policy
    while not run.finished:
        run.step()
    before = evaluate(untrained, cfg, episodes=32)["processed_mbit_mean"]
    after = evaluate(run.result().policy, cfg, episodes=32)["processed_mbit_mean"]
    assert after > 1.15 * before, (before, after)


def test_config_validation_and_presets():
    with pytest.raises(
        ValueError, match=r"HAPPOConfig.per_type.user.gamma must be a number in \[0, 1\], got 1.5"
    ):
        HAPPOConfig(per_type={"user": {"gamma": 1.5}})
    with pytest.raises(ValueError, match="critic"):
        HAPPOConfig(critic="central")
    with pytest.raises(ValueError, match="actor_overrides"):
        HAPPOConfig(actor_overrides={"no_such_field": 1})
    with pytest.raises(ValueError, match="unknown training option"):
        make_config("ckan-happo", learning_rate=1.0)
    with pytest.raises(ValueError, match="algo"):
        make_config("ppo")
    harl = HAPPOConfig.harl()
    assert (
        harl.actor_lr,
        harl.adam_eps,
        harl.clip_eps,
        harl.ppo_epochs,
        harl.gamma,
        harl.gae_lambda,
        harl.entropy_coef,
        harl.max_grad_norm,
        harl.critic,
        harl.value_norm,
    ) == (5e-4, 1e-5, 0.2, 5, 0.99, 0.95, 0.01, 10.0, "shared", True)
    assert HAPPOConfig.paper().critic == "per_agent"
    assert HAPPOConfig.from_dict(HAPPOConfig().to_dict()) == HAPPOConfig()
    assert make_config("cnnmatched-happo").actor_kind == "cnn-kanmatched"


# --------------------------------------------------------------------------- the parts the trainer relies on


def test_running_mean_std_update_equals_the_statistics_of_all_rows():
    from mcs.agents.policy import RunningMeanStd

    rng = np.random.default_rng(3)
    rows = rng.normal(2.0, 3.0, (3, 50, 4))
    stats = RunningMeanStd(4)
    for batch in rows:
        stats.update(batch)
    every = rows.reshape(-1, 4)
    # the pseudo-count 1e-4 of the initial (0, 1) moves the result by about 1e-4 / 150 relative
    np.testing.assert_allclose(stats.mean, every.mean(axis=0), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(stats.var, every.var(axis=0), rtol=1e-5)
    assert stats.count == pytest.approx(150 + 1e-4)
    normalized = stats.normalize(every)
    assert normalized.dtype == np.float32
    np.testing.assert_allclose(normalized.mean(axis=0), 0.0, atol=1e-4)
    np.testing.assert_allclose(normalized.std(axis=0), 1.0, rtol=1e-4)
    again = RunningMeanStd(4)
    again.load_state_dict(stats.state_dict())
    np.testing.assert_array_equal(again.normalize(every), normalized)


def test_value_norm_round_trip_and_debiased_statistics():
    from mcs.agents.happo import ValueNorm

    norm = ValueNorm(2, beta=0.9)
    batch = torch.tensor([[1.0, 10.0], [3.0, 30.0]])
    norm.update(batch)
    mean, var = norm.mean_var()
    # one update, debiased: exactly the batch's mean and (population) variance
    np.testing.assert_allclose(mean.numpy(), [2.0, 20.0], rtol=1e-6)
    np.testing.assert_allclose(var.numpy(), [1.0, 100.0], rtol=1e-5)
    x = torch.tensor([[0.5, -7.0], [4.0, 55.0]])
    np.testing.assert_allclose(norm.denormalize(norm.normalize(x)).numpy(), x.numpy(), rtol=1e-6)
    copy_ = ValueNorm(2, beta=0.9)
    copy_.load_state_dict(norm.state_dict())
    np.testing.assert_array_equal(copy_.normalize(x).numpy(), norm.normalize(x).numpy())


def test_the_shared_critic_gives_every_agent_the_same_advantage():
    trainer = tiny_trainer(critic="shared")
    trainer.train_iteration()  # fills the buffer with one rollout
    advantages, returns = trainer.advantages()
    assert advantages.shape[-1] == 1  # one value head for all agents
    assert all(torch.equal(block.heads, torch.zeros_like(block.heads)) for block in trainer.blocks)
    per_agent = tiny_trainer(critic="per_agent")
    per_agent.train_iteration()
    assert per_agent.advantages()[0].shape[-1] == TINY.num_users + TINY.num_uavs


def test_checkpointing_a_pettingzoo_vec_env_is_refused_naming_the_env():
    """Its environments are arbitrary Python objects: a checkpoint would have to pickle them."""
    env = PettingZooVecEnv(lambda: UAVMCSEnv(TINY), num_envs=2, seed=0)
    for call in (env.state_dict, lambda: env.load_state_dict({})):
        with pytest.raises(NotImplementedError, match="PettingZooVecEnv of UAVMCSEnv cannot be checkpointed"):
            call()
    trainer = HAPPOTrainer(env, HAPPOConfig(actor_kind="mlp", num_envs=2, rollout_length=5), seed=0)
    with pytest.raises(NotImplementedError, match="no pickles"):
        trainer.state_dict()


def test_a_trainer_state_is_tensors_and_plain_values_and_round_trips_exactly(tmp_path):
    """torch.load(weights_only=True) reads the trainer's state (nothing is unpickled as a Python
    object), and a trainer loaded from it goes on exactly as the original."""
    trainer = tiny_trainer(seed=2)
    trainer.train_iteration()
    torch.save(trainer.state_dict(), tmp_path / "state.pt")
    state = torch.load(tmp_path / "state.pt", weights_only=True)
    assert state["env"]["arrays"]["user_position"].dtype == torch.float64
    assert state["numpy_rng"]["bit_generator"] == "PCG64"

    def plain(value) -> bool:
        if isinstance(value, dict):
            return all(isinstance(k, (str, int)) and plain(v) for k, v in value.items())
        if isinstance(value, (list, tuple)):
            return all(plain(v) for v in value)
        return value is None or isinstance(value, (torch.Tensor, str, int, float, bool))

    assert plain(state)
    copy_ = tiny_trainer(seed=2)
    copy_.load_state_dict(state)
    for one in (trainer, copy_):
        one.train_iteration()
    assert copy_.curves == trainer.curves
    for name, actors in trainer.policy.actors.items():
        for (key, a), b in zip(
            actors.state_dict().items(), copy_.policy.actors[name].state_dict().values(), strict=True
        ):
            assert torch.equal(a, b), key
    with pytest.raises(ValueError, match="the trainer state has no numpy_rng"):
        copy_.load_state_dict({k: v for k, v in state.items() if k != "numpy_rng"})


@pytest.mark.parametrize(
    "config",
    [HAPPOConfig.harl(num_envs=4), HAPPOConfig(normalize_obs=False, num_envs=4)],
    ids=["harl-preset", "no-observation-normalisation"],
)
def test_training_with_other_presets_runs_and_learns_finite_curves(config):
    trainer = HAPPOTrainer(UAVMCSVecEnv(TINY, num_envs=4, seed=0), config, seed=0)
    for _ in range(2):
        trainer.train_iteration()
    assert len(trainer.curves["user_reward"]) == 8
    assert all(np.all(np.isfinite(values)) for values in trainer.curves.values())
    assert (trainer.policy.obs_norm == {}) == (trainer.state_norm is None) == (not config.normalize_obs)
