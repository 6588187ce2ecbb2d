"""Mean-action evaluation of a policy on held-out episodes, and two reference policies.

A *policy* (the protocol every policy of ``mcs`` follows) is any object with::

    act(user_obs (E, K, du), uav_obs (E, U, dv), deterministic=True)
        -> (user_actions (E, K, 2 + U), uav_actions (E, U, 3 + 2K))   raw action units in [-1, 1]

and, optionally, ``reset(num_envs)``, which :func:`play` calls before the first slot of every
batch of episodes (a stateful policy, such as the heuristic's velocity memory or the SB3 baseline's
slot counter, clears its memory there). :class:`Policy` and :class:`Resettable` state the two as
``typing.Protocol`` classes; :func:`play` is the one loop that plays a policy's episodes, and
:func:`evaluate`, the oracles' trajectories and the rendered episode all go through it.

Seeds (:mod:`mcs.core.seeds`). Training uses stream seeds below 10 000; the default evaluation seed
``EVAL_SEED`` is the first validation stream (10 000), so an evaluation with the defaults is on
held-out episodes that are not the test episodes of the book's result files (from
``mcs.core.seeds.TEST_SEED`` = 20 000). :func:`evaluate` runs its episodes in batches of ``num_envs``
lockstep environments; batch ``b`` is ``VectorUAVMCS(cfg, num_envs, seed=seed + b)``, so the
episodes depend only on ``(seed, num_envs)`` and the same call gives the same numbers.

The numbers are the processed-data metric (Mbit per episode, with the physical caps), the
paper-literal objective, and the constraint-violation rates
(book: Modelling decisions, 'The processed-data metric' and 'The violation rate').
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from scipy import stats

from mcs.core.seeds import VALIDATION_SEED
from mcs.core.validation import check_int
from mcs.envs.vector_env import VectorStep, VectorUAVMCS
from mcs.model.config import ScenarioConfig, resolve_cfg
from mcs.model.layout import ObsLayout

#: The stream of the default evaluation, the validation episodes (held out from training).
EVAL_SEED = VALIDATION_SEED
MAX_BATCH_ENVS = 64  # default cap on the environments of one evaluation batch

# Constraints counted per agent: user constraints over K user-slots, UAV constraints over U UAV-slots.
# ``uav_idle_cpu`` (more UAV CPU than the uplink fed; not a hard constraint) is counted per user.
USER_CONSTRAINTS = ("user_energy", "data", "uav_idle_cpu")
UAV_CONSTRAINTS = ("uav_energy", "area", "separation")


def evaluation_batches(
    episodes: int, seed: int = EVAL_SEED, num_envs: int | None = None
) -> list[tuple[int, int]]:
    """The evaluation's episodes as ``(seed, size)`` batches: batch ``b`` is ``size`` lockstep
    environments seeded ``seed + b`` (``num_envs`` each, default ``min(episodes, MAX_BATCH_ENVS)``,
    the last one smaller). :func:`evaluate` and :func:`mcs.analysis.bounds.upper_bounds` both use it, so a
    bound and an evaluation see the same episodes in the same order."""
    episodes = check_int("episodes", episodes, 1)
    seed = check_int("seed", seed, 0)
    num_envs = check_int("num_envs", min(episodes, MAX_BATCH_ENVS) if num_envs is None else num_envs, 1)
    return [
        (seed + batch, min(num_envs, episodes - start))
        for batch, start in enumerate(range(0, episodes, num_envs))
    ]


def batch_seeds(first: int, episodes: int, num_envs: int | None) -> list[int]:
    """The stream seeds of an evaluation of ``episodes`` episodes in batches of ``num_envs`` from
    ``first``."""
    return [seed for seed, _ in evaluation_batches(episodes, first, num_envs)]


def policy_scenario(policy) -> ScenarioConfig | None:
    """The scenario a policy was made for, when it says: a trained HAPPO policy's
    ``meta["scenario"]``, a baseline's ``cfg``; ``None`` otherwise."""
    cfg = getattr(policy, "cfg", None)
    if isinstance(cfg, ScenarioConfig):
        return cfg
    meta = getattr(policy, "meta", None)
    if isinstance(meta, dict) and isinstance(meta.get("scenario"), dict):
        return ScenarioConfig.from_dict(meta["scenario"])
    return None


def scenario_for(policy, cfg=None, overrides: dict | None = None) -> ScenarioConfig:
    """The scenario to run ``policy`` in: ``cfg`` if given, else the policy's own, else the paper's,
    with ``overrides`` (ScenarioConfig fields) applied.

    Raises ``ValueError`` naming both sizes when the scenario has other numbers of users or UAVs than
    the policy was made for (its actions would not fit)."""
    own = policy_scenario(policy)
    cfg = (own or ScenarioConfig()) if cfg is None else resolve_cfg(cfg)
    if overrides:
        cfg = cfg.replace(**overrides)
    if own is not None and (own.num_users, own.num_uavs) != (cfg.num_users, cfg.num_uavs):
        raise ValueError(
            f"the policy was made for K={own.num_users} users and U={own.num_uavs} UAVs, "
            f"but the scenario has K={cfg.num_users} and U={cfg.num_uavs}"
        )
    return cfg


def confidence_half_width(values, level: float = 0.95) -> float:
    """Half-width of the t-distribution confidence interval of the mean of ``values``.

    ``t_{(1+level)/2, n-1} * s / sqrt(n)`` with ``s`` the sample standard deviation (ddof = 1);
    NaN for fewer than two values (no spread can be estimated from one).
    """
    values = np.asarray(values, dtype=np.float64)
    n = values.size
    if n < 2:
        return float("nan")
    t = stats.t.ppf(0.5 + level / 2.0, n - 1)
    return float(t * values.std(ddof=1) / math.sqrt(n))


@runtime_checkable
class Policy(Protocol):
    """What every policy of ``mcs`` is: ``act`` maps a batch of observations to raw actions in [-1, 1]."""

    def act(
        self, user_obs: np.ndarray, uav_obs: np.ndarray, deterministic: bool = True
    ) -> tuple[np.ndarray, np.ndarray]: ...


@runtime_checkable
class Resettable(Protocol):
    """A policy with a memory, cleared before the first slot of every batch of episodes."""

    def reset(self, num_envs: int | None = None) -> None: ...


@dataclass(frozen=True)
class PlayedSlot:
    """One slot of :func:`play`: the actions the policy took and the environment's step."""

    user_actions: np.ndarray
    uav_actions: np.ndarray
    step: VectorStep


def play(
    policy: Policy, env: VectorUAVMCS, user_obs: np.ndarray, uav_obs: np.ndarray
) -> Iterator[PlayedSlot]:
    """The slots of the episodes that ``env`` has just been reset to (``user_obs``, ``uav_obs``), with
    ``policy``'s mean action (``deterministic=True``), until they end; a :class:`Resettable` policy is
    reset first."""
    if isinstance(policy, Resettable):
        policy.reset(env.num_envs)
    done = False
    while not done:
        user_actions, uav_actions = policy.act(user_obs, uav_obs, deterministic=True)
        step = env.step(user_actions, uav_actions)
        yield PlayedSlot(user_actions, uav_actions, step)
        user_obs, uav_obs, done = step.user_obs, step.uav_obs, step.done


def evaluate(
    policy,
    cfg: ScenarioConfig | None = None,
    episodes: int = 32,
    seed: int = EVAL_SEED,
    num_envs: int | None = None,
) -> dict:
    """Run ``episodes`` full episodes with ``policy.act(..., deterministic=True)`` and summarise them.

    Args:
        policy: an object with ``act`` (and optionally ``reset(num_envs)``), see the module docstring.
        cfg: the scenario; ``None`` is the one the policy was made for (:func:`policy_scenario`: a
            trained policy's, a baseline's ``cfg``), or the paper's when the policy does not say. A
            scenario with other numbers of users or UAVs than the policy's raises ``ValueError``.
        episodes: number of episodes, >= 1.
        seed: seed of the first batch; batch ``b`` uses ``seed + b`` (default ``EVAL_SEED``, the first
            validation stream, held out from training).
        num_envs: lockstep environments per batch; default ``min(episodes, 64)``. The last batch holds
            the remaining episodes.

    Returns:
        A dict of floats (and ``episodes`` as an int, ``processed_mbit_episodes`` as a list):

        - ``processed_mbit_mean``, ``processed_mbit_std`` (sample std, ddof = 1; 0 for one episode),
          ``processed_mbit_ci95`` (half-width of the 95% t-interval of the mean; NaN for one episode):
          the processed-data metric, Mbit per episode, summed over slots, users and UAVs;
        - ``objective_mbit_mean``: the paper-literal objective (no caps), Mbit per episode;
        - ``violation_rate``: agent-slots that break a hard constraint (user or UAV energy, data, area,
          separation), ``sum violating_agents / (episodes * N * (K + U))``;
        - ``violation_rate_<name>`` for every constraint: per user-slot, ``sum count / (episodes * N * K)``,
          for ``user_energy``, ``data`` and ``uav_idle_cpu`` (users given more UAV CPU than their uplink
          fed; not a hard constraint); per UAV-slot, ``sum count / (episodes * N * U)``, for
          ``uav_energy``, ``area`` and ``separation``;
        - ``user_reward_mean`` / ``uav_reward_mean``: the episode return (sum over slots) of one agent,
          averaged over the agents of that type and the episodes;
        - ``episodes``; ``processed_mbit_episodes`` and ``objective_mbit_episodes`` (one value per
          episode, in seed order).

    Raises:
        ValueError: bad ``episodes``, ``seed``, ``num_envs``, ``cfg`` or a policy without ``act``.
    """
    if not isinstance(policy, Policy):
        raise ValueError(f"policy must have an act(user_obs, uav_obs, deterministic) method, got {policy!r}")
    cfg = scenario_for(policy, cfg)
    played = [
        _play_batch(policy, cfg, batch_seed, size)
        for batch_seed, size in evaluation_batches(episodes, seed, num_envs)
    ]
    return _summary(played, cfg)


def _play_batch(policy, cfg: ScenarioConfig, batch_seed: int, size: int) -> dict:
    """One batch of ``size`` lockstep episodes from ``batch_seed``: per episode the processed data, the
    objective and the mean user and UAV returns; over the batch the violating agent-slots and the
    count of every constraint's violations."""
    env = VectorUAVMCS(cfg, num_envs=size, seed=batch_seed)
    out = {key: np.zeros(size) for key in ("processed", "objective", "user_return", "uav_return")}
    out["violating"] = 0
    out["constraints"] = dict.fromkeys(USER_CONSTRAINTS + UAV_CONSTRAINTS, 0)
    for played in play(policy, env, *env.reset(seed=batch_seed)):
        step, info = played.step, played.step.info
        out["processed"] += info["processed_mbit"]
        out["objective"] += info["objective_mbit"]
        out["user_return"] += step.user_rewards.mean(axis=1)
        out["uav_return"] += step.uav_rewards.mean(axis=1)
        out["violating"] += int(np.sum(info["violating_agents"]))
        for name in out["constraints"]:
            out["constraints"][name] += int(np.sum(info["violations"][name]))
    return out


def _summary(played: list[dict], cfg: ScenarioConfig) -> dict:
    """The dict :func:`evaluate` returns, from its batches (:func:`_play_batch`)."""
    K, U, N = cfg.num_users, cfg.num_uavs, cfg.num_slots
    processed, objective = (
        np.concatenate([batch[key] for batch in played]) for key in ("processed", "objective")
    )
    episodes = processed.size
    counts = {
        name: sum(batch["constraints"][name] for batch in played)
        for name in USER_CONSTRAINTS + UAV_CONSTRAINTS
    }
    result = {
        "processed_mbit_mean": float(processed.mean()),
        "processed_mbit_std": float(processed.std(ddof=1)) if episodes > 1 else 0.0,
        "processed_mbit_ci95": confidence_half_width(processed),
        "objective_mbit_mean": float(objective.mean()),
        "violation_rate": sum(batch["violating"] for batch in played) / (episodes * N * (K + U)),
    }
    for name in USER_CONSTRAINTS:
        result[f"violation_rate_{name}"] = counts[name] / (episodes * N * K)
    for name in UAV_CONSTRAINTS:
        result[f"violation_rate_{name}"] = counts[name] / (episodes * N * U)
    result["user_reward_mean"] = float(np.concatenate([batch["user_return"] for batch in played]).mean())
    result["uav_reward_mean"] = float(np.concatenate([batch["uav_return"] for batch in played]).mean())
    result["episodes"] = episodes
    result["processed_mbit_episodes"] = processed.tolist()
    result["objective_mbit_episodes"] = objective.tolist()
    return result


def _action_shapes(user_obs, uav_obs) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
    """The shapes ``(E, K, 2 + U)`` and ``(E, U, 3 + 2K)`` of the actions for an observation batch
    (:class:`~mcs.model.layout.ObsLayout`'s action sizes)."""
    user_obs = np.asarray(user_obs)
    uav_obs = np.asarray(uav_obs)
    if user_obs.ndim != 3 or uav_obs.ndim != 3 or user_obs.shape[0] != uav_obs.shape[0]:
        raise ValueError(
            f"user_obs must be (E, K, du) and uav_obs (E, U, dv) with the same E, got "
            f"{user_obs.shape} and {uav_obs.shape}"
        )
    (E, K), U = user_obs.shape[:2], uav_obs.shape[1]
    layout = ObsLayout(K, U)
    return (E, K, layout.user_action_dim), (E, U, layout.uav_action_dim)


class RandomPolicy:
    """Actions drawn uniformly from [-1, 1] in every dimension, every slot (``deterministic`` ignored).

    The draws come from ``numpy.random.default_rng(seed)`` created at construction, so a fresh
    ``RandomPolicy(cfg, seed)`` evaluated with the same arguments gives the same numbers.
    """

    def __init__(self, cfg: ScenarioConfig | None = None, seed: int = 0):
        self.cfg = resolve_cfg(cfg)
        self.seed = check_int("seed", seed, 0)
        self.rng = np.random.default_rng(self.seed)

    def act(self, user_obs, uav_obs, deterministic: bool = True):
        user_shape, uav_shape = _action_shapes(user_obs, uav_obs)
        K, U = user_shape[1], uav_shape[1]
        if (K, U) != (self.cfg.num_users, self.cfg.num_uavs):
            raise ValueError(
                f"observations have K={K}, U={U} but the policy's cfg has "
                f"K={self.cfg.num_users}, U={self.cfg.num_uavs}"
            )
        user_actions = self.rng.uniform(-1.0, 1.0, size=user_shape)
        uav_actions = self.rng.uniform(-1.0, 1.0, size=uav_shape)
        return user_actions, uav_actions


class ConstantPolicy:
    """The same raw action every slot: ``user_action`` broadcast to (E, K, 2 + U), ``uav_action`` to
    (E, U, 3 + 2K). Scalars, per-dimension vectors or per-agent arrays are accepted.

    ``ConstantPolicy()`` is the all-zero action (xi = (0.5, 0.5), every beta = 0.5 so every
    user goes to UAV 0 by the argmax tie rule of the environment, no acceleration, equal weights).
    """

    def __init__(self, user_action=0.0, uav_action=0.0):
        self.user_action = np.asarray(user_action, dtype=np.float64)
        self.uav_action = np.asarray(uav_action, dtype=np.float64)
        for name, value in (("user_action", self.user_action), ("uav_action", self.uav_action)):
            if not np.all(np.isfinite(value)):
                raise ValueError(f"{name} must be finite, got {value!r}")

    def act(self, user_obs, uav_obs, deterministic: bool = True):
        user_shape, uav_shape = _action_shapes(user_obs, uav_obs)
        try:
            user_actions = np.broadcast_to(self.user_action, user_shape).copy()
        except ValueError as exc:
            raise ValueError(
                f"user_action of shape {self.user_action.shape} does not broadcast to {user_shape}"
            ) from exc
        try:
            uav_actions = np.broadcast_to(self.uav_action, uav_shape).copy()
        except ValueError as exc:
            raise ValueError(
                f"uav_action of shape {self.uav_action.shape} does not broadcast to {uav_shape}"
            ) from exc
        return user_actions, uav_actions


class MixedPolicy:
    """The users' actions of one policy and the UAVs' actions of another, e.g. learned users with the
    heuristic's UAVs: a combination at evaluation, without training. Both policies see every slot's
    observations (so a stateful one keeps its memory), and ``reset`` resets both."""

    def __init__(self, users, uavs):
        for name, policy in (("users", users), ("uavs", uavs)):
            if not isinstance(policy, Policy):
                raise ValueError(f"{name} must be a policy with an act method, got {policy!r}")
        self.users, self.uavs = users, uavs

    def reset(self, num_envs: int | None = None) -> None:
        for policy in (self.users, self.uavs):
            if isinstance(policy, Resettable):
                policy.reset(num_envs)

    def act(self, user_obs, uav_obs, deterministic: bool = True):
        user_actions, _ = self.users.act(user_obs, uav_obs, deterministic)
        _, uav_actions = self.uavs.act(user_obs, uav_obs, deterministic)
        return user_actions, uav_actions
