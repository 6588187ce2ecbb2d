"""The vectorised multi-agent interface that the HAPPO trainer consumes, and two adapters to it.

The trainer sees ``E = num_envs`` environments stepped together and its agents arranged in
*groups*: agents of one type with equal observation and action sizes, whose observations,
actions and rewards travel as one array with a leading environment axis, ``(E, n_agents, dim)``.
Grouping is what lets the trainer evaluate all agents of a group in one batched network call.

:class:`MultiAgentVecEnv` (the interface)
    ``groups`` (tuple of :class:`AgentGroup`), ``num_envs``, ``state_dim``, ``episode_length``
    (steps of every episode when fixed, else ``None``), ``metric_kinds`` (name -> ``"sum"`` or
    ``"mean"``: how a per-step metric becomes an episode number for the learning curves);
    ``state_sources`` ((state_dim,) int, or ``None``: nothing known): entries of the state with one
    number are copies of one quantity, equal in every state, so a critic may read each quantity once
    (:class:`mcs.agents.happo.critics.StackedCritics`);
    ``reset(seed) -> (obs, state)`` and ``step(actions) -> MultiAgentStep``, with ``obs`` and
    ``actions`` dicts keyed by group name; ``state_dict() / load_state_dict()`` for exact checkpoints
    (named numpy arrays, ints and strings, no pickled objects; an adapter that cannot say its state so
    raises ``NotImplementedError``).
    Environments that end an episode are reset automatically inside ``step``.

Adapters
    :class:`UAVMCSVecEnv`: the fast path over :class:`mcs.envs.vector_env.VectorUAVMCS` (no loop over
    environments or agents; groups ``"user"`` (K agents) and ``"uav"`` (U agents)).
    :class:`PettingZooVecEnv`: any PettingZoo ``ParallelEnv`` with 1-D ``Box`` spaces, sizes free to
    differ between agents, in ``E`` copies (not checkpointable: an arbitrary env's state has no named
    arrays); the global state is ``env.state()`` when the env has one,
    else the concatenation of all observations in agent order. Agents are grouped by type (the
    name without a trailing ``_<index>``) and sizes. Actions are in the trainer's units [-1, 1]
    and are mapped affinely onto each agent's ``Box`` bounds (clipped first).
"""

from __future__ import annotations

import abc
import re
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from mcs.core.validation import check_int
from mcs.envs.vector_env import VectorUAVMCS
from mcs.model.config import ScenarioConfig


@dataclass(frozen=True)
class AgentGroup:
    """Agents of one type with equal observation and action sizes, in array order."""

    name: str  # the agent type, e.g. "user" or "uav"
    agents: tuple[str, ...]  # agent names; index i of the group's arrays is agents[i]
    obs_dim: int
    act_dim: int

    @property
    def size(self) -> int:
        return len(self.agents)


@dataclass
class MultiAgentStep:
    """One step of all environments (what :meth:`MultiAgentVecEnv.step` returns).

    ``obs`` and ``state`` are what the agents act on next: where an episode ended they belong to
    the freshly reset episode, and ``final_state`` holds the state that ended it (elsewhere
    ``final_state`` equals ``state``).
    """

    obs: dict[str, np.ndarray]  # group -> (E, n, obs_dim) float32
    state: np.ndarray  # (E, state_dim) float32
    rewards: dict[str, np.ndarray]  # group -> (E, n) float64
    terminated: np.ndarray  # (E,) bool: the episode reached a terminal state
    truncated: np.ndarray  # (E,) bool: the episode was cut (time limit)
    final_state: np.ndarray  # (E, state_dim) float32
    metrics: dict[str, np.ndarray] = field(default_factory=dict)  # name -> (E,) float64, this step

    @property
    def done(self) -> np.ndarray:
        """Whether each episode ended (terminated or truncated), (E,) bool."""
        return self.terminated | self.truncated


class MultiAgentVecEnv(abc.ABC):
    """E environments of one multi-agent task, stepped together (see the module docstring)."""

    groups: tuple[AgentGroup, ...]
    num_envs: int
    state_dim: int
    episode_length: int | None = None
    metric_kinds: dict[str, str] = {}
    state_sources: np.ndarray | None = None  # the quantity each state entry copies; None: unknown

    @abc.abstractmethod
    def reset(self, seed: int | None = None) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """Start new episodes everywhere; ``seed`` makes them reproducible. Returns ``(obs, state)``."""

    @abc.abstractmethod
    def step(self, actions: dict[str, np.ndarray]) -> MultiAgentStep:
        """Apply ``actions`` (group -> (E, n, act_dim)) and auto-reset the environments that ended."""

    def state_dict(self) -> dict:
        """Everything needed to continue exactly from here (checkpoints): a dict of numpy arrays, ints,
        floats, strings and such dicts, no other objects. ``NotImplementedError`` unless the adapter
        defines it."""
        raise NotImplementedError(f"{type(self).__name__} cannot save its environments' state")

    def load_state_dict(self, state: dict) -> None:
        """Inverse of :meth:`state_dict`."""
        raise NotImplementedError(f"{type(self).__name__} cannot restore its environments' state")

    @property
    def num_agents(self) -> int:
        return sum(group.size for group in self.groups)

    def group(self, name: str) -> AgentGroup:
        for group in self.groups:
            if group.name == name:
                return group
        raise ValueError(f"no agent group {name!r}; groups are {[g.name for g in self.groups]}")

    def _check_actions(self, actions: dict[str, np.ndarray]) -> None:
        for group in self.groups:
            if group.name not in actions:
                raise ValueError(f"actions has no entry for agent group {group.name!r}")
            shape = np.shape(actions[group.name])
            expected = (self.num_envs, group.size, group.act_dim)
            if shape != expected:
                raise ValueError(f"actions[{group.name!r}] must have shape {expected}, got {shape}")


class UAVMCSVecEnv(MultiAgentVecEnv):
    """:class:`~mcs.envs.vector_env.VectorUAVMCS` as a :class:`MultiAgentVecEnv` (the fast path).

    Groups ``"user"`` (``user_0..user_{K-1}``) and ``"uav"`` (``uav_0..uav_{U-1}``). Every episode
    lasts ``cfg.num_slots`` steps and ends by truncation in all environments at once; the slot
    index is in the state (``cfg.state_time_feature``), so the horizon is part of the task.
    Per-step metrics for the learning curves: ``processed_mbit`` and ``objective_mbit`` (summed over
    the episode) and ``violation_rate`` (agents breaking a hard constraint / (K + U), averaged over
    the episode: the fraction of agent-slots, book: Modelling decisions, 'The violation rate').
    """

    metric_kinds = {"processed_mbit": "sum", "objective_mbit": "sum", "violation_rate": "mean"}

    def __init__(self, cfg: ScenarioConfig | None = None, num_envs: int = 1, seed: int | None = 0):
        self.env = VectorUAVMCS(cfg, num_envs=num_envs, seed=seed)
        self.cfg = self.env.cfg
        self.num_envs = self.env.num_envs
        K, U = self.env.num_users, self.env.num_uavs
        self.groups = (
            AgentGroup(
                "user", tuple(f"user_{k}" for k in range(K)), self.env.user_obs_dim, self.env.user_action_dim
            ),
            AgentGroup(
                "uav", tuple(f"uav_{u}" for u in range(U)), self.env.uav_obs_dim, self.env.uav_action_dim
            ),
        )
        self.state_dim = self.env.state_dim
        self.state_sources = self.env.state_sources
        self.episode_length = self.cfg.num_slots
        self._agents_per_env = float(K + U)

    def reset(self, seed: int | None = None):
        user_obs, uav_obs = self.env.reset(seed=seed)
        return {"user": user_obs, "uav": uav_obs}, self.env.state()

    def step(self, actions):
        self._check_actions(actions)
        result = self.env.step(actions["user"], actions["uav"])
        info = result.info
        metrics = {
            "processed_mbit": info["processed_mbit"],
            "objective_mbit": info["objective_mbit"],
            "violation_rate": info["violating_agents"] / self._agents_per_env,
        }
        E = self.num_envs
        final_state = self.env.state()
        done = np.full(E, bool(result.done))
        if result.done:  # all environments end together: reset them all (the generator continues)
            user_obs, uav_obs = self.env.reset()
            state = self.env.state()
        else:
            user_obs, uav_obs, state = result.user_obs, result.uav_obs, final_state
        return MultiAgentStep(
            obs={"user": user_obs, "uav": uav_obs},
            state=state,
            rewards={"user": result.user_rewards, "uav": result.uav_rewards},
            terminated=np.zeros(E, dtype=bool),
            truncated=done,
            final_state=final_state,
            metrics=metrics,
        )

    def state_dict(self) -> dict:
        """The environments' state (:meth:`mcs.envs.vector_env.VectorUAVMCS.state_dict`)."""
        return self.env.state_dict()

    def load_state_dict(self, state: dict) -> None:
        self.env.load_state_dict(state)


_INDEX_SUFFIX = re.compile(r"^(.*?)_?(\d+)$")


def agent_type(name: str) -> str:
    """The type of an agent from its name: ``"user_3" -> "user"``, ``"adversary_0" -> "adversary"``."""
    match = _INDEX_SUFFIX.match(name)
    return match.group(1) if match and match.group(1) else name


def group_type(group_name: str) -> str:
    """The agent type of a group from its name (:class:`PettingZooVecEnv`'s ``"agent[3x2]"`` ->
    ``"agent"``)."""
    return group_name.split("[", 1)[0]


def _box_dim(space, agent: str, what: str) -> int:
    shape = getattr(space, "shape", None)
    if shape is None or len(shape) != 1 or not hasattr(space, "low"):
        raise ValueError(f"agent {agent}: {what} space must be a 1-D Box, got {space!r}")
    return int(shape[0])


class PettingZooVecEnv(MultiAgentVecEnv):
    """``num_envs`` copies of a PettingZoo ``ParallelEnv`` (from ``env_fn()``) as a MultiAgentVecEnv.

    Every agent of ``possible_agents`` must act in every step of an episode (as in this project's
    environment and the MPE tasks); an episode ends when any agent terminates or truncates or the
    agent list empties, and that environment is reset at once (seed: the next number of the
    adapter's seeded generator). Groups: agents of one type (:func:`agent_type`) and equal sizes,
    named by the type (``type[obs x act]`` when one type has several sizes), in order of first
    appearance. Actions come in [-1, 1] and are clipped and mapped onto each agent's Box bounds
    (unbounded dimensions are passed through). Metrics: none (the curves hold the rewards).
    """

    def __init__(self, env_fn: Callable[[], object], num_envs: int = 1, seed: int | None = 0):
        check_int("num_envs", num_envs, 1)
        self.envs = [env_fn() for _ in range(num_envs)]
        self.num_envs = num_envs
        self.rng = np.random.default_rng(seed)
        first = self.envs[0]
        agents = list(first.possible_agents)
        if not agents:
            raise ValueError("the environment has no possible_agents")
        keys: dict[tuple, list[str]] = {}
        for agent in agents:
            obs_dim = _box_dim(first.observation_space(agent), agent, "observation")
            act_dim = _box_dim(first.action_space(agent), agent, "action")
            keys.setdefault((agent_type(agent), obs_dim, act_dim), []).append(agent)
        types = [key[0] for key in keys]
        groups = []
        for (kind, obs_dim, act_dim), names in keys.items():
            name = kind if types.count(kind) == 1 else f"{kind}[{obs_dim}x{act_dim}]"
            groups.append(AgentGroup(name, tuple(names), obs_dim, act_dim))
        self.groups = tuple(groups)
        self._action_low, self._action_high = {}, {}
        for group in self.groups:
            lows = np.stack([np.asarray(first.action_space(a).low, dtype=np.float64) for a in group.agents])
            highs = np.stack([np.asarray(first.action_space(a).high, dtype=np.float64) for a in group.agents])
            self._action_low[group.name], self._action_high[group.name] = lows, highs
        self._has_state = self._probe_state(first)
        self.state_dim = (
            int(np.prod(first.state_space.shape))
            if self._has_state
            else sum(group.size * group.obs_dim for group in self.groups)
        )
        self.episode_length = None
        self._obs: list[dict] = [{} for _ in range(num_envs)]

    @staticmethod
    def _probe_state(env) -> bool:
        """True when the env provides a global state (``state()`` and ``state_space``)."""
        if getattr(env, "state_space", None) is None:
            return False
        try:
            env.reset(seed=0)
            env.state()
        except NotImplementedError:
            return False
        return True

    # ---------------------------------------------------------------- conversions
    def _obs_arrays(self) -> dict[str, np.ndarray]:
        out = {}
        for group in self.groups:
            out[group.name] = np.asarray(
                [
                    [np.asarray(obs[a], dtype=np.float32).reshape(-1) for a in group.agents]
                    for obs in self._obs
                ],
                dtype=np.float32,
            )
        return out

    def _state_of(self, i: int) -> np.ndarray:
        if self._has_state:
            return np.asarray(self.envs[i].state(), dtype=np.float32).reshape(-1)
        return np.concatenate(
            [np.asarray(self._obs[i][a], dtype=np.float32).reshape(-1) for g in self.groups for a in g.agents]
        )

    def _states(self) -> np.ndarray:
        return np.stack([self._state_of(i) for i in range(self.num_envs)])

    def _env_actions(self, actions: dict[str, np.ndarray]) -> list[dict]:
        per_env: list[dict] = [{} for _ in range(self.num_envs)]
        for group in self.groups:
            raw = np.clip(np.asarray(actions[group.name], dtype=np.float64), -1.0, 1.0)
            low, high = self._action_low[group.name], self._action_high[group.name]
            bounded = np.isfinite(low) & np.isfinite(high)
            scaled = np.where(bounded, low + (raw + 1.0) * 0.5 * (high - low), raw)
            for i in range(self.num_envs):
                for j, agent in enumerate(group.agents):
                    per_env[i][agent] = scaled[i, j].astype(np.float32)
        return per_env

    # ---------------------------------------------------------------- API
    def _reset_one(self, i: int, seed: int) -> None:
        obs, _ = self.envs[i].reset(seed=seed)
        missing = [a for g in self.groups for a in g.agents if a not in obs]
        if missing:
            raise ValueError(f"environment reset gave no observation for agent(s) {missing}")
        self._obs[i] = obs

    def reset(self, seed: int | None = None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        for i in range(self.num_envs):
            self._reset_one(i, int(self.rng.integers(2**31)))
        return self._obs_arrays(), self._states()

    def step(self, actions):
        self._check_actions(actions)
        per_env = self._env_actions(actions)
        E = self.num_envs
        rewards = {g.name: np.zeros((E, g.size)) for g in self.groups}
        terminated = np.zeros(E, dtype=bool)
        truncated = np.zeros(E, dtype=bool)
        states = np.empty((E, self.state_dim), dtype=np.float32)
        final_states = np.empty((E, self.state_dim), dtype=np.float32)
        for i, env in enumerate(self.envs):
            obs, reward, term, trunc, _ = env.step(per_env[i])
            for group in self.groups:
                rewards[group.name][i] = [float(reward.get(a, 0.0)) for a in group.agents]
            terminated[i] = any(bool(v) for v in term.values())
            truncated[i] = not terminated[i] and (any(bool(v) for v in trunc.values()) or not env.agents)
            self._obs[i] = {**self._obs[i], **obs}
            # one state() per step (it can cost as much as all the observations): the next state, and
            # the final one where the episode ended and the environment is reset
            states[i] = final_states[i] = self._state_of(i)
            if terminated[i] or truncated[i]:
                self._reset_one(i, int(self.rng.integers(2**31)))
                states[i] = self._state_of(i)
        return MultiAgentStep(
            obs=self._obs_arrays(),
            state=states,
            rewards=rewards,
            terminated=terminated,
            truncated=truncated,
            final_state=final_states,
            metrics={},
        )

    def state_dict(self) -> dict:
        """Refused (``NotImplementedError``): the state of an arbitrary PettingZoo env is a Python object,
        which a checkpoint would have to pickle."""
        raise NotImplementedError(self._not_checkpointable())

    def load_state_dict(self, state: dict) -> None:
        raise NotImplementedError(self._not_checkpointable())

    def _not_checkpointable(self) -> str:
        return (
            f"PettingZooVecEnv of {type(self.envs[0]).__name__} cannot be checkpointed: its "
            "environments' state is a Python object, and checkpoints hold named arrays only (no "
            "pickles); train it without checkpoints"
        )
