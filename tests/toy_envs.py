"""A toy PettingZoo ParallelEnv with heterogeneous agents and a known optimum, for the trainer tests.

``TargetEnv``: every step each agent observes a fresh vector ``o ~ U[-1, 1]^d`` (its own size) and is
rewarded ``-||a - target(o)||^2`` for its action ``a`` in [-1, 1]^m (its own size), where ``target`` is
a fixed linear map whose values stay inside [-0.8, 0.8]. The best policy is ``a = target(o)`` with
reward 0; a policy that ignores the observation earns the variance of the target, about -0.1 per
dimension. Episodes last ``episode_length`` steps. No ``state()``: the trainer's global state is the
concatenation of the observations.

``TYPED_SPACES``: agents of three types with other names than the book's (``scout_0``, ``scout_1``,
``relay_0``, ``base_0``), for ``TargetEnv(agents=tuple(TYPED_SPACES), spaces=TYPED_SPACES)``.
"""

from __future__ import annotations

import numpy as np
from gymnasium.spaces import Box
from pettingzoo import ParallelEnv

# agent name -> (observation size, weight matrix of target(o) = W @ o)
AGENT_SPACES = {
    "alpha": (3, np.array([[0.4, 0.4, 0.0], [0.0, 0.4, -0.4]])),
    "beta": (5, np.array([[0.25, 0.25, 0.25, 0.0, 0.0]])),
}
TYPED_SPACES = {
    "scout_0": (2, np.array([[0.5, -0.3]])),
    "scout_1": (2, np.array([[0.2, 0.6]])),
    "relay_0": (3, np.array([[0.4, 0.0, 0.4], [0.0, -0.5, 0.2]])),
    "base_0": (2, np.array([[-0.4, 0.4]])),
}


class TargetEnv(ParallelEnv):
    """See the module docstring. ``agents``: which of ``spaces`` (default :data:`AGENT_SPACES`) take part."""

    metadata = {"name": "target_v0", "render_modes": []}

    def __init__(
        self, agents: tuple[str, ...] = ("alpha", "beta"), episode_length: int = 5, spaces: dict | None = None
    ):
        self.possible_agents = list(agents)
        self.agent_spaces = AGENT_SPACES if spaces is None else spaces
        self.agents: list[str] = []
        self.episode_length = episode_length
        self._spaces = {
            a: (
                Box(-1.0, 1.0, (self.agent_spaces[a][0],), dtype=np.float32),
                Box(-1.0, 1.0, (self.agent_spaces[a][1].shape[0],), dtype=np.float32),
            )
            for a in agents
        }
        self.rng = np.random.default_rng(0)
        self._obs: dict[str, np.ndarray] = {}
        self._t = 0

    def observation_space(self, agent):
        return self._spaces[agent][0]

    def action_space(self, agent):
        return self._spaces[agent][1]

    def target(self, agent: str, obs: np.ndarray) -> np.ndarray:
        """The optimal action of ``agent`` for observation(s) ``obs`` (..., d)."""
        return obs @ self.agent_spaces[agent][1].T

    def _draw(self) -> dict:
        self._obs = {
            a: self.rng.uniform(-1.0, 1.0, self.agent_spaces[a][0]).astype(np.float32) for a in self.agents
        }
        return dict(self._obs)

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        self._t = 0
        return self._draw(), {a: {} for a in self.agents}

    def step(self, actions):
        rewards = {
            a: -float(np.sum((np.asarray(actions[a], dtype=np.float64) - self.target(a, self._obs[a])) ** 2))
            for a in self.agents
        }
        self._t += 1
        done = self._t >= self.episode_length
        terminations = dict.fromkeys(self.agents, False)
        truncations = dict.fromkeys(self.agents, done)
        obs = self._draw()
        infos = {a: {} for a in self.agents}
        if done:
            self.agents = []
        return obs, rewards, terminations, truncations, infos
