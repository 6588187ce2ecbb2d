"""The heuristic baseline: the bar a learned policy has to clear.

Every agent acts on its own observation only, like a trained actor
(book: Modelling decisions, 'Observations and state'):

- **Users** associate with the nearest UAV (3-D distance, the one the channel sees) and use one fixed
  time partition (xi1, xi2). Raw actions: xi encoded by the inverse of the environment's map
  (book: Modelling decisions, 'From actions to decisions'), beta
  one-hot on the nearest UAV (raw 1.0 for it, -1.0 for the others).
- **UAVs** split bandwidth and CPU equally among their associated users (all weights raw 1.0; the
  environment normalises the weights among the associated users). A UAV does not see which
  users chose it, but it sees every user position and every UAV position, so it recomputes the users'
  nearest-UAV rule itself, from the same float32 numbers and with the same arithmetic, hence exactly
  the users' choice. It flies towards the centroid of its users (a UAV nobody chose: towards its
  nearest user) at altitude Z_min (the best channel; higher only to keep the separation d_min from a
  lower-indexed UAV nearby), with a speed-aware braking rule (it can always stop at the target and
  before the area's walls), a repulsion from UAVs about to come closer than 1.5 d_min, and a speed
  cap that keeps the flight power plus its computing energy within the UAV's energy budget (both
  known to it: the budget is in its observation).
- **Velocity memory.** The UAV velocity is not in the observation. The policy remembers, per
  environment, last slot's observed positions, velocity estimate and acceleration action, and
  propagates them through the known kinematics (``mcs.mobility.uav_kinematics_step``), which gives
  the velocity exactly. A new episode is detected by the observed positions jumping away from the
  prediction (or by ``reset(num_envs)``, which :func:`mcs.evaluate.evaluate` calls); the velocity then
  starts at 0, as at every reset
  (book: Modelling decisions, 'Chosen constants of the default scenario').

The fixed partition is chosen by :func:`grid_search_partition` on episodes that are never test
episodes (a training stream by default, the validation episodes in the book's result files): a coarse grid, then hill climbs on finer and finer lattices until no
neighbour on the 0.025 lattice is better. :func:`heuristic_policy` runs it for its ``cfg`` and memoises
the result per (cfg, search settings) in-process. At the paper scenario it evaluates ~55 partitions
on 64 episodes each, ~4-7 s on one core (``GridSearchResult.seconds`` records it).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from numbers import Integral

import numpy as np

from mcs.config import ScenarioConfig
from mcs.energy import flight_power
from mcs.evaluate import evaluate, resolve_cfg
from mcs.mobility import uav_kinematics_step
from mcs.vector_env import XI_EPS  # xi = eps + (1 - 2 eps) x keeps xi in (0, 1)

NEW_EPISODE_JUMP_M = 0.5  # an observed position this far from the prediction starts a new episode
BRAKING_FRACTION = 0.85  # plan the braking with this fraction of a_max (slack: a_max is shared by the axes)
ENERGY_MARGIN = 0.98  # keep flight + computing energy under this fraction of E_u^max
SEPARATION_MARGIN = 1.5  # stack UAVs vertically when closer than this many d_min horizontally
REPULSION_HORIZON = 2  # slots ahead the repulsion looks for an approaching UAV
SPEED_CANDIDATES = np.linspace(0.0, 1.0, 41)  # scalings of the desired velocity tried by the cap


def _limit_norm(vectors: np.ndarray, limit: float) -> np.ndarray:
    """Rescale every vector (last axis) longer than ``limit`` to norm ``limit``."""
    norm = np.linalg.norm(vectors, axis=-1)
    return vectors * (limit / np.maximum(norm, limit))[..., None]


def _limit_with_priority(vectors: np.ndarray, priority: np.ndarray, limit: float) -> np.ndarray:
    """Limit every vector to norm ``limit``, shortening the ``priority`` components last: they keep
    their value (as far as ``limit`` allows) and the others share what remains of the norm."""
    first = np.where(priority, vectors, 0.0)
    first = _limit_norm(first, limit)
    rest = np.where(priority, 0.0, vectors)
    room = np.sqrt(np.maximum(limit * limit - (first * first).sum(axis=-1), 0.0))
    return first + _limit_norm_each(rest, room)


def _limit_norm_each(vectors: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """Rescale each vector longer than its own limit (broadcast over the last axis) to that limit."""
    norm = np.linalg.norm(vectors, axis=-1)
    return vectors * np.where(norm > limits, limits / np.maximum(norm, 1e-300), 1.0)[..., None]


def xi_to_raw(xi) -> np.ndarray:
    """Raw action entries a in [-1, 1] that the environment maps to ``xi``: a = 2 (xi - eps)/(1 - 2 eps) - 1."""
    xi = np.asarray(xi, dtype=np.float64)
    return 2.0 * (xi - XI_EPS) / (1.0 - 2.0 * XI_EPS) - 1.0


def nearest_uav(user_xy: np.ndarray, uav_xyz: np.ndarray) -> np.ndarray:
    """Index of the nearest UAV in 3-D (users at z = 0) for every user.

    Args:
        user_xy: (..., K, 2) user positions in m.
        uav_xyz: (..., K, U, 3) the UAV positions each user sees (or broadcastable), in m.

    Returns:
        (..., K) int indices; ties go to the lowest index. The squared distance is computed element by
        element in one fixed order, so equal inputs give equal choices whatever the batch layout.
    """
    dx = uav_xyz[..., 0] - user_xy[..., 0, None]
    dy = uav_xyz[..., 1] - user_xy[..., 1, None]
    dz = uav_xyz[..., 2]
    return np.argmin(dx * dx + dy * dy + dz * dz, axis=-1)


@dataclass
class ObservationLayout:
    """Where the heuristic reads positions and budgets in the observations."""

    cfg: ScenarioConfig

    @property
    def user_scale(self) -> np.ndarray:
        return np.array([self.cfg.area_x_m, self.cfg.area_y_m])

    @property
    def uav_scale(self) -> np.ndarray:
        return np.array([self.cfg.area_x_m, self.cfg.area_y_m, self.cfg.altitude_max_m])

    def users_view(self, user_obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(own xy (E, K, 2), UAV xyz as seen by each user (E, K, U, 3)) in m."""
        U = self.cfg.num_uavs
        obs = np.asarray(user_obs, dtype=np.float64)
        own = obs[..., 0:2] * self.user_scale
        uavs = obs[..., 5:5 + 3 * U].reshape(obs.shape[:-1] + (U, 3)) * self.uav_scale
        return own, uavs

    def uavs_view(self, uav_obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(all UAV xyz in index order as seen by each UAV (E, U, U, 3), user xy as seen by each UAV
        (E, U, K, 2), the UAV's energy budget E_u^max (E, U) in J)."""
        K, U = self.cfg.num_users, self.cfg.num_uavs
        obs = np.asarray(uav_obs, dtype=np.float64)
        own = obs[..., 0:3] * self.uav_scale  # (E, U, 3)
        others = obs[..., 3:3 * U].reshape(obs.shape[:-1] + (U - 1, 3)) * self.uav_scale
        # UAV u lists the others in index order, skipping itself: slot j of u's full list is its own
        # position for j = u, else others[j] for j < u and others[j - 1] for j > u.
        j = np.arange(U)
        source = np.where(j[None, :] < j[:, None], j[None, :], j[None, :] - 1).clip(0, max(U - 2, 0))
        full = others[..., np.arange(U)[:, None], source, :] if U > 1 else own[..., None, :]
        full = np.where((j[:, None] == j[None, :])[..., None], own[..., None, :], full)
        budget = obs[..., 3 * U] * self.cfg.uav_energy_budget_j[1]
        users = obs[..., 3 * U + 1:3 * U + 1 + 3 * K].reshape(obs.shape[:-1] + (K, 3))[..., :2]
        return full, users * self.user_scale, budget


class HeuristicPolicy:
    """Nearest-UAV association, equal splits, centroid-seeking UAVs, one fixed (xi1, xi2).

    ``act`` follows the policy protocol of :mod:`mcs.evaluate` (``deterministic`` is ignored: the policy is
    deterministic). The policy is stateful across the slots of an episode (the velocity memory of the
    module docstring); ``reset(num_envs)`` clears it.

    Attributes:
        cfg: the scenario the policy acts in.
        xi: the partition (xi1, xi2).
        search: the :class:`GridSearchResult` that chose ``xi``, or ``None`` when it was given.
    """

    def __init__(self, cfg: ScenarioConfig | None = None, xi=(0.5, 0.4), search=None):
        self.cfg = resolve_cfg(cfg)
        xi = tuple(float(v) for v in np.asarray(xi, dtype=np.float64).reshape(-1))
        if len(xi) != 2 or not all(XI_EPS <= v <= 1.0 - XI_EPS for v in xi):
            raise ValueError(f"xi must be two numbers in [{XI_EPS}, {1 - XI_EPS}], got {xi!r}")
        self.xi = xi
        self.search = search
        self.layout = ObservationLayout(self.cfg)
        self._raw_xi = xi_to_raw(xi)
        self._memory: dict | None = None
        self.velocity_estimate: np.ndarray | None = None  # (E, U, 3) v[n] used by the last act, m/s
        # E^comp of a UAV with n users at equal CPU shares: n * kappa (f_max / n)^3 (1-xi1)(1-xi2) delta
        self._comp_energy_one_user = (self.cfg.kappa * self.cfg.uav_cpu_hz ** 3 * (1.0 - xi[0])
                                      * (1.0 - xi[1]) * self.cfg.slot_s)

    def __repr__(self) -> str:
        return f"HeuristicPolicy(xi=({self.xi[0]:.3f}, {self.xi[1]:.3f}))"

    def reset(self, num_envs: int | None = None) -> None:
        """Forget the velocity memory (call before the first slot of an episode). ``num_envs`` is the
        policy protocol's argument (mcs.evaluate); the memory takes its size from the first slot's
        observations, so it is not needed here."""
        self._memory = None
        self.velocity_estimate = None

    # ---------------------------------------------------------------- users
    def user_actions(self, user_obs) -> np.ndarray:
        """(E, K, 2 + U) raw user actions: the fixed xi, beta one-hot on the nearest UAV."""
        U = self.cfg.num_uavs
        own, uavs = self.layout.users_view(user_obs)
        choice = nearest_uav(own, uavs)  # (E, K)
        actions = np.empty(choice.shape + (2 + U,))
        actions[..., 0:2] = self._raw_xi
        actions[..., 2:] = np.where(np.arange(U) == choice[..., None], 1.0, -1.0)
        return actions

    # ---------------------------------------------------------------- UAVs
    def inferred_association(self, uav_obs) -> np.ndarray:
        """(E, U, K) bool: UAV u's reconstruction of "user k chose me" from its own observation."""
        full, users, _ = self.layout.uavs_view(uav_obs)
        choice = nearest_uav(users, full[..., None, :, :])  # (E, U, K)
        return choice == np.arange(self.cfg.num_uavs)[:, None]

    def _velocity(self, position: np.ndarray) -> np.ndarray:
        """Velocity estimate (E, U, 3) from the memory; zero at the start of an episode."""
        memory = self._memory
        if memory is None or memory["position"].shape != position.shape:
            return np.zeros_like(position)
        predicted, velocity, _, _ = uav_kinematics_step(memory["position"], memory["velocity"],
                                                        memory["action"], self.cfg)
        jumped = np.linalg.norm(position - predicted, axis=-1) > NEW_EPISODE_JUMP_M
        velocity[jumped] = 0.0
        return velocity

    def _targets(self, full: np.ndarray, users: np.ndarray, mine: np.ndarray) -> np.ndarray:
        """(E, U, 3) target of every UAV, in m.

        Horizontal: the centroid of the UAV's users; a UAV nobody chose heads for its nearest user,
        where it wins users (as Lloyd's algorithm re-seeds an empty cell; in a measurement this beat
        both staying put and heading for the worst-served user). Altitude: Z_min (the best channel),
        raised by SEPARATION_MARGIN d_min for every lower-indexed UAV within SEPARATION_MARGIN d_min
        horizontally, so UAVs that meet over the same users stack instead of colliding.
        """
        cfg = self.cfg
        U = cfg.num_uavs
        count = mine.sum(axis=-1)
        own = full[..., np.arange(U), np.arange(U), :]
        centroid = (mine[..., None] * users).sum(axis=-2) / np.maximum(count, 1)[..., None]
        gap = users - own[..., None, :2]
        nearest = np.argmin((gap * gap).sum(axis=-1), axis=-1)  # (E, U)
        nearest_xy = np.take_along_axis(users, nearest[..., None, None], axis=-2)[..., 0, :]
        horizontal_target = np.where((count == 0)[..., None], nearest_xy, centroid)
        spread = np.linalg.norm(full[..., :2] - own[..., None, :2], axis=-1)  # (E, U, U)
        lower = np.arange(U)[None, :] < np.arange(U)[:, None]
        reach = SEPARATION_MARGIN * cfg.min_separation_m
        stacked = ((spread < reach) & lower).sum(axis=-1)
        altitude = np.minimum(cfg.altitude_min_m + stacked * reach, cfg.altitude_max_m)
        return np.concatenate([horizontal_target, altitude[..., None]], axis=-1)

    def uav_actions(self, uav_obs) -> np.ndarray:
        """(E, U, 3 + 2K) raw UAV actions: acceleration towards the target, all weights raw 1.0.

        Desired velocity: towards the target at the largest speed from which braking at
        BRAKING_FRACTION a_max still stops there (:meth:`_stoppable_speed`), at most v_max; plus a
        repulsion from UAVs about to come closer than SEPARATION_MARGIN d_min; limited near the walls
        so the UAV can brake before the area's edge; scaled down to fit the energy budget. The
        acceleration reaches it in one slot if a_max allows (the environment rescales longer ones).
        """
        cfg = self.cfg
        K, U = cfg.num_users, cfg.num_uavs
        full, users, budget = self.layout.uavs_view(uav_obs)
        mine = self.inferred_association(uav_obs)
        count = mine.sum(axis=-1)
        own = full[..., np.arange(U), np.arange(U), :]
        velocity = self._velocity(own)
        target = self._targets(full, users, mine)
        offset = target - own
        distance = np.linalg.norm(offset, axis=-1)
        heading = offset / np.maximum(distance, 1e-9)[..., None]
        closing = (velocity * heading).sum(axis=-1)  # current speed towards the target
        speed = np.minimum(self._stoppable_speed(distance, closing), cfg.max_speed_mps)
        desired = heading * speed[..., None]
        desired = _limit_norm(desired + self._repulsion(full, velocity), cfg.max_speed_mps)
        desired, walled = self._brake_for_walls(own, velocity, desired)
        desired = self._cap_for_energy(desired, budget, count)
        accel = _limit_with_priority((desired - velocity) / cfg.slot_s, walled, cfg.max_accel_mps2)
        accel_action = accel / cfg.max_accel_mps2
        self._memory = {"position": own, "velocity": velocity, "action": accel_action}
        self.velocity_estimate = velocity
        actions = np.ones(own.shape[:-1] + (3 + 2 * K,))
        actions[..., 0:3] = accel_action
        return actions

    def _repulsion(self, full: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """(E, U, 3) velocity pushing UAV u away from UAVs that are, or within REPULSION_HORIZON slots
        will be, closer than SEPARATION_MARGIN d_min: along the line between them at the closest of
        those instants, growing linearly from 0 at SEPARATION_MARGIN d_min to v_max at d_min.

        UAV u's estimate of UAV j's velocity is the policy's estimate for j (the same computation from
        the same observed positions, which u observes too)."""
        cfg = self.cfg
        U = cfg.num_uavs
        own = full[..., np.arange(U), np.arange(U), :]
        away = own[..., None, :] - full  # (E, U, U, 3), from UAV j to UAV u
        closing = velocity[..., :, None, :] - velocity[..., None, :, :]  # v_u - v_j
        horizons = np.arange(REPULSION_HORIZON + 1) * cfg.slot_s
        future = away[..., None, :] + closing[..., None, :] * horizons[:, None]  # (E, U, U, H, 3)
        gaps = np.linalg.norm(future, axis=-1)
        soonest = gaps.argmin(axis=-1)[..., None, None]
        away = np.take_along_axis(future, soonest, axis=-2)[..., 0, :]
        dist = np.take_along_axis(gaps, soonest[..., 0], axis=-1)[..., 0]
        reach = SEPARATION_MARGIN * cfg.min_separation_m
        strength = cfg.max_speed_mps * np.clip((reach - dist) / (reach - cfg.min_separation_m), 0.0, 1.0)
        strength[..., np.arange(U), np.arange(U)] = 0.0
        # coincident UAVs: the higher index goes up
        order = np.sign(np.arange(U)[:, None] - np.arange(U)[None, :])[..., None] * np.array([0.0, 0.0, 1.0])
        direction = np.where((dist > 1e-6)[..., None], away / np.maximum(dist, 1e-6)[..., None], order)
        return (strength[..., None] * direction).sum(axis=-2)

    def _stoppable_speed(self, room: np.ndarray, closing: np.ndarray) -> np.ndarray:
        """Largest speed v' towards a point ``room`` m away that the UAV may have at the end of this
        slot and still stop there braking at b = BRAKING_FRACTION a_max, when it now closes in at
        ``closing`` m/s. During the slot it covers (v + v') delta / 2 (constant acceleration), so
        v'^2 = 2 b (room - (v + v') delta / 2), i.e.
        v' = (-b delta + sqrt(b^2 delta^2 + 8 b (room - v delta / 2))) / 2 (0 when already too close)."""
        b = BRAKING_FRACTION * self.cfg.max_accel_mps2
        delta = self.cfg.slot_s
        left = np.maximum(room - 0.5 * closing * delta, 0.0)
        return 0.5 * (-b * delta + np.sqrt(b * b * delta * delta + 8.0 * b * left))

    def _brake_for_walls(self, own: np.ndarray, velocity: np.ndarray,
                         desired: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Limit the horizontal velocity towards each wall to what braking at BRAKING_FRACTION a_max
        stops before it (:meth:`_stoppable_speed`), so the UAV does not leave the area.

        Returns the limited velocity and a (E, U, 3) mask of the axes where the limit binds: their
        acceleration gets priority over the other axes when the norm a_max does not allow both.
        """
        cfg = self.cfg
        limited = desired.copy()
        walled = np.zeros(desired.shape, dtype=bool)
        for axis, size in ((0, cfg.area_x_m), (1, cfg.area_y_m)):
            room_low = np.maximum(own[..., axis], 0.0)
            room_high = np.maximum(size - own[..., axis], 0.0)
            cap_low = self._stoppable_speed(room_low, -velocity[..., axis])
            cap_high = self._stoppable_speed(room_high, velocity[..., axis])
            limited[..., axis] = np.clip(desired[..., axis], -cap_low, cap_high)
            walled[..., axis] = limited[..., axis] != desired[..., axis]
        return limited, walled

    def _cap_for_energy(self, desired: np.ndarray, budget: np.ndarray, count: np.ndarray) -> np.ndarray:
        """Scale each desired velocity down (41 candidate scalings) until the flight energy P(v) delta
        plus the UAV's computing energy at equal CPU shares stays within ENERGY_MARGIN E_u^max.

        The desired velocity is next slot's v[n+1], whose flight energy P(v[n+1]) delta the next slot
        pays (the environment charges the velocity at the start of the slot); the computing reserve
        assumes one user fewer than now (at least one), as E^comp grows like 1/n^2 when users leave.
        Scaling 0 (hover, 168.5 W at the paper's values) is always allowed."""
        # reserve for next slot's computing: users may leave, so assume one user fewer (at least one)
        comp = self._comp_energy_one_user / np.maximum(count - 1, 1) ** 2
        allowed = ENERGY_MARGIN * budget - comp  # J per slot for flight
        candidates = desired[..., None, :] * SPEED_CANDIDATES[:, None]  # (E, U, S, 3)
        ok = flight_power(candidates, self.cfg) * self.cfg.slot_s <= allowed[..., None]
        ok[..., 0] = True
        best = np.where(ok, np.arange(SPEED_CANDIDATES.size), 0).max(axis=-1)
        return desired * SPEED_CANDIDATES[best][..., None]

    def act(self, user_obs, uav_obs, deterministic: bool = True):
        """(user_actions (E, K, 2 + U), uav_actions (E, U, 3 + 2K)), raw units in [-1, 1]."""
        user_obs = np.asarray(user_obs)
        uav_obs = np.asarray(uav_obs)
        K, U = self.cfg.num_users, self.cfg.num_uavs
        if user_obs.ndim != 3 or user_obs.shape[1] != K or uav_obs.ndim != 3 or uav_obs.shape[1] != U:
            raise ValueError(
                f"observations must be (E, {K}, du) and (E, {U}, dv) for this cfg, got "
                f"{user_obs.shape} and {uav_obs.shape}"
            )
        return self.user_actions(user_obs), self.uav_actions(uav_obs)


# -------------------------------------------------------------------- the partition's grid search

@dataclass(frozen=True)
class GridSearchResult:
    """What :func:`grid_search_partition` evaluated and chose.

    Attributes:
        xi: the chosen (xi1, xi2), the best evaluated point.
        processed_mbit: its mean processed Mbit per episode on the search episodes.
        values: every evaluated point, ``{(xi1, xi2): processed_mbit_mean}``.
        lattice_step: spacing of the fine lattice; every lattice neighbour of ``xi`` was evaluated.
        episodes, seed: the search episodes (``evaluate(..., episodes, seed)``).
        seconds: wall time of the search.
    """

    xi: tuple[float, float]
    processed_mbit: float
    values: dict = field(repr=False)
    lattice_step: float
    episodes: int
    seed: int
    seconds: float


COARSE_STEPS = (4, 12, 20, 28, 36)  # xi = n / 40: 0.1, 0.3, 0.5, 0.7, 0.9 in each coordinate
REFINE_STEPS = (4, 2, 1)  # hill-climbing steps on the lattice: 0.1, 0.05, then 0.025
LATTICE = 40  # fine lattice xi = n / 40 (step 0.025), n in 1..39


def grid_search_partition(cfg: ScenarioConfig | None = None, episodes: int = 64, seed: int = 0,
                          coarse=COARSE_STEPS, refine=REFINE_STEPS,
                          lattice: int = LATTICE) -> GridSearchResult:
    """Choose the heuristic's fixed (xi1, xi2) by maximising processed Mbit on the given episodes.

    Points live on the lattice xi = n / ``lattice`` (step 0.025 by default). First every pair of the
    coarse grid (indices ``coarse`` in each coordinate: 0.1, 0.3, ..., 0.9, 25 points), then for each
    step s of ``refine`` (0.1, 0.05, 0.025) a hill climb: evaluate the 8 neighbours at distance s of
    the best point so far and move to the best, until none improves. The last step is 1, so every
    lattice neighbour of the result has been evaluated and none is better. Every point is scored by
    :func:`mcs.evaluate.evaluate` with the same ``episodes`` and ``seed`` (common random numbers: the
    comparisons are much sharper than the episode-to-episode spread). The processed-Mbit surface is
    smooth and single-peaked in (xi1, xi2) at the paper's scenario (a full 0.1 grid found the same
    point), and the search costs ~60 evaluations instead of the 1521 of the whole lattice.
    """
    cfg = resolve_cfg(cfg)
    if isinstance(episodes, bool) or not isinstance(episodes, Integral) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    if isinstance(seed, bool) or not isinstance(seed, Integral) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    if isinstance(lattice, bool) or not isinstance(lattice, Integral) or lattice < 2:
        raise ValueError(f"lattice must be an integer >= 2, got {lattice!r}")
    lo = int(np.ceil(XI_EPS * lattice))
    hi = int(np.floor((1.0 - XI_EPS) * lattice))
    coarse = [int(n) for n in coarse]
    if not coarse or any(not lo <= n <= hi for n in coarse):
        raise ValueError(f"coarse must be lattice indices in [{lo}, {hi}], got {coarse!r}")
    refine = [int(n) for n in refine]
    if not refine or refine[-1] != 1 or any(n < 1 for n in refine):
        raise ValueError(f"refine must be positive lattice steps ending with 1, got {refine!r}")

    start = time.perf_counter()
    scores: dict[tuple[int, int], float] = {}

    def score(point: tuple[int, int]) -> float:
        if point not in scores:
            policy = HeuristicPolicy(cfg, xi=(point[0] / lattice, point[1] / lattice))
            scores[point] = evaluate(policy, cfg, episodes=episodes, seed=seed)["processed_mbit_mean"]
        return scores[point]

    best = max(((a, b) for a in coarse for b in coarse), key=score)
    for step in refine:
        while True:
            neighbours = [(best[0] + da, best[1] + db) for da in (-step, 0, step) for db in (-step, 0, step)
                          if (da or db) and lo <= best[0] + da <= hi and lo <= best[1] + db <= hi]
            candidate = max(neighbours, key=score)
            if scores[candidate] <= scores[best]:
                break
            best = candidate
    return GridSearchResult(
        xi=(best[0] / lattice, best[1] / lattice), processed_mbit=scores[best],
        values={(a / lattice, b / lattice): v for (a, b), v in scores.items()},
        lattice_step=1.0 / lattice, episodes=int(episodes), seed=int(seed),
        seconds=time.perf_counter() - start,
    )


_SEARCH_CACHE: dict = {}


def heuristic_policy(cfg: ScenarioConfig | None = None, xi=None, search_episodes: int = 64,
                     search_seed: int = 0) -> HeuristicPolicy:
    """The heuristic baseline for ``cfg``; usable wherever a trained policy is.

    Args:
        cfg: the scenario (``None``: the paper's).
        xi: a fixed (xi1, xi2); ``None`` runs :func:`grid_search_partition` for ``cfg`` on the episodes
            ``evaluate(..., search_episodes, search_seed)``, memoised per (cfg, search_episodes,
            search_seed) for the life of the process. The default, stream 0, is a training stream; the
            book's result files search on the validation episodes (``mcs.seeds.VALIDATION_SEED``).
    """
    cfg = resolve_cfg(cfg)
    if xi is not None:
        return HeuristicPolicy(cfg, xi=xi)
    key = (cfg, search_episodes, search_seed)
    if key not in _SEARCH_CACHE:
        _SEARCH_CACHE[key] = grid_search_partition(cfg, episodes=search_episodes, seed=search_seed)
    search = _SEARCH_CACHE[key]
    return HeuristicPolicy(cfg, xi=search.xi, search=search)
