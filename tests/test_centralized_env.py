"""Tests of mcs.envs.centralized_env.CentralizedEnv: Gymnasium/SB3 checkers, team reward, and PPO
learning on it."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env as gymnasium_check_env
from stable_baselines3 import PPO
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from mcs.envs.centralized_env import ENV_ID, CentralizedEnv
from mcs.envs.vector_env import VIOLATION_NAMES, VectorUAVMCS
from mcs.model.config import ScenarioConfig

SMALL = ScenarioConfig(num_users=4, num_uavs=2, num_slots=6)


@pytest.mark.parametrize("checker", [gymnasium_check_env, sb3_check_env], ids=["gymnasium", "sb3"])
def test_checkers_pass_without_warnings(checker):
    env = gym.make(ENV_ID).unwrapped  # made through the registry, so the render modes are checked too
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        checker(env)


def test_spaces():
    env = CentralizedEnv()
    K, U = 20, 5
    assert (
        env.observation_space.shape == (env.vector.state_dim,) and env.observation_space.dtype == np.float32
    )
    assert env.action_space.shape == (K * (2 + U) + U * (3 + 2 * K),) and env.action_space.dtype == np.float32
    assert (env.action_space.low == -1).all() and (env.action_space.high == 1).all()
    assert np.isfinite(env.observation_space.low).all() and np.isfinite(env.observation_space.high).all()


def test_team_reward_is_the_mean_of_the_agents_rewards_of_the_same_episode():
    env = CentralizedEnv(SMALL)
    vector = VectorUAVMCS(SMALL, num_envs=1)
    state, _ = env.reset(seed=8)
    vector.reset(seed=8)  # gymnasium's np_random(8) is the same PCG64 stream
    rng = np.random.default_rng(0)
    split = SMALL.num_users * (2 + SMALL.num_uavs)
    for n in range(SMALL.num_slots):
        np.testing.assert_array_equal(state, vector.state()[0])
        action = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        state, reward, terminated, truncated, info = env.step(action)
        result = vector.step(action[:split].reshape(1, 4, 4), action[split:].reshape(1, 2, 11))
        agents = np.concatenate([result.user_rewards[0], result.uav_rewards[0]])
        np.testing.assert_allclose(reward, agents.mean(), rtol=1e-12)
        assert terminated is False and truncated == (n == SMALL.num_slots - 1)
        assert info["processed_mbit"] == result.info["processed_mbit"][0]
        assert set(info["violations"]) == set(VIOLATION_NAMES)
        np.testing.assert_allclose(info["user_reward"], result.user_rewards.mean())
    with pytest.raises(RuntimeError, match="episode ended; call reset"):
        env.step(env.action_space.sample())


def test_bad_actions():
    env = CentralizedEnv(SMALL)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(5))
    action = np.zeros(env.action_space.shape)
    action[SMALL.num_users * 4 + 11 + 2] = np.nan  # UAV 1's third entry
    with pytest.raises(ValueError, match="uav_1"):
        env.step(action)


def test_render_rgb_array():
    env = CentralizedEnv(SMALL, render_mode="rgb_array")
    env.reset(seed=0)
    image = env.render()
    assert image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8


def _evaluate(model: PPO, cfg: ScenarioConfig, episodes: int = 8) -> tuple[float, float]:
    """Mean episode team reward and processed Mbit of the deterministic policy on fixed seeds."""
    env = CentralizedEnv(cfg)
    rewards, processed = [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=10_000 + episode)
        total_reward = total_processed = 0.0
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            total_reward += reward
            total_processed += info["processed_mbit"]
            done = terminated or truncated
        rewards.append(total_reward)
        processed.append(total_processed)
    return float(np.mean(rewards)), float(np.mean(processed))


@pytest.mark.slow
def test_ppo_learns():
    """SB3 PPO improves the team reward and the processed data of its deterministic policy.

    A small network (4 users, 2 UAVs) whose UAVs barely move (a_max = 0.01 m/s^2): the UAV
    velocity is not observable, so flying is not learnable in a few thousand steps, while the users'
    time partition and the allocations are (a contextual bandit, hence gamma = 0). Measured with
    seed 0: 48.8 -> 57.2 per episode (seeds 1, 2: 37.1 -> 60.0, 21.4 -> 53.7).
    """
    torch.set_num_threads(1)
    cfg = ScenarioConfig(num_users=4, num_uavs=2, max_accel_mps2=0.01)
    model = PPO(
        "MlpPolicy",
        CentralizedEnv(cfg),
        n_steps=200,
        batch_size=100,
        n_epochs=5,
        gamma=0.0,
        learning_rate=2e-3,
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": [64, 64], "log_std_init": -1.0},
    )
    reward_before, processed_before = _evaluate(model, cfg)
    model.learn(total_timesteps=10_000)
    reward_after, processed_after = _evaluate(model, cfg)
    assert reward_after > reward_before + 0.1 * abs(reward_before), (reward_before, reward_after)
    assert processed_after > processed_before, (processed_before, processed_after)
