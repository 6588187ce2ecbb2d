"""The heuristic's agents: nearest-UAV users with one fixed partition, centroid-seeking UAVs.

:class:`HeuristicPolicy` acts on each agent's own observation only (:mod:`mcs.baselines.heuristic` describes
the rules); it reads the observations through :mod:`mcs.model.layout`.
"""

from __future__ import annotations

import numpy as np

from mcs.core.validation import check, integer_at_least, optional
from mcs.envs.vector_env import XI_EPS  # xi = eps + (1 - 2 eps) x keeps xi in (0, 1)
from mcs.model.config import ScenarioConfig, resolve_cfg
from mcs.model.energy import flight_power
from mcs.model.layout import UAV_ACCELERATION, USER_POSITION, USER_XI, ObsLayout, user_uav_positions
from mcs.model.mobility import uav_kinematics_step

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
    """Raw action entries a in [-1, 1] that the environment maps to ``xi``:
    a = 2 (xi - eps)/(1 - 2 eps) - 1."""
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


def users_view(cfg: ScenarioConfig, user_obs) -> tuple[np.ndarray, np.ndarray]:
    """What each user sees, in m: (own xy (E, K, 2), every UAV's xyz (E, K, U, 3))."""
    obs = np.asarray(user_obs, dtype=np.float64)
    own = obs[..., USER_POSITION] * np.array([cfg.area_x_m, cfg.area_y_m])
    uavs = user_uav_positions(obs, cfg.num_uavs) * np.array([cfg.area_x_m, cfg.area_y_m, cfg.altitude_max_m])
    return own, uavs


def uavs_view(cfg: ScenarioConfig, uav_obs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What each UAV sees: (every UAV's xyz in index order (E, U, U, 3) in m, the users' xy
    (E, U, K, 2) in m, the UAV's energy budget E_u^max (E, U) in J)."""
    full, users, budget = ObsLayout.from_config(cfg).uav_views(np.asarray(uav_obs, dtype=np.float64))
    full = full * np.array([cfg.area_x_m, cfg.area_y_m, cfg.altitude_max_m])
    return full, users[..., :2] * np.array([cfg.area_x_m, cfg.area_y_m]), budget * cfg.uav_energy_budget_j[1]


class HeuristicPolicy:
    """Nearest-UAV association, equal splits, centroid-seeking UAVs, one fixed (xi1, xi2).

    ``act`` follows the policy protocol of :mod:`mcs.envs.evaluate` (``deterministic`` is ignored: the policy
    is deterministic). The policy is stateful across the slots of an episode (the velocity memory of the
    module docstring); ``reset(num_envs)`` clears it.

    Attributes:
        cfg: the scenario the policy acts in.
        xi: the partition (xi1, xi2).
        search: the :class:`~mcs.baselines.heuristic.search.GridSearchResult` that chose ``xi``, or ``None``
            when it was given.
    """

    def __init__(self, cfg: ScenarioConfig | None = None, xi=(0.5, 0.4), search=None):
        self.cfg = resolve_cfg(cfg)
        xi = tuple(float(v) for v in np.asarray(xi, dtype=np.float64).reshape(-1))
        if len(xi) != 2 or not all(XI_EPS <= v <= 1.0 - XI_EPS for v in xi):
            raise ValueError(f"xi must be two numbers in [{XI_EPS}, {1 - XI_EPS}], got {xi!r}")
        self.xi = xi
        self.search = search
        self.layout = ObsLayout.from_config(self.cfg)
        self.num_envs: int | None = None  # announced by reset(num_envs); act then checks the batch size
        self._raw_xi = xi_to_raw(xi)
        self._memory: dict | None = None
        self.velocity_estimate: np.ndarray | None = None  # (E, U, 3) v[n] used by the last act, m/s
        # E^comp of a UAV with n users at equal CPU shares: n * kappa (f_max / n)^3 (1-xi1)(1-xi2) delta
        self._comp_energy_one_user = (
            self.cfg.kappa * self.cfg.uav_cpu_hz**3 * (1.0 - xi[0]) * (1.0 - xi[1]) * self.cfg.slot_s
        )

    def __repr__(self) -> str:
        return f"HeuristicPolicy(xi=({self.xi[0]:.3f}, {self.xi[1]:.3f}))"

    def reset(self, num_envs: int | None = None) -> None:
        """Forget the velocity memory (call before the first slot of an episode).

        ``num_envs`` (the policy protocol's argument, :mod:`mcs.envs.evaluate`) announces how many
        environments the episode's observations come from; :meth:`act` then refuses a batch of another
        size, which would otherwise pair one environment's memory with another's observations.
        ``None`` announces nothing (the memory then restarts wherever the batch size changes).
        """
        check("num_envs", num_envs, optional(integer_at_least(1)))
        self.num_envs = None if num_envs is None else int(num_envs)
        self._memory = None
        self.velocity_estimate = None

    # ---------------------------------------------------------------- users
    def user_actions(self, user_obs) -> np.ndarray:
        """(E, K, 2 + U) raw user actions: the fixed xi, beta one-hot on the nearest UAV."""
        layout = self.layout
        own, uavs = users_view(self.cfg, user_obs)
        choice = nearest_uav(own, uavs)  # (E, K)
        actions = np.empty(choice.shape + (layout.user_action_dim,))
        actions[..., USER_XI] = self._raw_xi
        actions[..., layout.user_association] = np.where(
            np.arange(layout.num_uavs) == choice[..., None], 1.0, -1.0
        )
        return actions

    # ---------------------------------------------------------------- UAVs
    def inferred_association(self, uav_obs) -> np.ndarray:
        """(E, U, K) bool: UAV u's reconstruction of "user k chose me" from its own observation."""
        full, users, _ = uavs_view(self.cfg, uav_obs)
        choice = nearest_uav(users, full[..., None, :, :])  # (E, U, K)
        return choice == np.arange(self.cfg.num_uavs)[:, None]

    def _velocity(self, position: np.ndarray) -> np.ndarray:
        """Velocity estimate (E, U, 3) from the memory; zero at the start of an episode."""
        memory = self._memory
        if memory is None or memory["position"].shape != position.shape:
            return np.zeros_like(position)
        predicted, velocity, _, _ = uav_kinematics_step(
            memory["position"], memory["velocity"], memory["action"], self.cfg
        )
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
        BRAKING_FRACTION a_max still stops there (``_stoppable_speed``), at most v_max; plus a
        repulsion from UAVs about to come closer than SEPARATION_MARGIN d_min; limited near the walls
        so the UAV can brake before the area's edge; scaled down to fit the energy budget. The
        acceleration reaches it in one slot if a_max allows (the environment rescales longer ones).
        """
        cfg = self.cfg
        U = cfg.num_uavs
        full, users, budget = uavs_view(self.cfg, uav_obs)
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
        actions = np.ones(own.shape[:-1] + (self.layout.uav_action_dim,))
        actions[..., UAV_ACCELERATION] = accel_action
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

    def _brake_for_walls(
        self, own: np.ndarray, velocity: np.ndarray, desired: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Limit the horizontal velocity towards each wall to what braking at BRAKING_FRACTION a_max
        stops before it (``_stoppable_speed``), so the UAV does not leave the area.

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
        if self.num_envs is not None and (
            user_obs.shape[0] != self.num_envs or uav_obs.shape[0] != self.num_envs
        ):
            raise ValueError(
                f"observations of {user_obs.shape[0]} environments, but reset(num_envs="
                f"{self.num_envs}) announced {self.num_envs}"
            )
        return self.user_actions(user_obs), self.uav_actions(uav_obs)
