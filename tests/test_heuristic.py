"""mcs.baselines.heuristic: nearest-UAV association, equal splits, centroid-seeking UAVs, the grid search."""

import numpy as np
import pytest

from mcs.baselines.heuristic import (
    HeuristicPolicy,
    grid_search_partition,
    heuristic_policy,
    xi_to_raw,
)
from mcs.envs.evaluate import EVAL_SEED, ConstantPolicy, RandomPolicy, evaluate
from mcs.envs.vector_env import XI_EPS, VectorUAVMCS
from mcs.model.channel import link_distance
from mcs.model.config import ScenarioConfig

CFG = ScenarioConfig()
K, U, N = CFG.num_users, CFG.num_uavs, CFG.num_slots


@pytest.fixture(scope="module")
def tuned():
    """The paper scenario's heuristic, grid search included (memoised for the whole process)."""
    return heuristic_policy(CFG)


def _rollout(policy, cfg=CFG, num_envs=16, seed=EVAL_SEED):
    """Yield (env, user_obs, uav_obs, user_actions, uav_actions, step) for every slot of one episode."""
    env = VectorUAVMCS(cfg, num_envs=num_envs, seed=seed)
    user_obs, uav_obs = env.reset(seed=seed)
    policy.reset(num_envs)
    for _ in range(cfg.num_slots):
        user_a, uav_a = policy.act(user_obs, uav_obs)
        before = {
            "user_position": env.user_position.copy(),
            "uav_position": env.uav_position.copy(),
            "uav_velocity": env.uav_velocity.copy(),
        }
        step = env.step(user_a, uav_a)
        yield before, user_obs, uav_obs, user_a, uav_a, step
        user_obs, uav_obs = step.user_obs, step.uav_obs


def test_heuristic_beats_random_and_zero_action_clearly(tuned):
    heuristic = evaluate(tuned, CFG, episodes=64)
    zero = evaluate(ConstantPolicy(), CFG, episodes=64)
    random = evaluate(RandomPolicy(CFG, seed=0), CFG, episodes=64)
    # measured (64 held-out episodes): ~994, ~674 and ~410 Mbit per episode
    assert heuristic["processed_mbit_mean"] > 1.3 * zero["processed_mbit_mean"]
    assert zero["processed_mbit_mean"] > 1.3 * random["processed_mbit_mean"]
    gap = heuristic["processed_mbit_mean"] - zero["processed_mbit_mean"]
    assert gap > 5 * (heuristic["processed_mbit_ci95"] + zero["processed_mbit_ci95"])
    # it flies safely: the UAV constraints almost never break (spawned too close is unavoidable)
    assert heuristic["violation_rate_area"] < 0.002
    assert heuristic["violation_rate_separation"] < 0.005
    assert heuristic["violation_rate_uav_energy"] < 0.002


def test_association_is_the_nearest_uav_and_uavs_infer_it(tuned):
    for before, _, uav_obs, _, _, step in _rollout(tuned):
        # from the environment's own float64 positions, the 3-D distance of the channel
        distance = link_distance(before["user_position"], before["uav_position"])  # (E, K, U)
        assert np.all(step.info["scheduled"])
        assert np.array_equal(step.info["association"], distance.argmin(axis=-1))
        # each UAV's reconstruction from its own observation is exactly the users' choice
        inferred = tuned.inferred_association(uav_obs)  # (E, U, K)
        assert np.array_equal(inferred, step.info["association"][:, None, :] == np.arange(U)[:, None])


def test_bandwidth_and_cpu_are_split_equally_among_a_uavs_users(tuned):
    for _, _, _, _, uav_a, step in _rollout(tuned):
        assert np.all(uav_a[..., 3:] == 1.0)
        association = step.info["association"]
        members = (association[..., None] == np.arange(U)).sum(axis=1)  # (E, U)
        users_of_my_uav = np.take_along_axis(members, association, axis=1)  # (E, K)
        np.testing.assert_allclose(step.info["bandwidth_hz"], CFG.bandwidth_hz / users_of_my_uav, rtol=1e-14)
        np.testing.assert_allclose(step.info["uav_cpu_hz"], CFG.uav_cpu_hz / users_of_my_uav, rtol=1e-14)


def test_time_partition_is_the_chosen_one(tuned):
    # the action map (book: Modelling decisions, 'From actions to decisions')
    mapped = XI_EPS + (1 - 2 * XI_EPS) * (xi_to_raw(tuned.xi) + 1) / 2
    np.testing.assert_allclose(mapped, tuned.xi, rtol=1e-14)
    _, _, _, _, _, step = next(_rollout(tuned, num_envs=2))
    np.testing.assert_allclose(step.info["xi"], np.broadcast_to(tuned.xi, (2, K, 2)), rtol=1e-12)


def test_uavs_fly_towards_their_users_centroid_and_estimate_velocity_exactly(tuned):
    distances = []
    for before, _, _, user_a, _, _ in _rollout(tuned, num_envs=32):
        # the velocity memory reproduces the environment's hidden UAV velocity
        np.testing.assert_allclose(tuned.velocity_estimate, before["uav_velocity"], atol=1e-4)
        choice = user_a[..., 2:].argmax(axis=-1)
        mine = choice[:, None, :] == np.arange(U)[:, None]  # (E, U, K)
        count = mine.sum(axis=-1)
        total = (mine[..., None] * before["user_position"][:, None]).sum(axis=2)
        centroid = total / np.maximum(count, 1)[..., None]
        gap = np.linalg.norm(before["uav_position"][..., :2] - centroid, axis=-1)
        distances.append(gap[count > 0].mean())
    # measured: ~176 m at the start, ~34 m at the last slot
    assert distances[-1] < 0.4 * distances[0]
    assert np.mean(distances[N // 2 :]) < np.mean(distances[: N // 2])


def test_a_new_episode_is_detected_without_reset(tuned):
    class NoReset:
        """The heuristic without its reset method: it must detect the episode start itself."""

        def __init__(self, policy):
            self.policy = policy

        def act(self, user_obs, uav_obs, deterministic=True):
            return self.policy.act(user_obs, uav_obs, deterministic)

    policy = HeuristicPolicy(CFG, xi=tuned.xi)
    with_reset = evaluate(policy, CFG, episodes=12, num_envs=4)
    without = evaluate(NoReset(HeuristicPolicy(CFG, xi=tuned.xi)), CFG, episodes=12, num_envs=4)
    assert without == with_reset


def test_grid_search_picks_the_best_point_of_its_grid(tuned):
    search = tuned.search
    assert tuned.xi == search.xi
    assert search.processed_mbit == max(search.values.values())
    assert len(search.values) >= 25 + 3 * 8  # the 5 x 5 coarse grid, then three hill climbs
    policy = HeuristicPolicy(CFG, xi=search.xi)
    assert (
        evaluate(policy, CFG, episodes=search.episodes, seed=search.seed)["processed_mbit_mean"]
        == search.processed_mbit
    )
    step = search.lattice_step
    for d1 in (-step, 0.0, step):
        for d2 in (-step, 0.0, step):
            if d1 == d2 == 0.0:
                continue
            neighbour = (search.xi[0] + d1, search.xi[1] + d2)
            if not all(XI_EPS <= v <= 1 - XI_EPS for v in neighbour):
                continue
            value = evaluate(
                HeuristicPolicy(CFG, xi=neighbour), CFG, episodes=search.episodes, seed=search.seed
            )["processed_mbit_mean"]
            assert value <= search.processed_mbit
    # the search ran on training seeds, below the evaluation seeds
    batches = -(-search.episodes // 64)  # evaluate's batches use seeds seed, ..., seed + batches - 1
    assert search.seed + batches - 1 < EVAL_SEED
    assert search.seconds < 60.0  # ~7 s on one core of the dev machine


def test_heuristic_policy_memoises_per_cfg(tuned):
    assert heuristic_policy(CFG).search is tuned.search
    assert heuristic_policy(CFG, xi=(0.3, 0.6)).xi == (0.3, 0.6)


def test_grid_search_on_another_scenario():
    small = ScenarioConfig(num_users=6, num_uavs=2, num_slots=5)
    search = grid_search_partition(small, episodes=8, seed=1, coarse=(8, 24, 32), refine=(2, 1))
    assert search.processed_mbit == max(search.values.values())
    best = (round(search.xi[0] * 40), round(search.xi[1] * 40))
    for d1 in (-1, 0, 1):
        for d2 in (-1, 0, 1):
            if not (1 <= best[0] + d1 <= 39 and 1 <= best[1] + d2 <= 39):
                continue
            point = ((best[0] + d1) / 40, (best[1] + d2) / 40)
            assert search.values[point] <= search.processed_mbit
    policy = HeuristicPolicy(small, xi=search.xi)
    user_obs, uav_obs = VectorUAVMCS(small, num_envs=3).reset()
    user_a, uav_a = policy.act(user_obs, uav_obs)
    assert user_a.shape == (3, 6, 4) and uav_a.shape == (3, 2, 15)
    assert np.all(np.abs(user_a) <= 1.0) and np.all(np.abs(uav_a) <= 1.0 + 1e-12)


def test_bad_inputs_raise_value_error():
    with pytest.raises(ValueError, match="xi"):
        HeuristicPolicy(CFG, xi=(0.5, 1.2))
    with pytest.raises(ValueError, match="xi"):
        HeuristicPolicy(CFG, xi=(0.5,))
    with pytest.raises(ValueError, match="episodes"):
        grid_search_partition(CFG, episodes=0)
    with pytest.raises(ValueError, match="coarse"):
        grid_search_partition(CFG, coarse=(0, 50))
    with pytest.raises(ValueError, match="refine"):
        grid_search_partition(CFG, refine=(4, 2))
    user_obs, uav_obs = VectorUAVMCS(ScenarioConfig(num_users=3), num_envs=1).reset()
    with pytest.raises(ValueError, match="observations"):
        HeuristicPolicy(CFG).act(user_obs, uav_obs)


def test_reset_announces_the_batch_size():
    small = ScenarioConfig(num_users=3, num_uavs=2)
    policy = HeuristicPolicy(small, xi=(0.5, 0.5))
    user_obs, uav_obs = VectorUAVMCS(small, num_envs=2, seed=0).reset()
    policy.reset(2)
    assert policy.num_envs == 2
    policy.act(user_obs, uav_obs)
    with pytest.raises(ValueError, match=r"observations of 1 environments, but reset\(num_envs=2\)"):
        policy.act(user_obs[:1], uav_obs[:1])
    policy.reset()  # announces nothing: any batch size is accepted
    policy.act(user_obs[:1], uav_obs[:1])
    for bad in (0, True, 2.5):
        with pytest.raises(ValueError, match="num_envs"):
            policy.reset(bad)
