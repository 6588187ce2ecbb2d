"""Where each quantity sits in the observations, the state and the actions of the network.

:class:`ObsLayout` is the one description of the vectors :class:`mcs.envs.vector_env.VectorUAVMCS` builds;
the environment builds its observations from it, and every reader (the heuristic, the policy's input
features, the SB3 joint observation) reads them through it. Every entry is a scaled float32
(book: Modelling decisions, 'Observations and state'); ``X, Y`` are the area's sides, ``Z_max`` the
highest altitude, ``E_hi``, ``o_hi`` the upper ends of the ranges the budgets and sensing rates are
drawn from.

User observation ``(5 + 3U,)``, ``(5 + 6U,)`` with ``user_relative_features``:

====================  =============================================  ============================
entries               quantity                                       name
====================  =============================================  ============================
0, 1                  own position ``x_k/X, y_k/Y``                  ``USER_POSITION``
2                     own altitude, always 0                         ``USER_ALTITUDE``
3                     energy budget ``E_k^max/E_hi``                 ``USER_BUDGET``
4                     sensing rate ``o_k/o_hi``                      ``USER_SENSING_RATE``
5 + 3u .. 7 + 3u      UAV u's ``x_u/X, y_u/Y, z_u/Z_max``            ``user_uavs``
5 + 3U + 3u ..        UAV u's ``dx/X, dy/Y, d_h/X`` (optional)       ``user_relative``
====================  =============================================  ============================

``dx = x_u - x_k``, ``dy = y_u - y_k``, ``d_h`` the horizontal distance; :func:`relative_features`
computes them, for the environment and for the policy alike.

UAV observation ``(3U + 1 + 3K,)``, ``(3U + 1 + 4K,)`` with ``uav_sees_association``:

====================  =============================================  ============================
entries               quantity                                       name
====================  =============================================  ============================
0, 1, 2               own position ``x_u/X, y_u/Y, z_u/Z_max``       ``UAV_POSITION``
3 .. 3U - 1           the other UAVs' positions, in index order      ``uav_others``
3U                    energy budget ``E_u^max/E_hi``                 ``uav_budget``
3U + 1 + 3k ..        user k's ``x_k/X, y_k/Y, 0``                   ``uav_users``
3U + 1 + 3K + k       1.0 if user k chose this UAV last slot         ``uav_association``
====================  =============================================  ============================

State ``(state_dim,)``: the K user observations (user 0 first), the U UAV observations, then
``slot / N`` with ``state_time_feature`` (``state_users``, ``state_uavs``, ``state_time``): about
``6 K U`` numbers. With ``compact_state`` it holds each agent's own quantities once instead: per user
``x_k/X, y_k/Y, E_k^max/E_hi, o_k/o_hi`` (:data:`~mcs.model.layout.COMPACT_USER`), per UAV ``x_u/X, y_u/Y,
z_u/Z_max, E_u^max/E_hi`` and, with ``uav_sees_association``, its K association flags: ``4K + 4U`` numbers
(and ``U K`` more), from which every observation can be rebuilt (the relative features are functions of
the positions).

Actions (raw, book: Modelling decisions, 'From actions to decisions'): a user's ``(2 + U,)`` is
``xi_1, xi_2`` (``USER_XI``) then the relaxed association to each UAV (``user_association``); a
UAV's ``(3 + 2K,)`` is its acceleration (``UAV_ACCELERATION``), the bandwidth weights
(``uav_bandwidth_weights``) and the CPU weights (``uav_cpu_weights``) of the K users.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mcs.model.config import ScenarioConfig

USER_POSITION = slice(0, 2)
USER_ALTITUDE = 2
USER_BUDGET = 3
USER_SENSING_RATE = 4
USER_BASE_DIM = 5  # the user's own entries, before the UAVs
#: what the compact state keeps of a user's observation (its position, budget and sensing rate)
COMPACT_USER = [*range(USER_POSITION.start, USER_POSITION.stop), USER_BUDGET, USER_SENSING_RATE]
UAV_POSITION = slice(0, 3)
RELATIVE_PER_UAV = 3  # dx/X, dy/Y, d_h/X
USER_XI = slice(0, 2)
UAV_ACCELERATION = slice(0, 3)


def relative_features(user_xy: np.ndarray, uav_xy: np.ndarray, aspect: float) -> np.ndarray:
    """``[dx/X, dy/Y, d_h/X]`` of every UAV, from scaled positions: (..., U, 3).

    Args:
        user_xy: (..., 2) the user's ``x/X, y/Y``.
        uav_xy: (..., U, 2) the UAVs' ``x/X, y/Y`` (broadcast against ``user_xy[..., None, :]``).
        aspect: ``Y / X``, so that ``d_h / X = sqrt((dx/X)^2 + (aspect dy/Y)^2)``.

    The arithmetic runs in the inputs' precision (float32 observations give float32 features), so
    the features depend on the observation only: the environment and a policy computing them from
    the same observation get identical arrays.
    """
    delta = uav_xy - user_xy[..., None, :]  # (..., U, 2): dx/X, dy/Y
    distance = np.sqrt(delta[..., 0] ** 2 + (delta[..., 1] * aspect) ** 2)  # d_h / X
    return np.concatenate([delta, distance[..., None]], axis=-1)


def user_uav_positions(user_obs: np.ndarray, num_uavs: int) -> np.ndarray:
    """(..., U, 3) the UAV positions in a user observation, in observation units."""
    block = user_obs[..., USER_BASE_DIM : USER_BASE_DIM + 3 * num_uavs]
    return block.reshape(block.shape[:-1] + (num_uavs, 3))


def user_relative_features(user_obs: np.ndarray, num_uavs: int, aspect: float) -> np.ndarray:
    """(..., 3U) :func:`relative_features` of the positions in a user observation, UAV-major."""
    uav_xy = user_uav_positions(user_obs, num_uavs)[..., :2]
    rel = relative_features(user_obs[..., USER_POSITION], uav_xy, aspect)
    return rel.reshape(rel.shape[:-2] + (RELATIVE_PER_UAV * num_uavs,))


@dataclass(frozen=True)
class ObsLayout:
    """Named slices and dimensions of the observations, the state and the actions (module docstring)."""

    num_users: int
    num_uavs: int
    user_relative_features: bool = False
    uav_sees_association: bool = False
    state_time_feature: bool = False
    compact_state: bool = False

    @classmethod
    def from_config(cls, cfg: ScenarioConfig) -> ObsLayout:
        return cls(
            cfg.num_users,
            cfg.num_uavs,
            cfg.user_relative_features,
            cfg.uav_sees_association,
            cfg.state_time_feature,
            cfg.compact_state,
        )

    # ---------------------------------------------------------------- user observation
    @property
    def user_uavs(self) -> slice:
        return slice(USER_BASE_DIM, USER_BASE_DIM + 3 * self.num_uavs)

    @property
    def user_relative(self) -> slice:
        """The relative features (empty without ``user_relative_features``)."""
        start = self.user_uavs.stop
        return slice(start, self.user_obs_dim if self.user_relative_features else start)

    @property
    def user_obs_dim(self) -> int:
        return self.user_uavs.stop + (RELATIVE_PER_UAV * self.num_uavs if self.user_relative_features else 0)

    # ---------------------------------------------------------------- UAV observation
    @property
    def uav_others(self) -> slice:
        return slice(3, 3 * self.num_uavs)

    @property
    def uav_budget(self) -> int:
        return 3 * self.num_uavs

    @property
    def uav_users(self) -> slice:
        return slice(3 * self.num_uavs + 1, 3 * self.num_uavs + 1 + 3 * self.num_users)

    @property
    def uav_association(self) -> slice:
        """The association flags (empty without ``uav_sees_association``)."""
        start = self.uav_users.stop
        return slice(start, self.uav_obs_dim)

    @property
    def uav_obs_dim(self) -> int:
        return self.uav_users.stop + (self.num_users if self.uav_sees_association else 0)

    def other_uavs(self) -> np.ndarray:
        """(U, U - 1): row u lists the other UAVs in the order UAV u's observation holds them."""
        U = self.num_uavs
        return np.array([[j for j in range(U) if j != u] for u in range(U)], dtype=np.intp).reshape(U, U - 1)

    def uav_views(self, uav_obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What each UAV sees, in observation units: (every UAV's position in index order (..., U, U, 3),
        own included, the users' positions (..., K, 3), the UAV's budget (...,))."""
        U = self.num_uavs
        own = uav_obs[..., UAV_POSITION]
        others = uav_obs[..., self.uav_others].reshape(uav_obs.shape[:-1] + (U - 1, 3))
        # UAV u lists the others in index order, skipping itself: slot j of u's full list is its own
        # position for j = u, else others[j] for j < u and others[j - 1] for j > u.
        j = np.arange(U)
        source = np.where(j[None, :] < j[:, None], j[None, :], j[None, :] - 1).clip(0, max(U - 2, 0))
        full = others[..., np.arange(U)[:, None], source, :] if U > 1 else own[..., None, :]
        full = np.where((j[:, None] == j[None, :])[..., None], own[..., None, :], full)
        users = uav_obs[..., self.uav_users].reshape(uav_obs.shape[:-1] + (self.num_users, 3))
        return full, users, uav_obs[..., self.uav_budget]

    # ---------------------------------------------------------------- state
    @property
    def state_user_dim(self) -> int:
        """The numbers of one user in the state (its observation, or its own 4 with ``compact_state``)."""
        return len(COMPACT_USER) if self.compact_state else self.user_obs_dim

    @property
    def state_uav_dim(self) -> int:
        """The numbers of one UAV in the state (its observation, or its own 4 and its association
        flags with ``compact_state``)."""
        if not self.compact_state:
            return self.uav_obs_dim
        return 4 + (self.num_users if self.uav_sees_association else 0)

    @property
    def state_users(self) -> slice:
        return slice(0, self.num_users * self.state_user_dim)

    @property
    def state_uavs(self) -> slice:
        return slice(self.state_users.stop, self.state_users.stop + self.num_uavs * self.state_uav_dim)

    @property
    def state_time(self) -> int | None:
        """Index of ``slot / N`` (``None`` without ``state_time_feature``)."""
        return self.state_uavs.stop if self.state_time_feature else None

    @property
    def state_dim(self) -> int:
        return self.state_uavs.stop + (1 if self.state_time_feature else 0)

    def state(self, user_obs: np.ndarray, uav_obs: np.ndarray, time_fraction: float) -> np.ndarray:
        """(E, state_dim) float32 from observations (E, K, du), (E, U, dv) and ``slot / N``."""
        user_obs = np.asarray(user_obs, dtype=np.float32)
        uav_obs = np.asarray(uav_obs, dtype=np.float32)
        E = user_obs.shape[0]
        if self.compact_state:
            user_obs = user_obs[..., COMPACT_USER]
            uav_obs = np.concatenate(
                [
                    uav_obs[..., UAV_POSITION],
                    uav_obs[..., [self.uav_budget]],
                    uav_obs[..., self.uav_association],
                ],
                axis=-1,
            )
        parts = [user_obs.reshape(E, -1), uav_obs.reshape(E, -1)]
        if self.state_time_feature:
            parts.append(np.full((E, 1), time_fraction, dtype=np.float32))
        return np.concatenate(parts, axis=1)

    # ---------------------------------------------------------------- actions
    @property
    def user_association(self) -> slice:
        return slice(2, 2 + self.num_uavs)

    @property
    def user_action_dim(self) -> int:
        return 2 + self.num_uavs

    @property
    def uav_bandwidth_weights(self) -> slice:
        return slice(3, 3 + self.num_users)

    @property
    def uav_cpu_weights(self) -> slice:
        return slice(3 + self.num_users, 3 + 2 * self.num_users)

    @property
    def uav_action_dim(self) -> int:
        return 3 + 2 * self.num_users
