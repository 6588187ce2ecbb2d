"""mcs.envs.evaluate: the numbers equal a manual loop, the violation rate's definition, argument checks."""

import math

import numpy as np
import pytest

from mcs.envs.evaluate import (
    EVAL_SEED,
    ConstantPolicy,
    Policy,
    RandomPolicy,
    Resettable,
    confidence_half_width,
    evaluate,
    play,
)
from mcs.envs.vector_env import VectorUAVMCS
from mcs.model.config import ScenarioConfig

CFG = ScenarioConfig()
K, U, N = CFG.num_users, CFG.num_uavs, CFG.num_slots


def _manual(policy, cfg, batches):
    """The metric's sums by hand: ``batches`` = [(seed, num_envs), ...]."""
    processed, objective, user_ret, uav_ret = [], [], [], []
    counts = {name: 0 for name in ("user_energy", "data", "uav_energy", "area", "separation", "uav_idle_cpu")}
    violating = 0
    for seed, size in batches:
        env = VectorUAVMCS(cfg, num_envs=size, seed=seed)
        user_obs, uav_obs = env.reset(seed=seed)
        p = np.zeros(size)
        o = np.zeros(size)
        ur = np.zeros(size)
        vr = np.zeros(size)
        for _ in range(cfg.num_slots):
            step = env.step(*policy.act(user_obs, uav_obs))
            p += step.info["processed_mbit"]
            o += step.info["objective_mbit"]
            ur += step.user_rewards.mean(axis=1)
            vr += step.uav_rewards.mean(axis=1)
            violating += step.info["violating_agents"].sum()
            for name in counts:
                counts[name] += step.info["violations"][name].sum()
            user_obs, uav_obs = step.user_obs, step.uav_obs
        assert step.done
        processed += list(p)
        objective += list(o)
        user_ret += list(ur)
        uav_ret += list(vr)
    return np.array(processed), np.array(objective), np.array(user_ret), np.array(uav_ret), counts, violating


def _some_constant_policy():
    rng = np.random.default_rng(7)
    return ConstantPolicy(rng.uniform(-1, 1, (K, 2 + U)), rng.uniform(-1, 1, (U, 3 + 2 * K)))


def test_evaluate_equals_a_manual_loop_exactly():
    policy = _some_constant_policy()
    # 5 episodes in batches of 2: seeds 123, 124, 125 with 2, 2 and 1 environments
    result = evaluate(policy, CFG, episodes=5, seed=123, num_envs=2)
    batches = [(123, 2), (124, 2), (125, 1)]
    processed, objective, user_ret, uav_ret, counts, violating = _manual(policy, CFG, batches)
    assert result["episodes"] == 5
    assert result["processed_mbit_episodes"] == processed.tolist()
    assert result["processed_mbit_mean"] == processed.mean()
    assert result["processed_mbit_std"] == processed.std(ddof=1)
    assert result["objective_mbit_mean"] == objective.mean()
    assert result["objective_mbit_episodes"] == objective.tolist()
    assert result["user_reward_mean"] == user_ret.mean()
    assert result["uav_reward_mean"] == uav_ret.mean()
    assert result["violation_rate"] == violating / (5 * N * (K + U))
    for name in ("user_energy", "data", "uav_idle_cpu"):
        assert result[f"violation_rate_{name}"] == counts[name] / (5 * N * K)
    for name in ("uav_energy", "area", "separation"):
        assert result[f"violation_rate_{name}"] == counts[name] / (5 * N * U)
    assert result["processed_mbit_mean"] > 0.0


def test_default_batch_is_one_batch_from_the_eval_seed():
    policy = ConstantPolicy()
    result = evaluate(policy, CFG, episodes=3)
    processed, *_ = _manual(policy, CFG, [(EVAL_SEED, 3)])
    assert result["processed_mbit_episodes"] == processed.tolist()
    # more than 64 episodes: batches of 64 then the rest, seeds EVAL_SEED, EVAL_SEED + 1
    small = ScenarioConfig(num_users=2, num_uavs=2, num_slots=2)
    result = evaluate(ConstantPolicy(), small, episodes=70)
    processed, *_ = _manual(ConstantPolicy(), small, [(EVAL_SEED, 64), (EVAL_SEED + 1, 6)])
    assert result["processed_mbit_episodes"] == processed.tolist()


def test_ci95_is_the_t_interval():
    # values 1, 2, 3, 4: s = sqrt(5/3), t_{0.975, 3} = 3.182446305284263
    expected = 3.182446305284263 * math.sqrt(5 / 3) / 2
    assert confidence_half_width([1.0, 2.0, 3.0, 4.0]) == pytest.approx(expected, rel=1e-12)
    assert math.isnan(confidence_half_width([5.0]))
    result = evaluate(ConstantPolicy(), CFG, episodes=1)
    assert result["processed_mbit_std"] == 0.0 and math.isnan(result["processed_mbit_ci95"])
    result = evaluate(ConstantPolicy(), CFG, episodes=4)
    assert result["processed_mbit_ci95"] == pytest.approx(
        confidence_half_width(result["processed_mbit_episodes"]), rel=1e-15
    )


@pytest.mark.filterwarnings("ignore::mcs.model.config.ImplausibleScenarioWarning")  # a 10 m area on purpose
def test_violation_rates_of_a_hand_constructed_case():
    """A 10 m x 10 m area at one altitude: every pair of UAVs is closer than d_min = 50 m, always.

    Users stay unscheduled (every beta raw -1) with xi1 = eps, so they break nothing and process
    nothing; each UAV accelerates at a_max = 3 m/s^2 along +x from rest. Unclamped, it has moved
    1.5 m after slot 0, 6 m after slot 1 and 13.5 m after slot 2; at the wall its velocity is kept,
    so it is out of the area in slot 0 iff x0 > 8.5, in slot 1 iff x0 > 4, and in every slot from 2 on.
    """
    cfg = ScenarioConfig(area_x_m=10.0, area_y_m=10.0, altitude_min_m=100.0, altitude_max_m=100.0)
    user_action = -np.ones(2 + U)
    uav_action = np.concatenate([[1.0, 0.0, 0.0], np.ones(2 * K)])
    policy = ConstantPolicy(user_action, uav_action)
    episodes, seed = 3, 42
    result = evaluate(policy, cfg, episodes=episodes, seed=seed)
    x0 = VectorUAVMCS(cfg, num_envs=episodes, seed=seed)
    x0.reset(seed=seed)
    x0 = x0.uav_position[..., 0]
    out_slots = (N - 2) + (x0 > 4.0) + (x0 > 8.5)
    assert result["violation_rate_separation"] == 1.0
    assert result["violation_rate_area"] == pytest.approx(out_slots.sum() / (episodes * N * U), abs=1e-15)
    assert result["violation_rate_user_energy"] == 0.0
    assert result["violation_rate_data"] == 0.0
    # every UAV breaks the separation in every slot, no user breaks anything: U / (K + U)
    assert result["violation_rate"] == pytest.approx(U / (K + U), abs=1e-15)
    assert result["processed_mbit_mean"] == 0.0 and result["objective_mbit_mean"] == 0.0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"episodes": 0}, "episodes"),
        ({"episodes": -3}, "episodes"),
        ({"episodes": 2.5}, "episodes"),
        ({"episodes": True}, "episodes"),
        ({"seed": -1}, "seed"),
        ({"seed": 1.0}, "seed"),
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": "8"}, "num_envs"),
        ({"cfg": {"num_users": 3}}, "cfg"),
    ],
)
def test_bad_arguments_raise_value_error(kwargs, field):
    with pytest.raises(ValueError, match=field):
        evaluate(ConstantPolicy(), **kwargs)


def test_a_policy_without_act_is_rejected():
    with pytest.raises(ValueError, match="policy"):
        evaluate(object(), CFG, episodes=1)


def test_evaluate_resets_a_stateful_policy_before_every_batch():
    class Recorder(ConstantPolicy):
        def __init__(self):
            super().__init__()
            self.resets = []
            self.calls = 0

        def reset(self, num_envs):
            self.resets.append((num_envs, self.calls))

        def act(self, user_obs, uav_obs, deterministic=True):
            assert deterministic is True
            self.calls += 1
            return super().act(user_obs, uav_obs)

    policy = Recorder()
    evaluate(policy, CFG, episodes=5, num_envs=2)
    assert policy.resets == [(2, 0), (2, N), (1, 2 * N)]


def test_random_policy_is_uniform_and_reproducible():
    env = VectorUAVMCS(CFG, num_envs=4, seed=0)
    user_obs, uav_obs = env.reset()
    user_a, uav_a = RandomPolicy(CFG, seed=3).act(user_obs, uav_obs)
    assert user_a.shape == (4, K, 2 + U) and uav_a.shape == (4, U, 3 + 2 * K)
    assert user_a.min() >= -1.0 and user_a.max() <= 1.0 and uav_a.min() >= -1.0 and uav_a.max() <= 1.0
    # mean of U(-1, 1) is 0, std 1/sqrt(3): 4*(20*7 + 5*43) = 1420 draws
    draws = np.concatenate([user_a.ravel(), uav_a.ravel()])
    assert abs(draws.mean()) < 4 * (1 / math.sqrt(3)) / math.sqrt(draws.size)
    again = RandomPolicy(CFG, seed=3).act(user_obs, uav_obs)
    assert np.array_equal(again[0], user_a) and np.array_equal(again[1], uav_a)
    other = RandomPolicy(CFG, seed=4).act(user_obs, uav_obs)
    assert not np.array_equal(other[0], user_a)
    first = evaluate(RandomPolicy(CFG, seed=1), CFG, episodes=2)
    assert evaluate(RandomPolicy(CFG, seed=1), CFG, episodes=2) == first
    with pytest.raises(ValueError, match="seed"):
        RandomPolicy(CFG, seed=-2)


def test_constant_policy_broadcasts_and_checks():
    env = VectorUAVMCS(CFG, num_envs=2, seed=0)
    user_obs, uav_obs = env.reset()
    user_a, uav_a = ConstantPolicy(0.25, np.arange(3 + 2 * K) / 100).act(user_obs, uav_obs)
    assert user_a.shape == (2, K, 2 + U) and np.all(user_a == 0.25)
    assert np.array_equal(uav_a[1, 3], np.arange(3 + 2 * K) / 100)
    with pytest.raises(ValueError, match="user_action"):
        ConstantPolicy(np.zeros(3)).act(user_obs, uav_obs)
    with pytest.raises(ValueError, match="uav_action"):
        ConstantPolicy(0.0, np.nan)


def test_a_policy_is_evaluated_in_its_own_scenario_unless_told_otherwise():
    from mcs.agents.train import train
    from mcs.baselines.heuristic import HeuristicPolicy
    from mcs.envs.evaluate import policy_scenario

    wide = ScenarioConfig(area_x_m=3000.0, area_y_m=3000.0)
    heuristic = HeuristicPolicy(wide, xi=(0.45, 0.3))
    own = evaluate(heuristic, episodes=2)
    assert own == evaluate(heuristic, wide, episodes=2)
    assert (
        own["processed_mbit_mean"] != evaluate(heuristic, ScenarioConfig(), episodes=2)["processed_mbit_mean"]
    )
    small = ScenarioConfig(num_users=3, num_uavs=2, num_slots=4)
    trained = train("mlp-happo", small, episodes=4, seed=0, num_envs=2, progress=False).policy
    assert policy_scenario(trained) == small
    assert evaluate(trained, episodes=2) == evaluate(trained, small, episodes=2)
    with pytest.raises(
        ValueError, match="made for K=3 users and U=2 UAVs, but the scenario has K=20 and U=5"
    ):
        evaluate(trained, ScenarioConfig(), episodes=2)
    assert policy_scenario(ConstantPolicy()) is None  # says nothing: the paper's scenario


def test_scenario_for_applies_overrides_to_the_scenario_it_chooses():
    from mcs.baselines.heuristic import HeuristicPolicy
    from mcs.envs.evaluate import scenario_for

    wide = ScenarioConfig(area_x_m=3000.0, area_y_m=3000.0)
    heuristic = HeuristicPolicy(wide, xi=(0.45, 0.3))
    assert scenario_for(heuristic) == wide  # its own
    assert scenario_for(heuristic, None, {"num_slots": 10}) == wide.replace(num_slots=10)
    assert scenario_for(heuristic, ScenarioConfig(), {"num_slots": 10}) == ScenarioConfig(num_slots=10)
    assert scenario_for(ConstantPolicy(), None, {"num_slots": 10}) == ScenarioConfig(num_slots=10)
    with pytest.raises(
        ValueError, match="made for K=20 users and U=5 UAVs, but the scenario has K=20 and U=2"
    ):
        scenario_for(heuristic, None, {"num_uavs": 2})


def test_play_resets_a_resettable_policy_once_and_plays_every_slot():
    class Counting(ConstantPolicy):
        def __init__(self):
            super().__init__()
            self.resets = []

        def reset(self, num_envs=None):
            self.resets.append(num_envs)

    policy, env = Counting(), VectorUAVMCS(CFG, num_envs=3, seed=5)
    slots = list(play(policy, env, *env.reset(seed=5)))
    assert isinstance(policy, Resettable) and policy.resets == [3]
    assert len(slots) == CFG.num_slots and slots[-1].step.done and not slots[0].step.done
    assert slots[0].user_actions.shape == (3, CFG.num_users, env.user_action_dim)
    assert isinstance(ConstantPolicy(), Policy) and not isinstance(ConstantPolicy(), Resettable)
    assert not isinstance(object(), Policy)
