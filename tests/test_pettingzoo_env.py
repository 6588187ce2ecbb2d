"""Tests of mcs.envs.pettingzoo_env.UAVMCSEnv: the PettingZoo API and that it is a view of VectorUAVMCS."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from gymnasium.spaces import Box
from pettingzoo.test import parallel_api_test

from mcs.envs.pettingzoo_env import UAVMCSEnv
from mcs.envs.vector_env import VIOLATION_NAMES, VectorUAVMCS
from mcs.model.config import ScenarioConfig

SMALL = ScenarioConfig(num_users=4, num_uavs=2, num_slots=6)


def sample_actions(env: UAVMCSEnv, rng: np.random.Generator) -> dict:
    return {a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents}


def test_parallel_api_test_passes_without_warnings():
    env = UAVMCSEnv(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(env, num_cycles=env.cfg.num_slots + 5)


def test_agents_and_spaces():
    env = UAVMCSEnv()
    K, U = 20, 5
    assert env.possible_agents == [f"user_{k}" for k in range(K)] + [f"uav_{u}" for u in range(U)]
    assert env.agents == []
    for agent in env.possible_agents:
        obs_space, act_space = env.observation_space(agent), env.action_space(agent)
        assert obs_space is env.observation_space(agent) and act_space is env.action_space(agent)
        assert isinstance(obs_space, Box) and obs_space.dtype == np.float32 and act_space.dtype == np.float32
        assert (act_space.low == -1).all() and (act_space.high == 1).all()
        assert np.isfinite(obs_space.low).all() and np.isfinite(obs_space.high).all()
    assert env.observation_space("user_0").shape == (5 + 3 * U,)
    assert env.observation_space("uav_0").shape == (3 * U + 1 + 3 * K,)
    assert env.action_space("user_3").shape == (2 + U,)
    assert env.action_space("uav_4").shape == (3 + 2 * K,)
    assert env.observation_space("user_0") is not env.observation_space("user_1")
    assert env.state_space.shape == (env.vector.state_dim,) and env.state_space.dtype == np.float32


def test_rewards_and_observations_equal_the_vector_env():
    env = UAVMCSEnv(SMALL)
    vector = VectorUAVMCS(SMALL, num_envs=1)
    obs, _ = env.reset(seed=21)
    user_obs, uav_obs = vector.reset(seed=21)
    rng = np.random.default_rng(0)
    for _ in range(SMALL.num_slots):
        np.testing.assert_array_equal(np.stack([obs[a] for a in env.user_agents]), user_obs[0])
        np.testing.assert_array_equal(np.stack([obs[a] for a in env.uav_agents]), uav_obs[0])
        np.testing.assert_array_equal(env.state(), vector.state()[0])
        actions = sample_actions(env, rng)
        obs, rewards, _, _, infos = env.step(actions)
        result = vector.step(
            np.stack([actions[a] for a in env.user_agents])[None],
            np.stack([actions[a] for a in env.uav_agents])[None],
        )
        user_obs, uav_obs = result.user_obs, result.uav_obs
        assert [rewards[a] for a in env.user_agents] == result.user_rewards[0].tolist()
        assert [rewards[a] for a in env.uav_agents] == result.uav_rewards[0].tolist()
        assert infos["uav_1"]["processed_mbit"] == result.info["processed_mbit"][0]


def test_infos_truncations_and_the_end_of_the_episode():
    env = UAVMCSEnv(SMALL)
    env.reset(seed=3)
    rng = np.random.default_rng(1)
    for n in range(SMALL.num_slots):
        obs, rewards, terminations, truncations, infos = env.step(sample_actions(env, rng))
        last = n == SMALL.num_slots - 1
        assert set(obs) == set(rewards) == set(terminations) == set(truncations) == set(infos)
        assert len(obs) == len(env.possible_agents)
        assert not any(terminations.values())
        assert all(t == last for t in truncations.values())
        for agent, info in infos.items():
            assert {"processed_mbit", "objective_mbit", "violations"} <= set(info)
            assert set(info["violations"]) == set(VIOLATION_NAMES)
            assert all(isinstance(v, int) for v in info["violations"].values())
            assert 0.0 <= info["processed_mbit"] <= info["objective_mbit"] + 1e-9
            assert isinstance(rewards[agent], float)
        assert infos["user_0"]["association"] in (-1, 0, 1)
        assert obs["user_0"] in env.observation_space("user_0") and obs["uav_1"] in env.observation_space(
            "uav_1"
        )
        assert env.state() in env.state_space
    assert env.agents == []
    with pytest.raises(RuntimeError, match="episode ended; call reset"):
        env.step({})


def test_same_seed_same_episode():
    def episode(seed):
        env = UAVMCSEnv(SMALL)
        env.reset(seed=seed)
        rng = np.random.default_rng(0)
        return [env.step(sample_actions(env, rng))[1] for _ in range(SMALL.num_slots)]

    assert episode(4) == episode(4)
    assert episode(4) != episode(5)


def test_missing_unknown_and_bad_actions_name_the_agent():
    env = UAVMCSEnv(SMALL)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = sample_actions(env, rng)
    missing = dict(actions)
    del missing["uav_1"]
    with pytest.raises(ValueError, match="uav_1"):
        env.step(missing)
    with pytest.raises(ValueError, match="user_9"):
        env.step({**actions, "user_9": actions["user_0"]})
    bad = dict(actions)
    bad["user_2"] = actions["user_2"].copy()
    bad["user_2"][0] = np.nan
    with pytest.raises(ValueError, match=r"user_2.*nan"):
        env.step(bad)
    bad = dict(actions)
    bad["uav_0"] = np.full(env.action_space("uav_0").shape, np.inf)
    with pytest.raises(ValueError, match=r"uav_0.*inf"):
        env.step(bad)
    bad = dict(actions)
    bad["user_3"] = actions["user_3"][:-1]
    with pytest.raises(ValueError, match=r"user_3: action must have shape \(4,\)"):
        env.step(bad)
    with pytest.raises(ValueError, match="dict"):
        env.step([actions[a] for a in env.agents])
    env.step(actions)  # the episode goes on after rejected actions
    assert env.vector.slot == 1


def test_rejects_an_unknown_render_mode():
    with pytest.raises(ValueError, match="render_mode"):
        UAVMCSEnv(render_mode="human")
