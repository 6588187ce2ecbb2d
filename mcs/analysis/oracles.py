"""Oracles: the best user decisions for given UAV trajectories, from a fixed rule to full information.

What is fixed. A reference policy (the heuristic, or a trained one) is run on the episodes and its
UAV acceleration actions are recorded (:func:`record_accelerations`); replayed open-loop, they fly
the UAVs exactly as before, because the UAV kinematics read nothing else, and the episode's random
stream (user motion, fading, constants) is the same under every policy (:mod:`mcs.analysis.bounds`). Every
user joins its nearest UAV (the heuristic's rule, on the user's own observation) and every UAV
splits its bandwidth and CPU equally among its users (all weights raw 1.0). With the association
and the splits fixed, a user's time partition (xi1, xi2) changes no other user's data, so each
user-slot is its own problem: :func:`slot_values` gives its processed data for any (xi1, xi2).

Three decision rules for (xi1, xi2), from the least information to the most:

- ``fixed``: one partition for every user and slot (the heuristic's kind of rule), the best one on
  the validation episodes;
- ``observed``: a partition for each cell of what the user observes (its sensing rate o_k, its
  energy budget E_k^max and the distance to its UAV, each cut into ``OBSERVED_BINS`` quantile bins of
  the validation episodes), the best table on the validation episodes;
- ``full``: for every user and slot the best partition knowing everything the environment knows
  (C_k, C_u and this slot's fading too), found by :func:`best_partition`.

Every rule is run through the environment itself (:func:`run_rule`), so its number is what those
decisions really process (a UAV over its energy budget computes nothing, as always); the rule's own
prediction is returned beside it. ``full`` is at least ``fixed`` and ``observed`` on every user-slot
(their partitions lie on its lattice), and nothing exceeds :func:`mcs.analysis.bounds.upper_bounds`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mcs.baselines.heuristic import HeuristicPolicy, users_view, xi_to_raw
from mcs.core.validation import check_int
from mcs.envs.evaluate import evaluation_batches, play
from mcs.envs.vector_env import BITS_PER_MBIT, XI_EPS, VectorUAVMCS
from mcs.model.channel import large_scale_gain, link_distance, uplink_rate
from mcs.model.computing import processed_bits
from mcs.model.config import ScenarioConfig, resolve_cfg
from mcs.model.layout import UAV_ACCELERATION, USER_BUDGET, USER_SENSING_RATE
from mcs.model.slot import upcoming_fading, user_chain

LATTICE = 40  # xi = n / 40, n = 1..39: the heuristic's search lattice
STARTS = 4  # the full-information rule's pattern searches start from this many best candidates
ZOOM_ITERATIONS = 12
OBSERVED_BINS = 4  # quantile bins per observed feature (4^3 = 64 cells)
RULES = ("fixed", "observed", "full")


def lattice(steps: int = LATTICE) -> np.ndarray:
    """The partitions ``(n1 / steps, n2 / steps)`` inside [eps, 1 - eps]^2, shape (G, 2)."""
    n = np.arange(int(np.ceil(XI_EPS * steps)), int(np.floor((1.0 - XI_EPS) * steps)) + 1)
    a, b = np.meshgrid(n / steps, n / steps, indexing="ij")
    return np.stack([a.ravel(), b.ravel()], axis=-1)


@dataclass
class SlotState:
    """One slot of E environments, as the environment will compute it: the users' association
    (E, K), their equal bandwidth and CPU shares, channel gains (with this slot's fading) and constants."""

    association: np.ndarray  # (E, K) UAV index
    bandwidth_hz: np.ndarray  # (E, K)
    uav_cpu_hz: np.ndarray  # (E, K)
    channel_gain: np.ndarray  # (E, K) |g|^2 = G |g_hat|^2
    sensing_rate_bps: np.ndarray  # (E, K)
    user_cycles_per_bit: np.ndarray  # (E, K)
    user_energy_budget_j: np.ndarray  # (E, K)
    uav_cycles_per_bit: np.ndarray  # (E, K), of each user's UAV


def slot_state(env: VectorUAVMCS, association: np.ndarray) -> SlotState:
    """The slot ``env`` is about to step, with ``association`` and equal splits; the fading is the one
    its step will draw (:func:`mcs.model.slot.upcoming_fading`)."""
    cfg, E, U = env.cfg, env.num_envs, env.num_uavs
    rows = np.arange(E)[:, None]
    counts = np.zeros((E, U))
    np.add.at(counts, (np.broadcast_to(rows, association.shape), association), 1.0)
    share = 1.0 / counts[rows, association]
    fading = upcoming_fading(env)
    uav_xyz = env.uav_position[rows, association]  # (E, K, 3)
    distance = link_distance(env.user_position[:, :, None, :], uav_xyz[:, :, None, :])[..., 0, 0]
    return SlotState(
        association,
        cfg.bandwidth_hz * share,
        cfg.uav_cpu_hz * share,
        large_scale_gain(distance, cfg) * fading,
        env.sensing_rate_bps,
        env.user_cycles_per_bit,
        env.user_energy_budget_j,
        env.uav_cycles_per_bit[rows, association],
    )


def slot_values(cfg: ScenarioConfig, state: SlotState, xi1, xi2) -> np.ndarray:
    """Processed Mbit of every user for partitions ``xi1``, ``xi2`` of shape (E, K, G) (or
    broadcastable): the slot's own chain (:func:`mcs.model.slot.user_chain`), a user over its energy
    budget processing nothing."""

    def per_user(value):
        return np.asarray(value)[..., None]

    chain = user_chain(
        cfg,
        xi1,
        xi2,
        per_user(state.bandwidth_hz),
        per_user(state.channel_gain),
        per_user(state.sensing_rate_bps),
        per_user(state.user_cycles_per_bit),
        per_user(state.user_energy_budget_j),
        per_user(state.uav_cpu_hz),
        per_user(state.uav_cycles_per_bit),
    )
    over = chain.user_energy > per_user(state.user_energy_budget_j) + cfg.energy_tolerance_j
    processed = processed_bits(chain.d_local, chain.d_offloaded, chain.d_sensed, chain.d_computed)
    return np.where(over, 0.0, processed) / BITS_PER_MBIT


def balance_xi2(cfg: ScenarioConfig, state: SlotState) -> np.ndarray:
    """(E, K) the xi2 at which the uplink delivers exactly what the UAV computes (D^t = D^comp:
    xi2 R = (1 - xi2) f_{k,u} / C_u, whatever xi1), where the best partition usually lies."""
    rate = uplink_rate(state.bandwidth_hz, state.channel_gain, cfg)
    compute = state.uav_cpu_hz / state.uav_cycles_per_bit
    return np.clip(compute / np.maximum(rate + compute, 1e-300), XI_EPS, 1.0 - XI_EPS)


def _take(values: np.ndarray, xi1: np.ndarray, xi2: np.ndarray, index: np.ndarray):
    pick = index[..., None]
    return (
        np.take_along_axis(values, pick, -1)[..., 0],
        np.take_along_axis(xi1, pick, -1)[..., 0],
        np.take_along_axis(xi2, pick, -1)[..., 0],
    )


def best_partition(
    cfg: ScenarioConfig, state: SlotState, starts: int = STARTS, iterations: int = ZOOM_ITERATIONS
) -> tuple[np.ndarray, np.ndarray]:
    """Per user the best (xi1, xi2): the best of the lattice and of the balance line
    (:func:`balance_xi2`, xi1 on a step of 0.001), then a pattern search from the ``starts`` best of
    them (a 5 x 5 stencil that halves its step when the centre is best); returns
    ``(xi (E, K, 2), Mbit (E, K))``. ``tests/test_oracles.py`` checks it against a brute force."""
    grid = lattice()
    line1 = np.linspace(XI_EPS, 1.0 - XI_EPS, 981)
    xi1 = np.concatenate(
        [
            np.broadcast_to(grid[:, 0], state.association.shape + (len(grid),)),
            np.broadcast_to(line1, state.association.shape + (len(line1),)),
        ],
        axis=-1,
    )
    xi2 = np.concatenate(
        [
            np.broadcast_to(grid[:, 1], xi1.shape[:-1] + (len(grid),)),
            np.broadcast_to(balance_xi2(cfg, state)[..., None], xi1.shape[:-1] + (len(line1),)),
        ],
        axis=-1,
    )
    values = slot_values(cfg, state, xi1, xi2)
    order = np.argsort(-values, axis=-1, kind="stable")[..., :starts]
    best, b1, b2 = _take(values, xi1, xi2, order[..., 0])
    c1 = np.take_along_axis(xi1, order, -1)  # (E, K, S) starting points
    c2 = np.take_along_axis(xi2, order, -1)
    current = np.take_along_axis(values, order, -1)
    step = np.full(current.shape, 1.0 / LATTICE)
    offsets = np.arange(-2, 3) / 2.0
    d1, d2 = (v.ravel() for v in np.meshgrid(offsets, offsets, indexing="ij"))
    for _ in range(iterations):
        t1 = np.clip(c1[..., None] + step[..., None] * d1, XI_EPS, 1.0 - XI_EPS)
        t2 = np.clip(c2[..., None] + step[..., None] * d2, XI_EPS, 1.0 - XI_EPS)
        trial = slot_values(cfg, state, t1.reshape(t1.shape[:-2] + (-1,)), t2.reshape(t2.shape[:-2] + (-1,)))
        trial = trial.reshape(t1.shape)
        pick = trial.argmax(axis=-1)
        top, n1, n2 = _take(trial, t1, t2, pick)
        moved = top > current
        c1, c2, current = np.where(moved, n1, c1), np.where(moved, n2, c2), np.maximum(top, current)
        step = np.where(moved, step, step / 2.0)
    top, n1, n2 = _take(current, c1, c2, current.argmax(axis=-1))
    better = top > best
    b1, b2, best = np.where(better, n1, b1), np.where(better, n2, b2), np.maximum(top, best)
    return np.stack([b1, b2], axis=-1), best


# ---------------------------------------------------------------------- the reference trajectories
def record_accelerations(
    policy, cfg: ScenarioConfig | None = None, episodes: int = 64, seed: int = 0, num_envs: int | None = None
) -> list[np.ndarray]:
    """The raw UAV acceleration actions of ``policy`` on the episodes of ``evaluate(policy, cfg,
    episodes, seed, num_envs)``: one (size, N, U, 3) array per batch."""
    cfg = resolve_cfg(cfg)
    out = []
    for batch_seed, size in evaluation_batches(episodes, seed, num_envs):
        env = VectorUAVMCS(cfg, num_envs=size, seed=batch_seed)
        played = play(policy, env, *env.reset(seed=batch_seed))
        slots = [np.asarray(slot.uav_actions)[..., UAV_ACCELERATION] for slot in played]
        out.append(np.stack(slots, axis=1).astype(np.float64))
    return out


# ---------------------------------------------------------------------- the rules
@dataclass(frozen=True)
class ObservedRule:
    """A partition per cell of (o_k, E_k^max, distance to the user's UAV), as the user observes them."""

    edges: tuple[np.ndarray, np.ndarray, np.ndarray]  # inner quantile edges of each feature
    table: np.ndarray  # (bins^3, 2) partitions

    def cells(self, features: np.ndarray) -> np.ndarray:
        """(..., 3) features -> (...,) cell index."""
        index = np.zeros(features.shape[:-1], dtype=np.intp)
        for j, edges in enumerate(self.edges):
            index = index * (len(edges) + 1) + np.searchsorted(edges, features[..., j], side="right")
        return index


def observed_features(cfg: ScenarioConfig, user_obs: np.ndarray, association: np.ndarray) -> np.ndarray:
    """(E, K, 3): the user's o_k / o_hi and E_k^max / E_hi and the 3-D distance to its UAV / X, all
    read from its own observation."""
    own, uavs = users_view(cfg, user_obs)
    chosen = np.take_along_axis(uavs, association[..., None, None], axis=-2)[..., 0, :]
    gap = np.concatenate([chosen[..., :2] - own, chosen[..., 2:3]], axis=-1)
    distance = np.sqrt((gap * gap).sum(-1)) / cfg.area_x_m
    obs = np.asarray(user_obs, dtype=np.float64)
    return np.stack([obs[..., USER_SENSING_RATE], obs[..., USER_BUDGET], distance], axis=-1)


def run_rule(
    cfg: ScenarioConfig | None,
    seed: int,
    accelerations: np.ndarray,
    rule: str,
    xi=None,
    observed: ObservedRule | None = None,
    collect: bool = False,
) -> dict:
    """Run one batch (seed ``seed``, ``len(accelerations)`` environments) with the replayed UAV
    accelerations, nearest-UAV association, equal splits and the partitions of ``rule``.

    ``rule``: ``"fixed"`` (``xi``), ``"observed"`` (``observed``) or ``"full"``. ``collect`` also
    returns, per user-slot, the lattice values and the observed features (for fitting the rules).

    Returns dict: ``processed_mbit_episodes`` (the environment's numbers), ``predicted_mbit_episodes``
    (the rule's own), and with ``collect`` ``values (M, G)`` and ``features (M, 3)``.
    """
    cfg = resolve_cfg(cfg)
    if rule not in RULES:
        raise ValueError(f"rule must be one of {RULES}, got {rule!r}")
    accelerations = np.asarray(accelerations, dtype=np.float64)
    E, K, U, N = len(accelerations), cfg.num_users, cfg.num_uavs, cfg.num_slots
    if accelerations.shape != (E, N, U, 3):
        raise ValueError(f"accelerations must have shape (E, {N}, {U}, 3), got {accelerations.shape}")
    if rule == "fixed" and xi is None:
        raise ValueError("the fixed rule needs xi")
    if rule == "observed" and observed is None:
        raise ValueError("the observed rule needs observed=ObservedRule(...)")
    grid = lattice()
    env = VectorUAVMCS(cfg, num_envs=E, seed=check_int("seed", seed, 0))
    user_obs, _ = env.reset(seed=seed)
    nearest = HeuristicPolicy(cfg, xi=(0.5, 0.5))
    processed, predicted = np.zeros(E), np.zeros(E)
    values_seen, features_seen = [], []
    for n in range(N):
        user_actions = nearest.user_actions(user_obs)  # beta one-hot on the nearest UAV
        association = user_actions[..., 2:].argmax(axis=-1)
        state = slot_state(env, association)
        if collect:
            values_seen.append(slot_values(cfg, state, grid[:, 0], grid[:, 1]).reshape(E * K, -1))
            features_seen.append(observed_features(cfg, user_obs, association).reshape(E * K, 3))
        if rule == "full":
            chosen, value = best_partition(cfg, state)
        else:
            if rule == "fixed":
                chosen = np.broadcast_to(np.asarray(xi, dtype=np.float64), (E, K, 2))
            else:
                chosen = observed.table[observed.cells(observed_features(cfg, user_obs, association))]
            value = slot_values(cfg, state, chosen[..., 0:1], chosen[..., 1:2])[..., 0]
        predicted += value.sum(axis=1)
        user_actions[..., 0:2] = xi_to_raw(chosen)
        uav_actions = np.ones((E, U, env.uav_action_dim))
        uav_actions[..., 0:3] = accelerations[:, n]
        step = env.step(user_actions, uav_actions)
        processed += step.info["processed_mbit"]
        user_obs = step.user_obs
    out = {"processed_mbit_episodes": processed.tolist(), "predicted_mbit_episodes": predicted.tolist()}
    if collect:
        out["values"] = np.concatenate(values_seen)
        out["features"] = np.concatenate(features_seen)
    return out


def fit_rules(
    values: np.ndarray, features: np.ndarray, bins: int = OBSERVED_BINS
) -> tuple[np.ndarray, ObservedRule]:
    """The best fixed partition and the best observed-rule table for the user-slots ``values (M, G)``
    (lattice values) with ``features (M, 3)``: each maximises the total processed data."""
    grid = lattice()
    if values.shape[-1] != len(grid) or features.shape != (len(values), 3):
        raise ValueError(
            f"values must be (M, {len(grid)}) and features (M, 3), got {values.shape}, {features.shape}"
        )
    fixed = grid[values.sum(axis=0).argmax()]
    quantiles = np.arange(1, bins) / bins
    edges = tuple(np.quantile(features[:, j], quantiles) for j in range(3))
    rule = ObservedRule(edges, np.tile(fixed, (bins**3, 1)))
    cells = rule.cells(features)
    totals = np.zeros((bins**3, len(grid)))
    np.add.at(totals, cells, values)
    seen = np.bincount(cells, minlength=bins**3) > 0
    table = np.where(seen[:, None], grid[totals.argmax(axis=1)], fixed)  # an empty cell keeps the fixed rule
    return fixed, ObservedRule(edges, table)


def oracles(
    policy,
    cfg: ScenarioConfig | None,
    validation_seed: int,
    test_seed: int,
    episodes: int = 64,
    num_envs: int | None = None,
) -> dict:
    """The three rules on ``policy``'s UAV trajectories: fitted on the validation episodes
    (``validation_seed``), scored on the test episodes (``test_seed``), ``episodes`` each.

    Returns dict: per rule ``{"processed_mbit_episodes", "predicted_mbit_episodes", "processed_mbit_mean"}``,
    and ``fixed_xi``, ``observed_table`` (the fitted rules).
    """
    cfg = resolve_cfg(cfg)
    values, features = [], []
    validation = record_accelerations(policy, cfg, episodes, validation_seed, num_envs)
    for (batch_seed, _), accel in zip(
        evaluation_batches(episodes, validation_seed, num_envs), validation, strict=True
    ):
        seen = run_rule(cfg, batch_seed, accel, "fixed", xi=(0.5, 0.5), collect=True)
        values.append(seen["values"])
        features.append(seen["features"])
    fixed, observed = fit_rules(np.concatenate(values), np.concatenate(features))
    test = record_accelerations(policy, cfg, episodes, test_seed, num_envs)
    out: dict = {"fixed_xi": fixed.tolist(), "observed_table": observed.table.tolist()}
    for rule in RULES:
        runs = [
            run_rule(cfg, batch_seed, accel, rule, xi=fixed, observed=observed)
            for (batch_seed, _), accel in zip(
                evaluation_batches(episodes, test_seed, num_envs), test, strict=True
            )
        ]
        episodes_mbit = [v for run in runs for v in run["processed_mbit_episodes"]]
        out[rule] = {
            "processed_mbit_episodes": episodes_mbit,
            "predicted_mbit_episodes": [v for run in runs for v in run["predicted_mbit_episodes"]],
            "processed_mbit_mean": float(np.mean(episodes_mbit)),
        }
    return out
