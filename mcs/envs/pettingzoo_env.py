"""The crowdsensing network as a PettingZoo ``ParallelEnv``: a thin view of ``VectorUAVMCS(num_envs=1)``.

Agents
    ``user_0 ... user_{K-1}`` then ``uav_0 ... uav_{U-1}`` (all act every slot).

Observation spaces (float32 ``Box``, heterogeneous sizes; book: Modelling decisions, 'Observations and state')
    user: ``Box(0, 1, (5 + 3U,))`` = own ``[x/X, y/Y, 0]``, ``E_k^max/E_hi``, ``o_k/o_hi``, every
    UAV's ``[x/X, y/Y, z/Z_max]`` (+ 3U relative features ``[dx/X, dy/Y, d_h/X]`` with
    ``cfg.user_relative_features``, bounds [-1, 1] and [0, diagonal/X]).
    UAV: ``Box(0, 1, (3U + 1 + 3K,))`` = own position, the other UAVs' positions, ``E_u^max/E_hi``,
    every user's ``[x/X, y/Y, 0]`` (+ K "user chose me last slot" flags with ``cfg.uav_sees_association``).
    ``state()`` / ``state_space``: the concatenation of all observations (users, then UAVs), then
    ``slot / N`` when ``cfg.state_time_feature``.

Action spaces (float32 ``Box(-1, 1)``; book: Modelling decisions, 'From actions to decisions')
    user: ``(2 + U,)`` = raw xi_1, xi_2 and the relaxed association to each UAV.
    UAV: ``(3 + 2K,)`` = acceleration, bandwidth weights per user, CPU weights per user.

Reward
    Per agent, in Mbit per slot: the data it processed (for a UAV: of its users) plus the paper's
    penalties (:mod:`mcs.envs.vector_env` gives the terms).

Episode end
    Truncation after ``cfg.num_slots`` steps: every truncation is True on the last step and the
    agent list empties; terminations are always False. ``step`` after that raises ``RuntimeError``.

Info (every agent, for the slot just played)
    ``processed_mbit`` (the whole network; book: Modelling decisions, 'The processed-data metric'),
    ``objective_mbit`` (paper-literal),
    ``violations`` (constraint name -> count of the slot), ``violating_agents``; users also get
    ``scheduled``, ``association`` (UAV index or -1), ``xi`` and ``local_cpu_hz``.

Bad input: an action dict missing an agent, an unknown agent, a wrong shape, NaN or inf raises
``ValueError`` naming the agent. ``render_mode="rgb_array"`` returns an ``(H, W, 3)`` uint8 picture.
"""

from __future__ import annotations

import numpy as np
from gymnasium import logger
from gymnasium.spaces import Box
from pettingzoo import ParallelEnv

from mcs.envs.render import render_env
from mcs.envs.vector_env import VIOLATION_NAMES, VectorUAVMCS
from mcs.model.config import ScenarioConfig


class UAVMCSEnv(ParallelEnv):
    """PettingZoo parallel view of one crowdsensing network (see the module docstring).

    ``seed`` seeds the environment's generator for a first ``reset()`` without a seed (``None``:
    fresh OS entropy); ``reset(seed=...)`` reseeds, as in Gymnasium.
    """

    metadata = {
        "name": "uav_mcs_v0",
        "render_modes": ["rgb_array"],
        "render_fps": 2,
        "is_parallelizable": True,
    }

    def __init__(
        self, cfg: ScenarioConfig | None = None, render_mode: str | None = None, seed: int | None = None
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.vector = VectorUAVMCS(cfg, num_envs=1, seed=seed)
        self.cfg = self.vector.cfg
        self.render_mode = render_mode
        K, U = self.vector.num_users, self.vector.num_uavs
        self.user_agents = [f"user_{k}" for k in range(K)]
        self.uav_agents = [f"uav_{u}" for u in range(U)]
        self.possible_agents = self.user_agents + self.uav_agents
        self.agents: list[str] = []
        v = self.vector
        self._observation_spaces = {
            **{a: Box(v.user_obs_low, v.user_obs_high, dtype=np.float32) for a in self.user_agents},
            **{a: Box(v.uav_obs_low, v.uav_obs_high, dtype=np.float32) for a in self.uav_agents},
        }
        self._action_spaces = {
            **{a: Box(-1.0, 1.0, (v.user_action_dim,), dtype=np.float32) for a in self.user_agents},
            **{a: Box(-1.0, 1.0, (v.uav_action_dim,), dtype=np.float32) for a in self.uav_agents},
        }
        self.observation_spaces = self._observation_spaces
        self.action_spaces = self._action_spaces
        self.state_space = Box(v.state_low, v.state_high, dtype=np.float32)

    def observation_space(self, agent: str) -> Box:
        """The agent's observation space (the same object every call)."""
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> Box:
        """The agent's action space (the same object every call)."""
        return self._action_spaces[agent]

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode; returns ``(observations, infos)`` dicts keyed by agent."""
        user_obs, uav_obs = self.vector.reset(seed=seed)
        self.agents = list(self.possible_agents)
        return self._observations(user_obs, uav_obs), {agent: {} for agent in self.agents}

    def step(self, actions: dict):
        """One slot for every agent; returns ``(obs, rewards, terminations, truncations, infos)``."""
        if not self.agents:
            raise RuntimeError("episode ended; call reset()")
        user_actions, uav_actions = self._stack_actions(actions)
        result = self.vector.step(user_actions, uav_actions)
        observations = self._observations(result.user_obs, result.uav_obs)
        rewards = dict(zip(self.user_agents, result.user_rewards[0].tolist(), strict=True))
        rewards.update(zip(self.uav_agents, result.uav_rewards[0].tolist(), strict=True))
        terminations = dict.fromkeys(self.agents, False)
        truncations = dict.fromkeys(self.agents, bool(result.done))
        infos = self._infos(result.info)
        if result.done:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """Global state ``(state_dim,)`` float32 (all observations, then slot / N)."""
        return self.vector.state()[0]

    def render(self):
        """The scene as an ``(H, W, 3)`` uint8 array when ``render_mode == "rgb_array"``."""
        if self.render_mode is None:
            logger.warn("render() called with render_mode=None; pass render_mode='rgb_array' to UAVMCSEnv")
            return None

        return render_env(self.vector, 0)

    def close(self) -> None:
        """Nothing to release (the renderer keeps no figure open)."""

    # ------------------------------------------------------------------ conversions
    def _stack_actions(self, actions: dict) -> tuple[np.ndarray, np.ndarray]:
        """The action dict as the (1, K, 2 + U) and (1, U, 3 + 2K) arrays of the vector env."""
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict keyed by agent, got {type(actions).__name__}")
        missing = [agent for agent in self.agents if agent not in actions]
        if missing:
            raise ValueError(f"no action for agent {missing[0]} (missing: {', '.join(missing)})")
        unknown = [agent for agent in actions if agent not in self._action_spaces]
        if unknown:
            raise ValueError(f"unknown agent {unknown[0]!r} in actions")
        v = self.vector
        try:
            user_actions = np.array([actions[a] for a in self.user_agents], dtype=np.float64)
            uav_actions = np.array([actions[a] for a in self.uav_agents], dtype=np.float64)
        except (ValueError, TypeError):
            user_actions = uav_actions = None  # ragged input: name the culprit below
        if (
            user_actions is None
            or user_actions.shape != (v.num_users, v.user_action_dim)
            or uav_actions.shape != (v.num_uavs, v.uav_action_dim)
        ):
            for agent in self.possible_agents:
                expected = self._action_spaces[agent].shape
                shape = np.shape(actions[agent])
                if shape != expected:
                    raise ValueError(f"{agent}: action must have shape {expected}, got {shape}")
        return user_actions[None], uav_actions[None]

    def _observations(self, user_obs: np.ndarray, uav_obs: np.ndarray) -> dict:
        observations = dict(zip(self.user_agents, user_obs[0], strict=True))
        observations.update(zip(self.uav_agents, uav_obs[0], strict=True))
        return observations

    def _infos(self, info: dict) -> dict:
        processed = float(info["processed_mbit"][0])
        objective = float(info["objective_mbit"][0])
        violating = int(info["violating_agents"][0])
        counts = {name: int(info["violations"][name][0]) for name in VIOLATION_NAMES}
        scheduled = info["scheduled"][0].tolist()
        association = info["association"][0].tolist()
        xi = info["xi"][0]
        local_cpu = info["local_cpu_hz"][0].tolist()
        infos = {}
        for k, agent in enumerate(self.user_agents):
            infos[agent] = {
                "processed_mbit": processed,
                "objective_mbit": objective,
                "violations": dict(counts),
                "violating_agents": violating,
                "scheduled": scheduled[k],
                "association": association[k],
                "xi": xi[k].copy(),
                "local_cpu_hz": local_cpu[k],
            }
        for agent in self.uav_agents:
            infos[agent] = {
                "processed_mbit": processed,
                "objective_mbit": objective,
                "violations": dict(counts),
                "violating_agents": violating,
            }
        return infos
