"""No setting is accepted and ignored: every field of ScenarioConfig and of HAPPOConfig, changed on its
own from its default, either changes what a short run computes or is refused with a message that
names what takes effect instead."""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np
import pytest

from mcs.agents.happo import HAPPOConfig, ignored_settings
from mcs.agents.train import TrainingRun
from mcs.envs.evaluate import RandomPolicy
from mcs.envs.vector_env import VectorUAVMCS
from mcs.model.config import ScenarioConfig

# small, and rough enough that every constraint and every penalty is met in a random episode:
# UAVs that reach their top speed, leave the small area, come close and run out of energy
ROUGH = ScenarioConfig(
    num_users=3,
    num_uavs=2,
    num_slots=20,
    area_x_m=200.0,
    area_y_m=200.0,
    uav_energy_budget_j=(150.0, 200.0),
    max_speed_mps=5.0,
)
TINY = ScenarioConfig(num_users=3, num_uavs=2, num_slots=5)


def _scenario_alternative(name: str, value):
    if isinstance(value, bool):
        return not value
    if isinstance(value, str):
        return {"objective": "paper"}[value]
    if isinstance(value, tuple):
        return (value[0] * 0.9, value[1] * 0.95)
    if isinstance(value, int):
        return value + 1
    return {"energy_tolerance_j": 0.05}.get(name, value * 1.2)


def _episode_digest(cfg: ScenarioConfig) -> str:
    """Everything a random episode shows: states, observations, rewards and every info array."""
    env = VectorUAVMCS(cfg, num_envs=4, seed=3)
    user_obs, uav_obs = env.reset(seed=3)
    policy = RandomPolicy(cfg, seed=1)
    digest = hashlib.sha1()
    for _ in range(cfg.num_slots):
        digest.update(env.state().tobytes())
        step = env.step(*policy.act(user_obs, uav_obs))
        user_obs, uav_obs = step.user_obs, step.uav_obs
        for array in (step.user_rewards, step.uav_rewards, user_obs, uav_obs):
            digest.update(np.asarray(array).tobytes())
        for key, value in sorted(step.info.items()):
            for part in sorted(value.items()) if isinstance(value, dict) else [(key, value)]:
                digest.update(np.asarray(part[1]).tobytes())
    return digest.hexdigest()


@pytest.mark.parametrize("name", [f.name for f in dataclasses.fields(ScenarioConfig)])
def test_every_scenario_field_changes_the_episode(name):
    changed = ROUGH.replace(**{name: _scenario_alternative(name, getattr(ROUGH, name))})
    assert _episode_digest(changed) != _episode_digest(ROUGH), f"ScenarioConfig.{name} changed nothing"


# one valid value other than the default for every field of HAPPOConfig
TRAINER_ALTERNATIVES = {
    "actor_kind": "mlp",
    "actor_overrides": {"cnn_channels": (2,), "std_init_logit": -1.0},
    "share_actor_types": (),
    "agent_one_hot": True,
    "actor_relative_features": False,
    "critic": "shared",
    "critic_hidden": (16, 16),
    "value_norm": False,
    "value_norm_beta": 0.9,
    "num_envs": 2,
    "rollout_length": 3,
    "normalize_obs": False,
    "obs_clip": 0.1,
    "gamma": 0.5,
    "gae_lambda": 0.5,
    "bootstrap_truncation": True,
    "actor_lr": 1e-2,
    "per_type": {},
    "critic_lr": 1e-2,
    "adam_eps": 1e-1,
    "ppo_epochs": 1,
    "critic_epochs": 1,
    "num_minibatches": 2,
    "clip_eps": 0.001,
    "entropy_coef": 0.1,
    "max_grad_norm": 1e-3,
    "normalize_advantages": False,
    "sequential_correction": False,
}
# ... and for every setting of every agent type of per_type, changed on its own
PER_TYPE_ALTERNATIVES = {
    "per_type.user.gamma": 0.5,
    "per_type.uav.gamma": 0.5,
    "per_type.user.actor_lr": 1e-2,
    "per_type.uav.actor_lr": 1e-2,
}
# the environment's agent types (user, uav) each have their own value, so the general one applies to none
REFUSED = {
    "gamma": "per_type.uav.gamma = 0.9, per_type.user.gamma = 0.0 take effect",
    "actor_lr": "per_type.uav.actor_lr = 0.0001, per_type.user.actor_lr = 0.001 take effect",
}


def _training_digest(**changes) -> str:
    run = TrainingRun("ckan-happo", TINY, episodes=8, seed=0, num_envs=changes.pop("num_envs", 4), **changes)
    while not run.finished:
        run.step()
    digest = hashlib.sha1()
    for actors in run.trainer.policy.actors.values():
        for _, tensor in sorted(actors.state_dict().items()):
            digest.update(tensor.detach().numpy().tobytes())
    for _, curve in sorted(run.curves().items()):
        digest.update(np.asarray(curve).tobytes())
    return digest.hexdigest()


@pytest.fixture(scope="module")
def default_training() -> str:
    return _training_digest()


def test_the_alternatives_cover_every_trainer_field():
    assert set(TRAINER_ALTERNATIVES) == {f.name for f in dataclasses.fields(HAPPOConfig)}
    default = HAPPOConfig().per_type
    assert set(PER_TYPE_ALTERNATIVES) == {f"per_type.{t}.{s}" for t in default for s in default[t]}


@pytest.mark.parametrize("name", sorted(TRAINER_ALTERNATIVES) + sorted(PER_TYPE_ALTERNATIVES))
def test_every_trainer_field_changes_the_run_or_is_refused(name, default_training):
    value = {**TRAINER_ALTERNATIVES, **PER_TYPE_ALTERNATIVES}[name]
    if name in REFUSED:
        with pytest.raises(ValueError, match=f"HAPPOConfig.{name} = {value} has no effect .*{REFUSED[name]}"):
            _training_digest(**{name: value})
    else:
        assert _training_digest(**{name: value}) != default_training, f"HAPPOConfig.{name} changed nothing"


def test_consistent_presets_and_other_agent_types_are_not_refused():
    groups = ["user", "uav"]
    assert ignored_settings(HAPPOConfig.harl(), groups) == []  # actor_lr equals the per-type values
    assert ignored_settings(HAPPOConfig(gamma=0.5), ["agent[3x2]"]) == []  # a type with no own field
    shared = ignored_settings(HAPPOConfig(critic="shared").with_type_settings("uav", gamma=0.5), groups)
    assert shared == [
        "HAPPOConfig.per_type.uav.gamma = 0.5 has no effect with critic='shared': the shared critic "
        "discounts with gamma = 0.99"
    ]
    # the default's entries for the book's types do nothing elsewhere, and are no mistake there ...
    assert ignored_settings(HAPPOConfig(), ["agent", "adversary"]) == []
    # ... but a changed or added entry for a type the environment lacks is
    for config in (
        HAPPOConfig().with_type_settings("user", gamma=0.5),
        HAPPOConfig(per_type={"scout": {"gamma": 0.0}}),
    ):
        missing = "user" if "scout" not in config.per_type else "scout"
        assert ignored_settings(config, ["agent"]) == [
            f"HAPPOConfig.per_type names agent type(s) ['{missing}'] that the environment lacks: "
            "its agent types are ['agent']"
        ]
    alone = ignored_settings(HAPPOConfig(share_actor_types=(), agent_one_hot=True), groups)
    assert alone and "agent_one_hot" in alone[0]
    assert ignored_settings(HAPPOConfig(value_norm=False, value_norm_beta=0.9), groups) == [
        "HAPPOConfig.value_norm_beta has no effect with value_norm=False"
    ]
