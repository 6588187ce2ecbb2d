"""The whole crowdsensing network as one Gymnasium agent: joint observation, joint action, team reward.

A view of ``VectorUAVMCS(num_envs=1)`` so that a single-agent library (e.g. Stable-Baselines3)
can control every user and UAV at once.

Observation space
    ``Box(low, high, (state_dim,), float32)``: the global state of :meth:`VectorUAVMCS.state
    <mcs.envs.vector_env.VectorUAVMCS.state>` -- all user observations (users in index order, 5 + 3U entries
    each), all UAV observations (3U + 1 + 3K each), then ``slot / N`` when ``cfg.state_time_feature``. Every
    entry lies in [0, 1] (the optional relative features in [-1, 1] and [0, diagonal/X]); the bounds are exact
    limits, not guesses.

Action space
    ``Box(-1, 1, (K (2 + U) + U (3 + 2K),), float32)``: all agents' actions concatenated, users first
    (user 0's 2 + U entries, then user 1's, ...), then the UAVs (3 + 2K each), in the raw units of
    (book: Modelling decisions, 'From actions to decisions').

Reward
    The team reward: the mean over all K + U agents of their per-agent rewards (Mbit per slot with
    the paper's penalties, :mod:`mcs.envs.vector_env`), i.e. ``(sum_k r_k + sum_u r_u) / (K + U)``.

Episode end
    ``truncated`` is True after ``cfg.num_slots`` steps; ``terminated`` is always False. Stepping
    after the end raises ``RuntimeError``.

Info
    ``processed_mbit`` (book: Modelling decisions, 'The processed-data metric'), ``objective_mbit``,
    ``violations`` (name -> count),
    ``violating_agents``, ``user_reward`` and ``uav_reward`` (the means over each agent type).

Seeding follows Gymnasium: ``reset(seed=s)`` seeds ``self.np_random`` (PCG64, the same stream as
``VectorUAVMCS(seed=s)``), and the network draws every random number from that generator.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium.spaces import Box

from mcs.envs.render import render_env
from mcs.envs.vector_env import VIOLATION_NAMES, VectorStep, VectorUAVMCS
from mcs.model.config import ScenarioConfig

#: The Gymnasium id of :class:`CentralizedEnv` (:func:`register`).
ENV_ID = "mcs/UAVMCSCentralized-v0"


def split_joint_actions(actions: np.ndarray, num_users: int, num_uavs: int) -> tuple[np.ndarray, np.ndarray]:
    """Joint actions ``(E, K (2 + U) + U (3 + 2K))``, users first, as ``(E, K, 2 + U)`` and
    ``(E, U, 3 + 2K)``."""
    E = actions.shape[0]
    user_size = num_users * (2 + num_uavs)
    return (
        actions[:, :user_size].reshape(E, num_users, 2 + num_uavs),
        actions[:, user_size:].reshape(E, num_uavs, 3 + 2 * num_users),
    )


def team_rewards(step: VectorStep) -> np.ndarray:
    """The team reward of every environment, ``(E,)``: the mean over all K + U agents of their rewards."""
    num_agents = step.user_rewards.shape[1] + step.uav_rewards.shape[1]
    return (step.user_rewards.sum(axis=1) + step.uav_rewards.sum(axis=1)) / num_agents


class CentralizedEnv(gym.Env):
    """Joint-observation, joint-action, team-reward Gymnasium view (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, cfg: ScenarioConfig | None = None, render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.vector = VectorUAVMCS(cfg, num_envs=1, seed=None)
        self.cfg = self.vector.cfg
        self.render_mode = render_mode
        v = self.vector
        self.num_agents = v.num_users + v.num_uavs
        self.observation_space = Box(v.state_low, v.state_high, dtype=np.float32)
        joint_size = v.num_users * v.user_action_dim + v.num_uavs * v.uav_action_dim
        self.action_space = Box(-1.0, 1.0, (joint_size,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; returns ``(state, info)``."""
        super().reset(seed=seed)
        self.vector.rng = self.np_random  # one generator: the network draws from gymnasium's np_random
        self.vector.reset()
        return self.vector.state()[0], {}

    def step(self, action):
        """Apply the joint action for one slot; returns ``(state, team_reward, False, truncated, info)``."""
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {action.shape}")
        result = self.vector.step(
            *split_joint_actions(action[None], self.vector.num_users, self.vector.num_uavs)
        )
        user_sum = float(result.user_rewards.sum())
        uav_sum = float(result.uav_rewards.sum())
        reward = float(team_rewards(result)[0])
        info = {
            "processed_mbit": float(result.info["processed_mbit"][0]),
            "objective_mbit": float(result.info["objective_mbit"][0]),
            "violations": {name: int(result.info["violations"][name][0]) for name in VIOLATION_NAMES},
            "violating_agents": int(result.info["violating_agents"][0]),
            "user_reward": user_sum / self.vector.num_users,
            "uav_reward": uav_sum / self.vector.num_uavs,
        }
        return self.vector.state()[0], reward, False, bool(result.done), info

    def render(self):
        """The scene as an ``(H, W, 3)`` uint8 array when ``render_mode == "rgb_array"``."""
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'")
            return None

        return render_env(self.vector, 0)


def register() -> None:
    """Register :data:`~mcs.envs.centralized_env.ENV_ID` with Gymnasium (idempotent), so
    ``gymnasium.make(ENV_ID)`` works."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="mcs.envs.centralized_env:CentralizedEnv", max_episode_steps=None)


register()
