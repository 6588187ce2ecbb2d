"""Tests of mcs.envs.vector_env.VectorUAVMCS: action mapping, constraints, metric, rewards, seeding, errors,
and of the stages of a slot (mcs.model.slot) one by one."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import mcs.model.slot as stages
from mcs.envs.vector_env import VIOLATION_NAMES, XI_EPS, VectorStep, VectorUAVMCS
from mcs.model.channel import large_scale_gain, link_distance, uplink_rate
from mcs.model.computing import local_bits
from mcs.model.config import ScenarioConfig
from mcs.model.energy import flight_power
from mcs.model.layout import ObsLayout
from mcs.model.mobility import gauss_markov_step
from mcs.model.theorem1 import optimal_local_cpu

SMALL = ScenarioConfig(num_users=4, num_uavs=2, num_slots=5)
B, F_UAV = SMALL.bandwidth_hz, SMALL.uav_cpu_hz


def random_actions(env: VectorUAVMCS, rng: np.random.Generator, scale: float = 1.0):
    E, K, U = env.num_envs, env.num_users, env.num_uavs
    return (
        rng.uniform(-scale, scale, (E, K, env.user_action_dim)),
        rng.uniform(-scale, scale, (E, U, env.uav_action_dim)),
    )


def run_episode(env: VectorUAVMCS, seed: int, action_seed: int = 1) -> list[VectorStep]:
    env.reset(seed=seed)
    rng = np.random.default_rng(action_seed)
    steps = []
    for _ in range(env.cfg.num_slots):
        steps.append(env.step(*random_actions(env, rng)))
    return steps


def park_uavs(env: VectorUAVMCS, xyz) -> None:
    """Put the UAVs of environment 0 at ``xyz`` (U, 3), at rest."""
    env.uav_position[0] = np.asarray(xyz, dtype=np.float64)
    env.uav_velocity[0] = 0.0


# ---------------------------------------------------------------- dimensions
def test_dimensions_dtypes_and_bounds():
    env = VectorUAVMCS(num_envs=3, seed=0)
    K, U = 20, 5
    assert (env.num_users, env.num_uavs) == (K, U)
    assert env.user_obs_dim == 5 + 3 * U and env.uav_obs_dim == 3 * U + 1 + 3 * K
    assert env.user_action_dim == 2 + U and env.uav_action_dim == 3 + 2 * K
    assert env.state_dim == K * env.user_obs_dim + U * env.uav_obs_dim + 1
    user_obs, uav_obs = env.reset()
    assert user_obs.shape == (3, K, 5 + 3 * U) and user_obs.dtype == np.float32
    assert uav_obs.shape == (3, U, 3 * U + 1 + 3 * K) and uav_obs.dtype == np.float32
    result = env.step(*random_actions(env, np.random.default_rng(0)))
    assert result.user_rewards.shape == (3, K) and result.user_rewards.dtype == np.float64
    assert result.uav_rewards.shape == (3, U) and result.uav_rewards.dtype == np.float64
    assert result.info["processed_mbit"].shape == (3,)
    assert set(result.info["violations"]) == set(VIOLATION_NAMES)
    for obs, low, high in (
        (result.user_obs, env.user_obs_low, env.user_obs_high),
        (result.uav_obs, env.uav_obs_low, env.uav_obs_high),
    ):
        assert (obs >= low).all() and (obs <= high).all()


def test_optional_features_change_dimensions():
    cfg = ScenarioConfig(
        num_users=3,
        num_uavs=2,
        user_relative_features=True,
        uav_sees_association=True,
        state_time_feature=False,
    )
    env = VectorUAVMCS(cfg, num_envs=2)
    assert env.user_obs_dim == 5 + 6 * 2 and env.uav_obs_dim == 3 * 2 + 1 + 3 * 3 + 3
    assert env.state_dim == 3 * env.user_obs_dim + 2 * env.uav_obs_dim
    env.reset(seed=0)
    assert env.state().shape == (2, env.state_dim)


def test_rejects_bad_construction():
    with pytest.raises(ValueError, match="num_envs"):
        VectorUAVMCS(num_envs=0)
    with pytest.raises(ValueError, match="cfg"):
        VectorUAVMCS(cfg={"num_users": 3})


# ---------------------------------------------------------------- action mapping, by hand
def hand_actions():
    """K = 4 users, U = 2 UAVs; the decisions these give are derived in the test below."""
    user = np.array(
        [
            [
                [1.0, -1.0, 0.2, 0.6],  # x = (1, 0, .6, .8): xi = (.99, .01), UAV 1
                [0.0, 0.5, -0.5, -0.2],  # x = (.5, .75, .25, .4): max .4 < .5, not scheduled
                [-1.0, 0.0, 0.5, 0.5],  # x = (0, .5, .75, .75): tie -> UAV 0
                [0.2, 0.2, 0.9, -1.0],  # x = (.6, .6, .95, 0): UAV 0
            ]
        ]
    )
    uav = np.zeros((1, 2, 3 + 2 * 4))
    uav[0, 0, 3:7] = [1.0, 1.0, 0.0, -0.5]  # bandwidth x = (1, 1, .5, .25); users 2, 3 -> 2/3, 1/3
    uav[0, 0, 7:11] = -1.0  # CPU weights all 0 -> equal split between users 2 and 3
    uav[0, 1, 3:7] = [0.6, 1.0, 1.0, 1.0]  # only user 0 -> all of B
    uav[0, 1, 7:11] = [-1.0, 1.0, 1.0, 1.0]  # user 0's CPU weight 0, alone -> all of f_max
    return user, uav


def test_action_mapping_by_hand():
    env = VectorUAVMCS(SMALL, num_envs=1, seed=0)
    env.reset()
    info = env.step(*hand_actions()).info
    np.testing.assert_array_equal(info["association"][0], [1, -1, 0, 0])
    np.testing.assert_array_equal(info["scheduled"][0], [True, False, True, True])
    xi = info["xi"][0]
    np.testing.assert_allclose(xi[0], [1 - XI_EPS, XI_EPS], rtol=1e-15)
    np.testing.assert_allclose(xi[1], [0.5, XI_EPS + (1 - 2 * XI_EPS) * 0.75], rtol=1e-15)
    np.testing.assert_allclose(xi[2], [XI_EPS, 0.5], rtol=1e-15)
    np.testing.assert_allclose(xi[3], [XI_EPS + (1 - 2 * XI_EPS) * 0.6] * 2, rtol=1e-15)
    np.testing.assert_allclose(info["bandwidth_hz"][0], [B, 0.0, 2 * B / 3, B / 3], rtol=1e-14)
    np.testing.assert_allclose(info["uav_cpu_hz"][0], [F_UAV, 0.0, F_UAV / 2, F_UAV / 2], rtol=1e-14)
    # the unscheduled user sends nothing and gets no UAV computing
    assert info["offloaded_mbit"][0, 1] == 0.0 and info["computed_mbit"][0, 1] == 0.0


def test_zero_weight_among_positive_weights_gets_nothing():
    env = VectorUAVMCS(SMALL, num_envs=1, seed=0)
    env.reset()
    user, uav = hand_actions()
    uav[0, 0, 3:7] = [1.0, 1.0, -1.0, 1.0]  # user 2 weight 0, user 3 weight 1
    info = env.step(user, uav).info
    np.testing.assert_allclose(info["bandwidth_hz"][0], [B, 0.0, 0.0, B], rtol=1e-14)


def test_clipping_gives_identical_results():
    rng = np.random.default_rng(5)
    a, b = VectorUAVMCS(SMALL, num_envs=2, seed=7), VectorUAVMCS(SMALL, num_envs=2, seed=7)
    a.reset()
    b.reset()
    for _ in range(SMALL.num_slots):
        user, uav = random_actions(a, rng, scale=3.0)
        ra, rb = a.step(user, uav), b.step(np.clip(user, -1, 1), np.clip(uav, -1, 1))
        np.testing.assert_array_equal(ra.user_rewards, rb.user_rewards)
        np.testing.assert_array_equal(ra.uav_rewards, rb.uav_rewards)
        np.testing.assert_array_equal(ra.uav_obs, rb.uav_obs)


def test_first_argmax_matches_numpy_with_ties():
    env = VectorUAVMCS(ScenarioConfig(num_users=6, num_uavs=4), num_envs=3)
    rng = np.random.default_rng(0)
    values = rng.integers(0, 3, (4, 3, 6)).astype(np.float64)  # many ties
    best, top = env.index.first_argmax(values)
    np.testing.assert_array_equal(best, values.argmax(axis=0))
    np.testing.assert_array_equal(top, values.max(axis=0))


def test_local_cpu_is_theorem1_of_the_other_decisions():
    env = VectorUAVMCS(num_envs=4, seed=2)
    env.reset()
    cfg = env.cfg
    info = env.step(*random_actions(env, np.random.default_rng(3))).info
    xi1 = info["xi"][..., 0]
    sched = info["scheduled"]
    sensed = info["sensed_mbit"] * 1e6
    sent = info["offloaded_mbit"] * 1e6
    tx_energy = np.where(sched, cfg.tx_power_w * (1 - xi1) * info["xi"][..., 1] * cfg.slot_s, 0.0)
    expected = optimal_local_cpu(
        sensed_bits=sensed,
        offloaded_bits=sent,
        sensing_energy_j=cfg.sensing_energy_j_per_bit * sensed,
        tx_energy_j=tx_energy,
        xi1=xi1,
        cycles_per_bit=env.user_cycles_per_bit,
        energy_budget_j=env.user_energy_budget_j,
        f_max_hz=cfg.user_cpu_hz,
        cfg=cfg,
    )
    np.testing.assert_array_equal(info["local_cpu_hz"], expected)
    np.testing.assert_allclose(
        info["local_mbit"] * 1e6, local_bits(expected, xi1, env.user_cycles_per_bit, cfg)
    )
    assert (info["local_cpu_hz"] <= cfg.user_cpu_hz).all() and (info["local_cpu_hz"] >= 0).all()


def test_uplink_uses_the_associated_uav_at_the_start_of_the_slot():
    """Hand-placed: user 0 right below UAV 1 at 100 m; the rate must be that link's, fading aside."""
    cfg = ScenarioConfig(num_users=1, num_uavs=2, num_slots=3, rician_k_db=60.0)  # nearly deterministic
    env = VectorUAVMCS(cfg, seed=0)
    env.reset()
    env.user_position[0] = [[500.0, 500.0]]
    park_uavs(env, [[100.0, 100.0, 300.0], [500.0, 500.0, 100.0]])
    user = np.array([[[0.0, 0.0, -1.0, 1.0]]])  # xi = (0.5, 0.5), UAV 1
    uav = np.zeros((1, 2, 5))
    info = env.step(user, uav).info
    distance = link_distance(np.array([[500.0, 500.0]]), np.array([[500.0, 500.0, 100.0]]))
    rate = uplink_rate(cfg.bandwidth_hz, large_scale_gain(distance, cfg), cfg)[0, 0]
    np.testing.assert_allclose(info["offloaded_mbit"][0, 0] * 1e6, 0.5 * 0.5 * rate * cfg.slot_s, rtol=1e-2)


# ---------------------------------------------------------------- constraints by construction (hypothesis)
PROPERTY_CFG = ScenarioConfig(num_users=6, num_uavs=3, num_slots=4)
PROPERTY_ENV = VectorUAVMCS(PROPERTY_CFG, num_envs=2, seed=0)
action_values = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)


@settings(max_examples=100, deadline=None)
@given(
    user=arrays(np.float64, (PROPERTY_CFG.num_slots, 2, 6, 2 + 3), elements=action_values),
    uav=arrays(np.float64, (PROPERTY_CFG.num_slots, 2, 3, 3 + 12), elements=action_values),
    seed=st.integers(0, 2**32 - 1),
)
def test_constraints_hold_for_random_actions(user, uav, seed):
    env, cfg = PROPERTY_ENV, PROPERTY_CFG
    env.reset(seed=seed)
    for n in range(cfg.num_slots):
        result = env.step(user[n], uav[n])
        info = result.info
        assoc, sched = info["association"], info["scheduled"]
        one_hot = assoc[..., None] == np.arange(cfg.num_uavs)  # (E, K, U)
        has_users = one_hot.any(axis=1)
        # bandwidth and CPU: sums to B_u and f_u^max over the associated users, 0 elsewhere
        for alloc, total in ((info["bandwidth_hz"], cfg.bandwidth_hz), (info["uav_cpu_hz"], cfg.uav_cpu_hz)):
            per_uav = (one_hot * alloc[..., None]).sum(axis=1)
            np.testing.assert_allclose(per_uav, np.where(has_users, total, 0.0), rtol=1e-12)
            assert (alloc >= 0).all() and (alloc[~sched] == 0).all()
        assert ((assoc >= 0) == sched).all()
        xi = info["xi"]
        assert (xi >= XI_EPS - 1e-15).all() and (xi <= 1 - XI_EPS + 1e-15).all()
        # UAV kinematics limits (book: Modelling decisions, 'Clamps at the limits of the flight space')
        assert (np.linalg.norm(info["uav_acceleration"], axis=-1) <= cfg.max_accel_mps2 * (1 + 1e-12)).all()
        assert (np.linalg.norm(env.uav_velocity, axis=-1) <= cfg.max_speed_mps * (1 + 1e-12)).all()
        z = env.uav_position[..., 2]
        assert (z >= cfg.altitude_min_m).all() and (z <= cfg.altitude_max_m).all()
        xy = env.uav_position[..., :2]
        assert (xy >= 0).all() and (xy[..., 0] <= cfg.area_x_m).all() and (xy[..., 1] <= cfg.area_y_m).all()
        users = env.user_position
        assert (
            (users >= 0).all()
            and (users[..., 0] <= cfg.area_x_m).all()
            and (users[..., 1] <= cfg.area_y_m).all()
        )
        # the metric's caps (book: Modelling decisions, 'The processed-data metric'):
        # computed <= transmitted <= sensed, nothing from outside the schedule
        processed = info["user_processed_mbit"]
        slack = 1e-9
        local, sent, computed = info["local_mbit"], info["offloaded_mbit"], info["computed_mbit"]
        assert (processed <= info["sensed_mbit"] + slack).all()
        assert (processed <= local + np.minimum(computed, sent) + slack).all()
        assert (processed[~sched] == 0).all()
        over = info["user_energy_j"] > env.user_energy_budget_j + cfg.energy_tolerance_j
        assert (processed[over] == 0).all()
        assert (info["processed_mbit"] <= info["objective_mbit"] + slack).all()
        np.testing.assert_allclose(info["processed_mbit"], processed.sum(axis=1))
        # observations stay inside their declared bounds
        assert (result.user_obs >= env.user_obs_low).all() and (result.user_obs <= env.user_obs_high).all()
        assert (result.uav_obs >= env.uav_obs_low).all() and (result.uav_obs <= env.uav_obs_high).all()
        assert result.done == (n == cfg.num_slots - 1)


# ---------------------------------------------------------------- metric and budgets
def test_user_over_budget_contributes_nothing():
    cfg = ScenarioConfig(num_users=5, num_uavs=2, num_slots=2, user_energy_budget_j=(1e-4, 1e-4))
    env = VectorUAVMCS(cfg, num_envs=2, seed=0)
    env.reset()
    user = np.zeros((2, 5, 4))  # xi = (0.5, 0.5): sensing alone costs ~0.03 J > 1e-4 J
    info = env.step(user, np.zeros((2, 2, 13))).info
    assert (info["violations"]["user_energy"] == 5).all()
    assert (info["processed_mbit"] == 0).all() and (info["objective_mbit"] > 0).all()
    assert (info["local_cpu_hz"] == 0).all()  # Theorem 1: the energy bound is negative


def test_uav_over_budget_computes_nothing():
    cfg = ScenarioConfig(num_users=5, num_uavs=2, num_slots=2, uav_energy_budget_j=(1.0, 1.0))
    env = VectorUAVMCS(cfg, num_envs=2, seed=0)
    env.reset()
    info = env.step(np.zeros((2, 5, 4)), np.zeros((2, 2, 13))).info
    assert (info["violations"]["uav_energy"] == 2).all()  # hovering alone costs 168 J
    user_ok = info["scheduled"] & (info["user_energy_j"] <= env.user_energy_budget_j + cfg.energy_tolerance_j)
    np.testing.assert_allclose(info["processed_mbit"], np.where(user_ok, info["local_mbit"], 0.0).sum(axis=1))
    assert (info["computed_mbit"].sum(axis=1) > 0).all()  # the paper-literal objective still counts it


def test_data_violation_is_counted_and_capped():
    """A user next to its UAV that spends the slot sending: D^t >> D^s; only D^s can be processed."""
    cfg = ScenarioConfig(num_users=1, num_uavs=1, num_slots=2)
    env = VectorUAVMCS(cfg, seed=0)
    env.reset()
    env.user_position[0] = [[500.0, 500.0]]
    park_uavs(env, [[500.0, 500.0, 100.0]])
    user = np.array([[[-1.0, 1.0, 1.0]]])  # xi = (0.01, 0.99): 0.05-0.1 Mbit sensed, ~30 Mbit sent
    info = env.step(user, np.ones((1, 1, 5))).info
    assert info["offloaded_mbit"][0, 0] > 10 * info["sensed_mbit"][0, 0]
    assert info["violations"]["data"][0] == 1 and info["local_cpu_hz"][0, 0] == 0.0
    over_budget = info["user_energy_j"][0, 0] > env.user_energy_budget_j[0, 0] + cfg.energy_tolerance_j
    expected = 0.0 if over_budget else min(info["computed_mbit"][0, 0], info["sensed_mbit"][0, 0])
    np.testing.assert_allclose(info["processed_mbit"][0], expected, rtol=1e-12)


def test_violating_agents_counts_agents_not_constraints():
    env = VectorUAVMCS(num_envs=8, seed=4)
    env.reset()
    for _ in range(5):
        info = env.step(*random_actions(env, np.random.default_rng(6))).info
        v = info["violations"]
        assert (
            info["violating_agents"]
            <= v["user_energy"] + v["data"] + v["uav_energy"] + v["area"] + v["separation"]
        ).all()
        assert (info["violating_agents"] <= env.num_users + env.num_uavs).all()
        assert (info["violating_agents"] >= np.maximum(v["user_energy"], v["uav_energy"])).all()


# ---------------------------------------------------------------- rewards
def test_rewards_follow_spec_section_5():
    """The rewards recomputed from the info fields and the cfg penalty factors."""
    env = VectorUAVMCS(ScenarioConfig(num_users=8, num_uavs=3), num_envs=3, seed=1)
    env.reset()
    cfg, rng = env.cfg, np.random.default_rng(2)
    for _ in range(4):
        velocity = env.uav_velocity.copy()
        result = env.step(*random_actions(env, rng))
        info = result.info
        sched = info["scheduled"]
        local, sent, computed, sensed = (
            info[k] for k in ("local_mbit", "offloaded_mbit", "computed_mbit", "sensed_mbit")
        )
        served = np.where(sched, local + computed, 0.0)
        user = (
            served
            - cfg.penalty_user_energy * np.maximum(info["user_energy_j"] - env.user_energy_budget_j, 0)
            - cfg.penalty_user_data * np.maximum(local + sent - sensed, 0)
            - cfg.penalty_user_compute * np.maximum(computed - sent, 0)
        )
        np.testing.assert_allclose(result.user_rewards, user, rtol=1e-12, atol=1e-12)
        one_hot = info["association"][..., None] == np.arange(cfg.num_uavs)
        gap = env.uav_position[:, :, None, :] - env.uav_position[:, None, :, :]
        shortfall = np.maximum(cfg.min_separation_m - np.linalg.norm(gap, axis=-1), 0) * (
            1 - np.eye(cfg.num_uavs)
        )
        e_uav = info["uav_energy_j"]
        np.testing.assert_allclose(
            e_uav - flight_power(velocity, cfg) * cfg.slot_s,
            (
                one_hot
                * (cfg.kappa * info["uav_cpu_hz"] ** 3 * (1 - info["xi"][..., 0]) * (1 - info["xi"][..., 1]))[
                    ..., None
                ]
            ).sum(axis=1),
            rtol=1e-9,
            atol=1e-9,
        )
        uav = (
            (one_hot * served[..., None]).sum(axis=1)
            - cfg.penalty_uav_energy * np.maximum(e_uav - env.uav_energy_budget_j, 0)
            - cfg.penalty_uav_compute * (one_hot * np.maximum(computed - sent, 0)[..., None]).sum(axis=1)
            - cfg.penalty_separation * shortfall.sum(axis=-1)
            - cfg.penalty_area * info["out_of_area_m"]
        )
        np.testing.assert_allclose(result.uav_rewards, uav, rtol=1e-9, atol=1e-9)
        np.testing.assert_array_equal(info["violations"]["area"], (info["out_of_area_m"] > 0).sum(axis=1))


def test_objective_and_paper_user_rewards_differ_only_for_unscheduled_users():
    cfg = ScenarioConfig(num_users=6, num_uavs=2, num_slots=3)
    a = VectorUAVMCS(cfg, num_envs=2, seed=9)
    b = VectorUAVMCS(cfg.replace(user_reward="paper"), num_envs=2, seed=9)
    a.reset()
    b.reset()
    rng = np.random.default_rng(0)
    user, uav = random_actions(a, rng)
    user[:, ::2, 2:] = -1.0  # users 0, 2, 4 leave the schedule
    ra, rb = a.step(user, uav), b.step(user, uav)
    unscheduled = ~ra.info["scheduled"]
    assert unscheduled[:, ::2].all()
    np.testing.assert_allclose(
        (rb.user_rewards - ra.user_rewards)[unscheduled], ra.info["local_mbit"][unscheduled]
    )
    assert (ra.info["local_mbit"][unscheduled] > 0).any()
    np.testing.assert_array_equal(rb.user_rewards[~unscheduled], ra.user_rewards[~unscheduled])
    np.testing.assert_array_equal(rb.uav_rewards, ra.uav_rewards)


def test_separation_penalty_by_hand():
    """Two UAVs 30 m apart, at rest, no users scheduled: each is penalised 20 m x factor."""
    cfg = ScenarioConfig(num_users=2, num_uavs=3, num_slots=2, penalty_separation=2.0)
    env = VectorUAVMCS(cfg, seed=0)
    env.reset()
    park_uavs(env, [[400.0, 500.0, 200.0], [430.0, 500.0, 200.0], [800.0, 800.0, 200.0]])
    user = -np.ones((1, 2, 5))  # nobody scheduled
    result = env.step(user, np.zeros((1, 3, 7)))
    np.testing.assert_allclose(result.uav_rewards[0], [-40.0, -40.0, 0.0], atol=1e-9)
    assert result.info["violations"]["separation"][0] == 2
    assert result.info["violating_agents"][0] == 2


def test_area_penalty_by_hand():
    """A UAV 1 m from the east wall at 30 m/s east: the unclamped position is 29 m outside (budget ample)."""
    cfg = ScenarioConfig(
        num_users=1, num_uavs=1, num_slots=2, penalty_area=1.5, uav_energy_budget_j=(1e3, 1e3)
    )
    env = VectorUAVMCS(cfg, seed=0)
    env.reset()
    park_uavs(env, [[cfg.area_x_m - 1.0, 500.0, 200.0]])
    env.uav_velocity[0] = [[30.0, 0.0, 0.0]]
    result = env.step(-np.ones((1, 1, 3)), np.zeros((1, 1, 5)))
    np.testing.assert_allclose(result.uav_rewards[0, 0], -1.5 * 29.0, rtol=1e-12)
    assert result.info["violations"]["area"][0] == 1
    assert env.uav_position[0, 0, 0] == cfg.area_x_m


# ---------------------------------------------------------------- observations and state
def test_observations_are_the_scaled_positions():
    cfg = ScenarioConfig(num_users=3, num_uavs=2, uav_sees_association=True, user_relative_features=True)
    env = VectorUAVMCS(cfg, num_envs=2, seed=1)
    env.reset()
    X, Y, Z = cfg.area_x_m, cfg.area_y_m, cfg.altitude_max_m
    result = env.step(*random_actions(env, np.random.default_rng(0)))
    user_obs, uav_obs = result.user_obs, result.uav_obs
    up, qp = env.user_position, env.uav_position
    f32 = np.float32
    np.testing.assert_array_equal(user_obs[..., 0], (up[..., 0] / X).astype(f32))
    np.testing.assert_array_equal(user_obs[..., 1], (up[..., 1] / Y).astype(f32))
    np.testing.assert_array_equal(user_obs[..., 2], 0.0)
    np.testing.assert_array_equal(
        user_obs[..., 3], (env.user_energy_budget_j / cfg.user_energy_budget_j[1]).astype(f32)
    )
    np.testing.assert_array_equal(
        user_obs[..., 4], (env.sensing_rate_bps / cfg.sensing_rate_bps[1]).astype(f32)
    )
    scaled_uavs = (qp / [X, Y, Z]).astype(f32)  # (E, U, 3)
    np.testing.assert_array_equal(
        user_obs[..., 5:11], np.broadcast_to(scaled_uavs.reshape(2, 1, 6), (2, 3, 6))
    )
    dx = qp[:, None, :, 0] - up[:, :, None, 0]
    dy = qp[:, None, :, 1] - up[:, :, None, 1]
    rel = np.stack([dx / X, dy / Y, np.hypot(dx, dy) / X], axis=-1).reshape(2, 3, 6)
    np.testing.assert_allclose(user_obs[..., 11:17], rel, rtol=1e-6, atol=1e-7)
    # UAV 1: own position, then UAV 0, then its budget, the users, then the association flags
    np.testing.assert_array_equal(uav_obs[:, 1, 0:3], scaled_uavs[:, 1])
    np.testing.assert_array_equal(uav_obs[:, 1, 3:6], scaled_uavs[:, 0])
    np.testing.assert_array_equal(
        uav_obs[:, 1, 6], (env.uav_energy_budget_j[:, 1] / cfg.uav_energy_budget_j[1]).astype(f32)
    )
    users = np.concatenate([up / [X, Y], np.zeros((2, 3, 1))], axis=-1).reshape(2, 9).astype(f32)
    np.testing.assert_array_equal(uav_obs[:, 1, 7:16], users)
    np.testing.assert_array_equal(uav_obs[:, 1, 16:19], result.info["association"] == 1)
    np.testing.assert_array_equal(uav_obs[:, 0, 16:19], result.info["association"] == 0)


def test_state_is_all_observations_then_time():
    env = VectorUAVMCS(SMALL, num_envs=3, seed=0)
    user_obs, uav_obs = env.reset()
    state = env.state()
    assert state.shape == (3, env.state_dim) and state.dtype == np.float32
    np.testing.assert_array_equal(
        state[:, :-1], np.concatenate([user_obs.reshape(3, -1), uav_obs.reshape(3, -1)], 1)
    )
    assert (state[:, -1] == 0).all()
    result = env.step(*random_actions(env, np.random.default_rng(0)))
    state = env.state()
    np.testing.assert_array_equal(state[:, : 4 * env.user_obs_dim], result.user_obs.reshape(3, -1))
    np.testing.assert_allclose(state[:, -1], 1 / SMALL.num_slots)
    assert (state >= env.state_low).all() and (state <= env.state_high).all()


def test_observations_are_fresh_arrays():
    env = VectorUAVMCS(SMALL, num_envs=1, seed=0)
    first, _ = env.reset()
    kept = first.copy()
    env.step(*random_actions(env, np.random.default_rng(0)))
    np.testing.assert_array_equal(first, kept)


# ---------------------------------------------------------------- seeding and episodes
def test_same_seed_bitwise_identical_and_different_seeds_differ():
    a = run_episode(VectorUAVMCS(SMALL, num_envs=3), seed=11)
    b = run_episode(VectorUAVMCS(SMALL, num_envs=3, seed=99), seed=11)
    c = run_episode(VectorUAVMCS(SMALL, num_envs=3), seed=12)
    for sa, sb in zip(a, b, strict=True):
        for field in ("user_obs", "uav_obs", "user_rewards", "uav_rewards"):
            assert np.array_equal(getattr(sa, field), getattr(sb, field))
        assert np.array_equal(sa.info["processed_mbit"], sb.info["processed_mbit"])
    assert not np.array_equal(a[-1].user_rewards, c[-1].user_rewards)
    assert not np.array_equal(a[0].user_obs, c[0].user_obs)


def test_constructor_seed_equals_reset_seed_and_reset_continues_the_stream():
    a, b = VectorUAVMCS(SMALL, seed=5), VectorUAVMCS(SMALL, seed=0)
    np.testing.assert_array_equal(a.reset()[0], b.reset(seed=5)[0])
    second_a, second_b = a.reset()[0], b.reset()[0]
    np.testing.assert_array_equal(second_a, second_b)
    assert not np.array_equal(second_a, VectorUAVMCS(SMALL, seed=5).reset()[0])


def test_environments_in_a_batch_differ():
    env = VectorUAVMCS(SMALL, num_envs=2, seed=0)
    user_obs, _ = env.reset()
    assert not np.array_equal(user_obs[0], user_obs[1])


def test_episode_length_and_step_after_the_end():
    env = VectorUAVMCS(SMALL, num_envs=2, seed=0)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(*random_actions(env, np.random.default_rng(0)))
    steps = run_episode(env, seed=0)
    assert [s.done for s in steps] == [False] * (SMALL.num_slots - 1) + [True]
    assert env.slot == SMALL.num_slots
    with pytest.raises(RuntimeError, match="episode ended; call reset"):
        env.step(*random_actions(env, np.random.default_rng(0)))
    env.reset()
    assert env.slot == 0
    env.step(*random_actions(env, np.random.default_rng(0)))


# ---------------------------------------------------------------- bad input
def test_nan_and_inf_name_the_agent():
    env = VectorUAVMCS(SMALL, num_envs=1, seed=0)
    env.reset()
    user, uav = random_actions(env, np.random.default_rng(0))
    bad = user.copy()
    bad[0, 3, 1] = np.nan
    with pytest.raises(ValueError, match=r"user_3.*nan"):
        env.step(bad, uav)
    bad = uav.copy()
    bad[0, 1, 4] = -np.inf
    with pytest.raises(ValueError, match=r"uav_1.*inf"):
        env.step(user, bad)
    env.step(user, uav)  # a rejected action leaves the episode where it was
    assert env.slot == 1


def test_nan_in_a_batch_names_agent_and_environment():
    env = VectorUAVMCS(SMALL, num_envs=3, seed=0)
    env.reset()
    user, uav = random_actions(env, np.random.default_rng(0))
    user[2, 1, 0] = np.inf
    with pytest.raises(ValueError, match="user_1 in environment 2"):
        env.step(user, uav)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_huge_finite_actions_are_clipped_not_rejected(sign):
    """Every entry +-1e308 (finite; a sum of two overflows to inf) acts exactly as the boundary action +-1."""
    steps = []
    for value in (1e308, 1.0):
        env = VectorUAVMCS(SMALL, num_envs=2, seed=0)
        env.reset()
        user, uav = random_actions(env, np.random.default_rng(0))
        user[0, 0, :] = sign * value  # every entry of one user's action
        uav[1, 1, :] = sign * value  # and of one UAV's: acceleration, bandwidth and CPU weights
        steps.append(env.step(user, uav))
    huge, boundary = steps
    for name in ("user_obs", "uav_obs", "user_rewards", "uav_rewards"):
        np.testing.assert_array_equal(getattr(huge, name), getattr(boundary, name))
    for key, value in boundary.info.items():
        if key == "violations":
            for name in VIOLATION_NAMES:
                np.testing.assert_array_equal(huge.info[key][name], value[name])
        else:
            np.testing.assert_array_equal(huge.info[key], value, err_msg=key)
    assert np.isfinite(huge.user_rewards).all() and np.isfinite(huge.uav_rewards).all()
    expected_xi = 1.0 - XI_EPS if sign > 0 else XI_EPS
    np.testing.assert_allclose(huge.info["xi"][0, 0], [expected_xi, expected_xi], rtol=1e-15)
    accel_norm = np.linalg.norm(huge.info["uav_acceleration"][1, 1])
    np.testing.assert_allclose(
        accel_norm, SMALL.max_accel_mps2, rtol=1e-12
    )  # (+-1, +-1, +-1) rescaled to a_max


def test_wrong_shapes_name_the_array_and_expected_shape():
    env = VectorUAVMCS(SMALL, num_envs=2, seed=0)
    env.reset()
    user, uav = random_actions(env, np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"user_actions must have shape \(2, 4, 4\)"):
        env.step(user[:, :3], uav)
    with pytest.raises(ValueError, match=r"uav_actions must have shape \(2, 2, 11\)"):
        env.step(user, uav[..., :-1])


# ---------------------------------------------------------- the stages of a slot (mcs.model.slot), one by one
def hand_env(cfg: ScenarioConfig = SMALL, seed: int = 0) -> VectorUAVMCS:
    """A reset single environment with user k at (100 + 200 k, 500) and the UAVs parked at rest."""
    env = VectorUAVMCS(cfg, num_envs=1, seed=seed)
    env.reset()
    env.user_position[0] = [[100.0 + 200.0 * k, 500.0] for k in range(cfg.num_users)]
    park_uavs(env, [[100.0 + 300.0 * u, 500.0, 100.0] for u in range(cfg.num_uavs)])
    return env


def test_batch_index_reads_and_sums_at_each_users_uav():
    index = stages.BatchIndex(2, ObsLayout(num_users=3, num_uavs=2))
    user_uav = (np.array([[1, 0, 1], [0, 0, 1]]) + index.uav_offset).ravel()
    per_uav = np.array([[10.0, 20.0], [30.0, 40.0]])
    np.testing.assert_array_equal(index.of_user(per_uav, user_uav), [[20.0, 10.0, 20.0], [30.0, 30.0, 40.0]])
    per_user = np.array([[1.0, 2.0, 4.0], [8.0, 16.0, 32.0]])
    np.testing.assert_array_equal(index.sum_per_uav(per_user, user_uav), [[2.0, 5.0], [24.0, 32.0]])


def test_decide_maps_the_hand_actions():
    env = hand_env()
    user, uav = hand_actions()
    uav[0, 1, 0:3] = [2.0, -0.5, 0.0]  # clipped to [-1, 1]
    d = stages.decide(user, uav, env.index, env.cfg)
    np.testing.assert_array_equal(d.association, [[1, -1, 0, 0]])
    np.testing.assert_array_equal(d.scheduled, [[True, False, True, True]])
    np.testing.assert_array_equal(d.sched, d.scheduled.astype(float))
    np.testing.assert_array_equal(d.user_uav, [1, 1, 0, 0])  # an unscheduled user keeps its largest UAV (.4)
    np.testing.assert_allclose(
        d.xi1[0], [1 - XI_EPS, 0.5, XI_EPS, XI_EPS + (1 - 2 * XI_EPS) * 0.6], rtol=1e-15
    )
    np.testing.assert_allclose(d.bandwidth[0], [B, 0.0, 2 * B / 3, B / 3], rtol=1e-14)
    np.testing.assert_allclose(d.uav_cpu[0], [F_UAV, 0.0, F_UAV / 2, F_UAV / 2], rtol=1e-14)
    np.testing.assert_array_equal(d.accel_action[0, 1], [1.0, -0.5, 0.0])


def test_the_upcoming_fading_is_the_steps_own_draw_and_leaves_the_generator_untouched():
    env = hand_env(seed=3)
    before = env.rng.bit_generator.state
    seen = stages.upcoming_fading(env)
    assert env.rng.bit_generator.state == before
    assert seen.shape == (1, SMALL.num_users) and np.all(seen > 0)
    np.testing.assert_array_equal(seen, stages.draw_fading(env.rng, env))  # what slot_outcome draws first


def test_the_user_chain_of_a_step_is_what_the_oracles_evaluate():
    env = hand_env(seed=3)
    d = stages.decide(*hand_actions(), env.index, env.cfg)
    uav_of_user = env.index.of_user(env.uav_position, d.user_uav)[:, :, None, :]
    distance = link_distance(env.user_position[:, :, None, :], uav_of_user)[..., 0, 0]
    gain = large_scale_gain(distance, env.cfg) * stages.upcoming_fading(env)
    args = (env.sensing_rate_bps, env.user_cycles_per_bit, env.user_energy_budget_j, d.uav_cpu)
    chain = stages.user_chain(
        env.cfg,
        d.xi1,
        d.xi2,
        d.bandwidth,
        gain,
        *args,
        env.index.of_user(env.uav_cycles_per_bit, d.user_uav),
        sched=d.sched,
    )
    outcome = stages.slot_outcome(env, d)
    for name in ("d_sensed", "d_offloaded", "d_local", "d_computed", "f_local", "user_energy"):
        np.testing.assert_array_equal(getattr(chain, name), getattr(outcome, name), err_msg=name)


def test_slot_outcome_is_the_physics_of_the_decisions():
    env = hand_env()
    cfg = env.cfg
    d = stages.decide(*hand_actions(), env.index, cfg)
    velocity = env.uav_velocity.copy()
    o = stages.slot_outcome(env, d)
    np.testing.assert_allclose(o.d_sensed, d.xi1 * env.sensing_rate_bps * cfg.slot_s, rtol=1e-14)
    assert o.d_offloaded[0, 1] == 0.0 and o.d_computed[0, 1] == 0.0  # not scheduled: no bandwidth, no CPU
    e_sense = cfg.sensing_energy_j_per_bit * o.d_sensed
    e_tx = cfg.tx_power_w * (1 - d.xi1) * d.xi2 * cfg.slot_s * d.sched
    e_local = cfg.kappa * o.f_local**3 * (1 - d.xi1) * cfg.slot_s
    np.testing.assert_allclose(o.user_energy, e_sense + e_tx + e_local, rtol=1e-12)
    e_comp = cfg.kappa * d.uav_cpu**3 * (1 - d.xi1) * (1 - d.xi2) * cfg.slot_s
    per_uav = [e_comp[0, [2, 3]].sum(), e_comp[0, 0]]  # UAV 0 serves users 2 and 3, UAV 1 user 0
    np.testing.assert_allclose(
        o.uav_energy[0], per_uav + flight_power(velocity[0], cfg) * cfg.slot_s, rtol=1e-12
    )
    np.testing.assert_allclose(o.local_mbit, o.d_local / 1e6)
    np.testing.assert_allclose(o.served_mbit, (o.d_local + o.d_computed) / 1e6 * d.sched)
    assert (o.f_local >= 0).all() and (o.f_local <= cfg.user_cpu_hz).all()


def test_move_applies_the_kinematics_and_measures_the_separation():
    cfg = ScenarioConfig(num_users=2, num_uavs=3, num_slots=2)
    env = hand_env(cfg)
    park_uavs(env, [[400.0, 500.0, 200.0], [430.0, 500.0, 200.0], [800.0, 800.0, 200.0]])
    accel = np.zeros((1, 3, 3))
    accel[0, 2] = [1.0, 0.0, 0.0]  # UAV 2 accelerates east at a_max: 1.5 m in the slot
    state = env.rng.bit_generator.state
    motion = stages.move(env, accel)
    np.testing.assert_allclose(motion.uav_position[0, 2], [801.5, 800.0, 200.0])
    np.testing.assert_allclose(motion.uav_velocity[0, 2], [3.0, 0.0, 0.0])
    np.testing.assert_allclose(motion.shortfall[0], [20.0, 20.0, 0.0])  # UAVs 0 and 1 are 30 m apart
    np.testing.assert_array_equal(motion.out_of_area, [[0.0, 0.0, 0.0]])
    replay = np.random.Generator(np.random.PCG64())
    replay.bit_generator.state = state
    expected = gauss_markov_step(
        env.user_position, env.user_speed, env.user_direction, env.user_mean_direction, replay, cfg
    )
    for got, want in zip(motion.user_state, expected, strict=True):
        np.testing.assert_array_equal(got, want)
    assert env.uav_position[0, 2, 0] == 800.0 and env.slot == 0  # a stage changes nothing


def test_constraints_and_the_metric_by_hand():
    cfg = ScenarioConfig(num_users=4, num_uavs=2, num_slots=2, uav_energy_budget_j=(1.0, 1.0))
    env = hand_env(cfg)
    d = stages.decide(*hand_actions(), env.index, cfg)
    o = stages.slot_outcome(env, d)
    env.user_energy_budget_j[0, 3] = 0.0  # user 3 is now over its budget
    motion = stages.move(env, d.accel_action)
    c = stages.check_constraints(env, d, o, motion)
    np.testing.assert_array_equal(c.uav_energy, [[True, True]])  # hovering alone costs 168 J > 1 J
    assert c.user_energy[0, 3] and not c.user_energy[0, :3].any()
    np.testing.assert_array_equal(c.counts()["uav_energy"], [2])
    assert set(c.counts()) == set(VIOLATION_NAMES)
    np.testing.assert_array_equal(c.violating_agents(), (c.user_energy | c.data).sum(1) + 2)
    processed = stages.processed_mbit(env.index, d, o, c)
    # no UAV computes (both over budget): a scheduled user within budget processes D_loc + min(D^t, D^s) - 0
    expected = (
        np.where(
            d.scheduled & ~c.user_energy,
            np.minimum(o.d_local + np.minimum(o.d_offloaded, 0.0), o.d_sensed),
            0.0,
        )
        / 1e6
    )
    np.testing.assert_allclose(processed, expected, rtol=1e-12)
    assert processed[0, 1] == 0.0 and processed[0, 3] == 0.0


def test_rewards_by_hand():
    cfg = ScenarioConfig(num_users=2, num_uavs=3, num_slots=2, penalty_separation=2.0, penalty_area=0.5)
    env = hand_env(cfg)
    park_uavs(env, [[400.0, 500.0, 200.0], [430.0, 500.0, 200.0], [cfg.area_x_m - 1.0, 800.0, 200.0]])
    env.uav_velocity[0, 2] = [30.0, 0.0, 0.0]  # leaves the area by 29 m
    user = -np.ones((1, 2, 5))  # nobody scheduled
    d = stages.decide(user, np.zeros((1, 3, 7)), env.index, cfg)
    o = stages.slot_outcome(env, d)
    motion = stages.move(env, d.accel_action)
    user_rewards, uav_rewards = stages.rewards(env, d, o, motion)
    energy = cfg.penalty_uav_energy * np.maximum(o.uav_energy - env.uav_energy_budget_j, 0.0)
    np.testing.assert_allclose(uav_rewards[0], np.array([-40.0, -40.0, -0.5 * 29.0]) - energy[0], atol=1e-9)
    np.testing.assert_allclose(
        user_rewards[0],
        -cfg.penalty_user_energy * np.maximum(o.user_energy - env.user_energy_budget_j, 0.0)[0],
        atol=1e-12,
    )
    info = stages.slot_info(d, o, motion, stages.check_constraints(env, d, o, motion), np.zeros((1, 2)))
    np.testing.assert_array_equal(info["association"], [[-1, -1]])
    np.testing.assert_array_equal(info["out_of_area_m"][0], motion.out_of_area[0])
    np.testing.assert_array_equal(info["violations"]["separation"], [2])


def test_advance_starts_the_next_slot_where_the_motion_ended():
    env = hand_env()
    user, uav = hand_actions()
    d = stages.decide(user, uav, env.index, env.cfg)
    stages.slot_outcome(env, d)
    motion = stages.move(env, d.accel_action)
    env._advance(motion, d.association)
    assert env.slot == 1
    np.testing.assert_array_equal(env.uav_position, motion.uav_position)
    np.testing.assert_array_equal(env.user_position, motion.user_state[0])
    np.testing.assert_array_equal(env.association, [[1, -1, 0, 0]])
    user_obs, _ = env._user_obs, env._uav_obs
    np.testing.assert_array_equal(user_obs[0, :, :2], (motion.user_state[0][0] / 1000.0).astype(np.float32))


def test_step_is_the_stages_in_order():
    """One step equals the stages run by hand on a copy with the same generator state."""
    a, b = VectorUAVMCS(SMALL, num_envs=3, seed=8), VectorUAVMCS(SMALL, num_envs=3, seed=8)
    a.reset()
    b.reset()
    user, uav = random_actions(a, np.random.default_rng(1))
    result = a.step(user, uav)
    d = stages.decide(user, uav, b.index, b.cfg)
    o = stages.slot_outcome(b, d)
    motion = stages.move(b, d.accel_action)
    c = stages.check_constraints(b, d, o, motion)
    user_rewards, uav_rewards = stages.rewards(b, d, o, motion)
    np.testing.assert_array_equal(result.user_rewards, user_rewards)
    np.testing.assert_array_equal(result.uav_rewards, uav_rewards)
    np.testing.assert_array_equal(
        result.info["processed_mbit"], stages.processed_mbit(b.index, d, o, c).sum(axis=1)
    )
    np.testing.assert_array_equal(a.uav_position, motion.uav_position)


def test_the_state_dict_round_trips_exactly_and_continues_bitwise():
    """An environment restored from another's state_dict (into one built with another seed) steps on,
    across the episode's end and the reset after it, to exactly the arrays the original gives."""
    cfg = ScenarioConfig(
        num_users=4, num_uavs=2, num_slots=5, user_relative_features=True, uav_sees_association=True
    )
    original, restored = VectorUAVMCS(cfg, num_envs=3, seed=7), VectorUAVMCS(cfg, num_envs=3, seed=99)
    assert original.state_dict()["arrays"] == {} and original.state_dict()["needs_reset"]
    original.reset(seed=7)
    rng = np.random.default_rng(0)
    for _ in range(2):
        original.step(*random_actions(original, rng))
    state = original.state_dict()
    assert set(state["arrays"]) >= {"user_position", "uav_velocity", "association", "source", "user_obs"}
    restored.load_state_dict(state)
    actions = [random_actions(original, rng) for _ in range(2 * cfg.num_slots)]
    outputs = {id(env): [] for env in (original, restored)}
    for env in (original, restored):
        for user, uav in actions:
            if env.slot == cfg.num_slots:
                outputs[id(env)].append(env.reset())
            outputs[id(env)].append(env.step(user, uav))
    for one, two in zip(outputs[id(original)], outputs[id(restored)], strict=True):
        if isinstance(one, tuple):
            for a, b in zip(one, two, strict=True):
                np.testing.assert_array_equal(a, b, strict=True)
            continue
        for field in ("user_obs", "uav_obs", "user_rewards", "uav_rewards", "done"):
            np.testing.assert_array_equal(getattr(one, field), getattr(two, field), strict=True)
        for key, value in one.info.items():
            if isinstance(value, dict):
                for name in value:
                    np.testing.assert_array_equal(value[name], two.info[key][name], strict=True)
            else:
                np.testing.assert_array_equal(value, two.info[key], strict=True)
    for name, array in original.state_dict()["arrays"].items():
        np.testing.assert_array_equal(array, restored.state_dict()["arrays"][name], strict=True)
    assert original.rng.bit_generator.state == restored.rng.bit_generator.state


def test_loading_a_state_of_another_shape_is_refused_and_changes_nothing():
    env = VectorUAVMCS(SMALL, num_envs=2, seed=0)
    env.reset()
    other = VectorUAVMCS(SMALL, num_envs=3, seed=0)
    other.reset()
    before = env.state_dict()
    with pytest.raises(ValueError, match=r"user_position is float64\[3, 4, 2\], expected float64\[2, 4, 2\]"):
        env.load_state_dict(other.state_dict())
    with pytest.raises(ValueError, match="not an environment state"):
        env.load_state_dict({"slot": 0})
    with pytest.raises(ValueError, match="not the state of a PCG64 generator"):
        env.load_state_dict({**before, "rng": {"bit_generator": "MT19937"}})
    after = env.state_dict()
    assert after["rng"] == before["rng"] and all(
        np.array_equal(after["arrays"][k], v) for k, v in before["arrays"].items()
    )
