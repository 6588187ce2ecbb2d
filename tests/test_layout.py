"""mcs.model.layout: the one description of the observations, the state and the actions, and its readers."""

import numpy as np
import pytest

from mcs.agents.policy import UserRelativeFeatures, user_input_features
from mcs.agents.train import TrainingRun
from mcs.baselines.sb3 import joint_observation
from mcs.envs.vector_env import VectorUAVMCS
from mcs.model.config import ScenarioConfig
from mcs.model.layout import (
    USER_BUDGET,
    USER_POSITION,
    USER_SENSING_RATE,
    ObsLayout,
    relative_features,
    user_relative_features,
    user_uav_positions,
)

VARIANTS = [
    ScenarioConfig(num_users=3, num_uavs=2),
    ScenarioConfig(num_users=4, num_uavs=3, user_relative_features=True, uav_sees_association=True),
    ScenarioConfig(num_users=2, num_uavs=1, state_time_feature=False, user_relative_features=True),
    ScenarioConfig(num_users=5, num_uavs=2, area_y_m=600.0, user_relative_features=True),
]


def stepped(
    cfg: ScenarioConfig, num_envs: int = 2, seed: int = 3
) -> tuple[VectorUAVMCS, np.ndarray, np.ndarray]:
    """An environment after one random slot, with that slot's observations."""
    env = VectorUAVMCS(cfg, num_envs=num_envs, seed=seed)
    env.reset()
    rng = np.random.default_rng(seed)
    result = env.step(
        rng.uniform(-1, 1, (num_envs, cfg.num_users, env.user_action_dim)),
        rng.uniform(-1, 1, (num_envs, cfg.num_uavs, env.uav_action_dim)),
    )
    return env, result.user_obs, result.uav_obs


def test_the_paper_layout_by_hand():
    layout = ObsLayout(num_users=20, num_uavs=5, state_time_feature=True)
    assert (layout.user_obs_dim, layout.uav_obs_dim, layout.state_dim) == (20, 76, 20 * 20 + 5 * 76 + 1)
    assert (layout.user_action_dim, layout.uav_action_dim) == (7, 43)
    assert layout.user_uavs == slice(5, 20) and layout.user_relative == slice(20, 20)
    assert layout.uav_others == slice(3, 15) and layout.uav_budget == 15 and layout.uav_users == slice(16, 76)
    assert layout.uav_association == slice(76, 76)
    assert (
        layout.state_users == slice(0, 400)
        and layout.state_uavs == slice(400, 780)
        and layout.state_time == 780
    )
    wide = ObsLayout(20, 5, user_relative_features=True, uav_sees_association=True)
    assert (
        wide.user_relative == slice(20, 35)
        and wide.uav_association == slice(76, 96)
        and wide.state_time is None
    )
    assert ObsLayout(3, 2).uav_bandwidth_weights == slice(3, 6) and ObsLayout(3, 2).uav_cpu_weights == slice(
        6, 9
    )
    compact = ObsLayout(
        20, 5, state_time_feature=True, compact_state=True
    )  # the decisions page's 101 and 781
    assert (compact.state_dim, layout.state_dim) == (4 * 20 + 4 * 5 + 1, 781) == (101, 781)


@pytest.mark.parametrize("cfg", VARIANTS)
def test_the_environment_follows_its_layout(cfg):
    env, user_obs, uav_obs = stepped(cfg)
    layout, X, Y, Z = env.layout, cfg.area_x_m, cfg.area_y_m, cfg.altitude_max_m
    assert layout == ObsLayout.from_config(cfg)
    assert (env.user_obs_dim, env.uav_obs_dim, env.state_dim) == (
        layout.user_obs_dim,
        layout.uav_obs_dim,
        layout.state_dim,
    )
    assert user_obs.shape[-1] == layout.user_obs_dim and uav_obs.shape[-1] == layout.uav_obs_dim
    f32 = np.float32
    np.testing.assert_array_equal(user_obs[..., USER_POSITION], (env.user_position / [X, Y]).astype(f32))
    np.testing.assert_array_equal(
        user_obs[..., USER_BUDGET], (env.user_energy_budget_j / cfg.user_energy_budget_j[1]).astype(f32)
    )
    np.testing.assert_array_equal(
        user_obs[..., USER_SENSING_RATE], (env.sensing_rate_bps / cfg.sensing_rate_bps[1]).astype(f32)
    )
    scaled_uavs = (env.uav_position / [X, Y, Z]).astype(f32)
    np.testing.assert_array_equal(
        user_uav_positions(user_obs, cfg.num_uavs),
        np.broadcast_to(scaled_uavs[:, None], user_obs.shape[:2] + scaled_uavs.shape[1:]),
    )
    full, users, budget = layout.uav_views(uav_obs)
    np.testing.assert_array_equal(full, np.broadcast_to(scaled_uavs[:, None], full.shape))
    np.testing.assert_array_equal(
        users[..., :2],
        np.broadcast_to((env.user_position / [X, Y]).astype(f32)[:, None], users[..., :2].shape),
    )
    np.testing.assert_array_equal(budget, (env.uav_energy_budget_j / cfg.uav_energy_budget_j[1]).astype(f32))
    if cfg.uav_sees_association:
        flags = uav_obs[..., layout.uav_association]
        np.testing.assert_array_equal(
            flags, env.association[:, None, :] == np.arange(cfg.num_uavs)[None, :, None]
        )


@pytest.mark.parametrize("cfg", VARIANTS)
def test_state_and_joint_observation_follow_the_layout(cfg):
    env, user_obs, uav_obs = stepped(cfg)
    state = env.state()
    layout = env.layout
    np.testing.assert_array_equal(state[:, layout.state_users], user_obs.reshape(2, -1))
    np.testing.assert_array_equal(state[:, layout.state_uavs], uav_obs.reshape(2, -1))
    if layout.state_time is not None:
        np.testing.assert_array_equal(state[:, layout.state_time], np.float32(1 / cfg.num_slots))
    np.testing.assert_array_equal(joint_observation(user_obs, uav_obs, env.slot, cfg), state)


@pytest.mark.parametrize("cfg", [c.replace(compact_state=True) for c in VARIANTS])
def test_the_compact_state_holds_every_agents_own_quantities_once(cfg):
    env, user_obs, uav_obs = stepped(cfg)
    state, layout, K, U = env.state(), env.layout, cfg.num_users, cfg.num_uavs
    flags = K if cfg.uav_sees_association else 0
    assert layout.state_dim == 4 * K + (4 + flags) * U + cfg.state_time_feature == state.shape[1]
    X, Y, Z = cfg.area_x_m, cfg.area_y_m, cfg.altitude_max_m
    users = state[:, layout.state_users].reshape(2, K, 4)
    np.testing.assert_array_equal(users[..., :2], (env.user_position / [X, Y]).astype(np.float32))
    np.testing.assert_array_equal(users[..., 2], user_obs[..., USER_BUDGET])
    np.testing.assert_array_equal(users[..., 3], user_obs[..., USER_SENSING_RATE])
    uavs = state[:, layout.state_uavs].reshape(2, U, 4 + flags)
    np.testing.assert_array_equal(uavs[..., :3], (env.uav_position / [X, Y, Z]).astype(np.float32))
    np.testing.assert_array_equal(uavs[..., 3], uav_obs[..., layout.uav_budget])
    np.testing.assert_array_equal(uavs[..., 4:], uav_obs[..., layout.uav_association])
    # every observation is rebuilt from it: the users' view of the UAVs and the UAVs' view of the users
    np.testing.assert_array_equal(
        user_uav_positions(user_obs, U), np.broadcast_to(uavs[:, None, :, :3], (2, K, U, 3))
    )
    np.testing.assert_array_equal(
        layout.uav_views(uav_obs)[1][..., :2], np.broadcast_to(users[:, None, :, :2], (2, U, K, 2))
    )
    np.testing.assert_array_equal(joint_observation(user_obs, uav_obs, env.slot, cfg), state)


def test_the_trainer_reads_the_compact_state():
    cfg = ScenarioConfig(num_users=4, num_uavs=2, num_slots=4, compact_state=True)
    run = TrainingRun("mlp-happo", cfg, episodes=4, num_envs=2)
    run.step()
    assert run.trainer.buffer.states.shape[-1] == 4 * 4 + 4 * 2 + 1 == run.trainer.critic.state_dim
    assert np.isfinite(run.result().curves["processed_mbit"]).all()


@pytest.mark.parametrize("cfg", [c for c in VARIANTS if c.user_relative_features])
def test_policy_side_features_equal_the_environment_side_ones(cfg):
    """Same K, U and positions: the features a policy appends to the paper's observation are the
    very numbers the environment appends (identical arrays, not merely close)."""
    env, user_obs, _ = stepped(cfg, num_envs=3)
    layout = env.layout
    paper_obs = user_obs[..., : layout.user_relative.start]
    from_policy = UserRelativeFeatures(cfg.num_uavs, cfg.area_y_m / cfg.area_x_m)(paper_obs)
    assert from_policy.dtype == user_obs.dtype == np.float32
    np.testing.assert_array_equal(from_policy, user_obs)
    # and both are the offsets and the horizontal distance, up to float32 rounding
    X, Y = cfg.area_x_m, cfg.area_y_m
    dx = env.uav_position[:, None, :, 0] - env.user_position[:, :, None, 0]
    dy = env.uav_position[:, None, :, 1] - env.user_position[:, :, None, 1]
    exact = np.stack([dx / X, dy / Y, np.hypot(dx, dy) / X], axis=-1).reshape(user_obs.shape[:2] + (-1,))
    np.testing.assert_allclose(user_obs[..., layout.user_relative], exact, rtol=1e-6, atol=2e-7)


def test_relative_features_by_hand():
    user = np.array([0.25, 0.5], dtype=np.float32)
    uavs = np.array([[0.25, 0.5], [1.0, 0.0]], dtype=np.float32)
    rel = relative_features(user, uavs, aspect=2.0)
    assert rel.dtype == np.float32
    np.testing.assert_array_equal(rel[0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(rel[1], [0.75, -0.5, np.hypot(0.75, 1.0)], rtol=1e-7)
    obs = np.concatenate([user, [0.0, 0.3, 0.4], [0.25, 0.5, 0.9, 1.0, 0.0, 0.2]]).astype(np.float32)
    np.testing.assert_array_equal(user_relative_features(obs, 2, 2.0), rel.reshape(6))


def test_one_rule_decides_who_computes_the_users_relative_features():
    paper, with_features = ScenarioConfig(), ScenarioConfig(user_relative_features=True, area_y_m=500.0)
    assert user_input_features(paper, True) == {"user": UserRelativeFeatures(5, 1.0)}
    assert user_input_features(paper, False) == {}
    assert user_input_features(with_features, True) == {}  # the environment computes them
    with pytest.raises(ValueError, match="HAPPOConfig.actor_relative_features=False.*ScenarioConfig"):
        user_input_features(with_features, False)
    with pytest.raises(ValueError, match="HAPPOConfig.actor_relative_features=False"):
        TrainingRun("mlp-happo", with_features, episodes=1, num_envs=1, actor_relative_features=False)


@pytest.mark.parametrize("scenario_flag", [False, True])
def test_the_users_actors_see_the_features_once_whoever_computes_them(scenario_flag):
    cfg = ScenarioConfig(num_users=3, num_uavs=2, num_slots=2, user_relative_features=scenario_flag)
    run = TrainingRun("mlp-happo", cfg, episodes=1, num_envs=2)
    assert (
        run.trainer.policy.actors["user"].obs_dim == ObsLayout(3, 2, user_relative_features=True).user_obs_dim
    )
