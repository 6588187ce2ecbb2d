"""mcs.analysis.oracles: the rules replay the UAV trajectories exactly, predict what the environment computes,
are optimal where they claim to be (brute force), and stay below the upper bound."""

from __future__ import annotations

import numpy as np
import pytest

from mcs.analysis.bounds import upper_bounds
from mcs.analysis.oracles import (
    ObservedRule,
    best_partition,
    fit_rules,
    lattice,
    oracles,
    record_accelerations,
    run_rule,
    slot_state,
    slot_values,
)
from mcs.baselines.heuristic import HeuristicPolicy
from mcs.envs.evaluate import RandomPolicy, evaluate
from mcs.envs.vector_env import XI_EPS, VectorUAVMCS
from mcs.model.config import ScenarioConfig

CFG = ScenarioConfig()
SMALL = ScenarioConfig(num_users=3, num_uavs=2, num_slots=3)
SEED = 20_000


def test_the_fixed_rule_on_the_heuristics_trajectories_is_the_heuristic():
    heuristic = HeuristicPolicy(CFG, xi=(0.45, 0.3))
    expected = evaluate(heuristic, CFG, episodes=6, seed=SEED)["processed_mbit_episodes"]
    (accel,) = record_accelerations(heuristic, CFG, 6, SEED)
    run = run_rule(CFG, SEED, accel, "fixed", xi=(0.45, 0.3))
    assert run["processed_mbit_episodes"] == expected  # bitwise: the same decisions, the same episodes
    np.testing.assert_allclose(run["predicted_mbit_episodes"], expected, rtol=1e-12)


def test_the_replayed_accelerations_fly_the_uavs_exactly_as_the_policy_did():
    policy = RandomPolicy(CFG, seed=4)
    (accel,) = record_accelerations(policy, CFG, 3, SEED)
    env = VectorUAVMCS(CFG, num_envs=3, seed=SEED)
    user_obs, uav_obs = env.reset(seed=SEED)
    mine = RandomPolicy(CFG, seed=4)
    flown = []
    for _ in range(CFG.num_slots):
        step = env.step(*mine.act(user_obs, uav_obs))
        user_obs, uav_obs = step.user_obs, step.uav_obs
        flown.append(env.uav_position.copy())
    replay = VectorUAVMCS(CFG, num_envs=3, seed=SEED)
    user_obs, _ = replay.reset(seed=SEED)
    for n in range(CFG.num_slots):
        users = HeuristicPolicy(CFG).user_actions(user_obs)
        uavs = np.ones((3, CFG.num_uavs, 3 + 2 * CFG.num_users))
        uavs[..., :3] = accel[:, n]
        user_obs = replay.step(users, uavs).user_obs
        np.testing.assert_array_equal(replay.uav_position, flown[n])


@pytest.mark.parametrize("rule", ["full", "observed"])
def test_each_rules_prediction_is_what_the_environment_processes(rule):
    policy = HeuristicPolicy(CFG, xi=(0.45, 0.3))
    (accel,) = record_accelerations(policy, CFG, 4, SEED)
    observed = None
    if rule == "observed":
        seen = run_rule(CFG, SEED + 1, accel, "fixed", xi=(0.5, 0.5), collect=True)
        _, observed = fit_rules(seen["values"], seen["features"])
    run = run_rule(CFG, SEED, accel, rule, observed=observed)
    np.testing.assert_allclose(run["predicted_mbit_episodes"], run["processed_mbit_episodes"], rtol=1e-10)


def test_full_information_beats_every_rule_on_every_user_slot():
    heuristic = HeuristicPolicy(CFG, xi=(0.45, 0.3))
    (accel,) = record_accelerations(heuristic, CFG, 4, SEED)
    seen = run_rule(CFG, SEED + 1, accel, "fixed", xi=(0.5, 0.5), collect=True)
    fixed, observed = fit_rules(seen["values"], seen["features"])
    full = run_rule(CFG, SEED, accel, "full")["predicted_mbit_episodes"]
    for other in (
        run_rule(CFG, SEED, accel, "fixed", xi=fixed),
        run_rule(CFG, SEED, accel, "observed", observed=observed),
    ):
        assert np.all(np.asarray(full) >= np.asarray(other["predicted_mbit_episodes"]) - 1e-9)
    assert np.mean(full) > 1.1 * np.mean(
        run_rule(CFG, SEED, accel, "fixed", xi=fixed)["predicted_mbit_episodes"]
    )


def test_full_information_partition_matches_a_brute_force_search():
    env = VectorUAVMCS(SMALL, num_envs=2, seed=SEED)
    env.reset(seed=SEED)
    state = slot_state(env, np.array([[0, 1, 1], [1, 1, 0]]))
    chosen, value = best_partition(SMALL, state)
    fine = np.linspace(XI_EPS, 1.0 - XI_EPS, 981)  # step 0.001
    a, b = (v.ravel() for v in np.meshgrid(fine, fine, indexing="ij"))
    brute = slot_values(SMALL, state, a, b).max(axis=-1)  # every user-slot over ~960 000 partitions
    assert np.all(brute > 0)
    # at least the brute force's best point, and no further above it than a 0.001 grid can miss
    assert np.all(value >= brute - 1e-12) and np.all(value <= brute * (1 + 2e-3))
    again = slot_values(SMALL, state, chosen[..., 0:1], chosen[..., 1:2])[..., 0]
    np.testing.assert_allclose(again, value, rtol=1e-12)


def test_fit_rules_picks_the_best_partition_of_each_cell():
    grid = lattice()
    rng = np.random.default_rng(0)
    features = rng.uniform(0, 1, (400, 3))
    features[:, 0] = np.where(np.arange(400) % 2, 0.8, 0.2)  # two groups, split by the median edge
    best_index = np.where(features[:, 0] > 0.5, 10, 700)  # the best partition depends on feature 0
    values = rng.uniform(0.0, 0.5, (400, len(grid)))
    values[np.arange(400), best_index] = 1.0
    fixed, rule = fit_rules(values, features, bins=2)
    assert isinstance(rule, ObservedRule)
    chosen = rule.table[rule.cells(features)]
    np.testing.assert_array_equal(chosen, grid[best_index])
    assert tuple(fixed) in {tuple(grid[10]), tuple(grid[700])}
    with pytest.raises(ValueError, match="values must be"):
        fit_rules(values[:, :5], features)


def test_run_rule_refuses_bad_input():
    accel = np.zeros((2, CFG.num_slots, CFG.num_uavs, 3))
    with pytest.raises(ValueError, match="rule must be one of"):
        run_rule(CFG, SEED, accel, "greedy")
    with pytest.raises(ValueError, match="accelerations must have shape"):
        run_rule(CFG, SEED, accel[:, :3], "full")
    with pytest.raises(ValueError, match="needs xi"):
        run_rule(CFG, SEED, accel, "fixed")
    with pytest.raises(ValueError, match="observed=ObservedRule"):
        run_rule(CFG, SEED, accel, "observed")


def test_no_rule_exceeds_the_upper_bound():
    small = ScenarioConfig(num_users=6, num_uavs=2, num_slots=4)
    result = oracles(HeuristicPolicy(small), small, 10_000, SEED, episodes=4)
    bound = np.asarray(
        upper_bounds(small, 4, SEED, depth=2, search_points=4, search_iterations=5)["bound_mbit_episodes"]
    )
    for rule in ("fixed", "observed", "full"):
        assert np.all(np.asarray(result[rule]["processed_mbit_episodes"]) <= bound)
    assert result["full"]["processed_mbit_mean"] >= result["fixed"]["processed_mbit_mean"]
