"""The environment's side of :mod:`mcs.model.layout`: build a batch's observations and bound them.

:class:`ObservationBuilder` writes every quantity once into one float32 source row per
environment (per user ``[x/X, y/Y, 0, E^max/E_hi, o/o_hi]``, per UAV ``[x/X, y/Y, z/Z_max]``, per
UAV ``E^max/E_hi``, then the optional relative features and association flags) and gathers each
observation from it with an index map built from the layout, so a slot's observations cost two
gathers. Entries fixed for an episode are written at its start only. The source row belongs to the
environment (it is part of its state); the builder holds only what the scenario fixes.
"""

from __future__ import annotations

import numpy as np

from mcs.model.config import ScenarioConfig
from mcs.model.layout import (
    RELATIVE_PER_UAV,
    USER_BASE_DIM,
    USER_BUDGET,
    USER_POSITION,
    USER_SENSING_RATE,
    ObsLayout,
    relative_features,
)


class ObservationBuilder:
    """Observations of ``num_envs`` networks of scenario ``cfg`` (see the module docstring).

    Attributes: ``layout`` (:class:`mcs.model.layout.ObsLayout`), the float32 Box bounds
    ``user_obs_low``/``user_obs_high``, ``uav_obs_low``/``uav_obs_high``, ``state_low``/``state_high``.
    """

    def __init__(self, cfg: ScenarioConfig, num_envs: int):
        self.cfg, self.num_envs = cfg, num_envs
        self.layout = layout = ObsLayout.from_config(cfg)
        K, U = layout.num_users, layout.num_uavs
        self._users, self._uavs, self._budgets = 0, USER_BASE_DIM * K, USER_BASE_DIM * K + 3 * U
        self._relative = self._budgets + U
        self._flags = self._relative + (RELATIVE_PER_UAV * U * K if cfg.user_relative_features else 0)
        self._source_dim = self._flags + (U * K if cfg.uav_sees_association else 0)
        self._position_scale = np.array([1.0 / cfg.area_x_m, 1.0 / cfg.area_y_m, 1.0 / cfg.altitude_max_m])
        self._aspect = cfg.area_y_m / cfg.area_x_m
        self._uav_range = np.arange(U)
        self._build_maps()
        self._build_bounds()

    def _build_maps(self) -> None:
        """Index maps from the source row to each observation, in the layout's order."""
        layout, K, U = self.layout, self.layout.num_users, self.layout.num_uavs
        k, u = np.arange(K)[:, None], np.arange(U)[:, None]
        own_entries = self._users + USER_BASE_DIM * k + np.arange(USER_BASE_DIM)[None, :]
        user_map = [own_entries, np.broadcast_to(self._uavs + np.arange(3 * U), (K, 3 * U))]
        if layout.user_relative_features:
            per_user = RELATIVE_PER_UAV * U
            user_map.append(self._relative + per_user * k + np.arange(per_user)[None, :])
        own = self._uavs + 3 * u + np.arange(3)[None, :]
        others = (self._uavs + 3 * layout.other_uavs()[:, :, None] + np.arange(3)).reshape(U, 3 * (U - 1))
        user_triplets = (self._users + USER_BASE_DIM * np.arange(K)[:, None] + np.arange(3)).reshape(1, 3 * K)
        uav_map = [own, others, self._budgets + u, np.broadcast_to(user_triplets, (U, 3 * K))]
        if layout.uav_sees_association:
            uav_map.append(self._flags + K * u + np.arange(K)[None, :])
        self._user_map = np.concatenate(user_map, axis=1).astype(np.intp)
        self._uav_map = np.concatenate(uav_map, axis=1).astype(np.intp)
        assert self._user_map.shape == (K, layout.user_obs_dim)
        assert self._uav_map.shape == (U, layout.uav_obs_dim)

    def _build_bounds(self) -> None:
        """Honest Box bounds (float32) of every observation entry and of the state."""
        layout, cfg = self.layout, self.cfg
        user_low, user_high = np.zeros(layout.user_obs_dim), np.ones(layout.user_obs_dim)
        if layout.user_relative_features:
            U = layout.num_uavs
            # horizontal distance / X <= diagonal / X (a hair more against float32 rounding)
            diagonal = float(np.hypot(1.0, cfg.area_y_m / cfg.area_x_m)) + 1e-6
            user_low[layout.user_relative] = np.tile([-1.0, -1.0, 0.0], U)
            user_high[layout.user_relative] = np.tile([1.0, 1.0, diagonal], U)
        uav_low, uav_high = np.zeros(layout.uav_obs_dim), np.ones(layout.uav_obs_dim)
        self.user_obs_low, self.user_obs_high = user_low.astype(np.float32), user_high.astype(np.float32)
        self.uav_obs_low, self.uav_obs_high = uav_low.astype(np.float32), uav_high.astype(np.float32)
        K, U = layout.num_users, layout.num_uavs
        time_low, time_high = ([0.0], [1.0]) if layout.state_time_feature else ([], [])
        self.state_low = np.concatenate([np.tile(user_low, K), np.tile(uav_low, U), time_low]).astype(
            np.float32
        )
        self.state_high = np.concatenate([np.tile(user_high, K), np.tile(uav_high, U), time_high]).astype(
            np.float32
        )

    @property
    def source_dim(self) -> int:
        """Entries of one environment's source row."""
        return self._source_dim

    def state_sources(self) -> np.ndarray:
        """(state_dim,) int: for every entry of the state, the entry of the source row it copies (the
        slot fraction, which is in no observation, gets ``source_dim``). Entries with one number hold
        the same value in every state: the users' observations all carry the UAVs' positions, the
        UAVs' all carry the users', so the state's 6 K U + ... entries hold far fewer quantities. The
        state is built by :meth:`mcs.model.layout.ObsLayout.state` from index maps passed through it
        in place of observations, so this cannot drift from the state itself.
        """
        maps = self._user_map[None].astype(np.float32), self._uav_map[None].astype(np.float32)
        assert self._source_dim < 2**24  # indices are exact in float32
        return self.layout.state(*maps, float(self._source_dim))[0].astype(np.intp)

    def _user_block(self, source: np.ndarray) -> np.ndarray:
        """(E, K, 5) view of the users' own entries in the source row."""
        K = self.layout.num_users
        return source[:, self._users : self._uavs].reshape(self.num_envs, K, USER_BASE_DIM)

    def _uav_block(self, source: np.ndarray) -> np.ndarray:
        """(E, U, 3) view of the UAV positions in the source row."""
        return source[:, self._uavs : self._budgets].reshape(self.num_envs, self.layout.num_uavs, 3)

    def start_episode(self, user_budget_j, sensing_rate_bps, uav_budget_j) -> np.ndarray:
        """A new source row (E, source_dim) float32 with the entries that stay fixed for the episode
        (all others 0 until :meth:`observe`)."""
        cfg = self.cfg
        source = np.zeros((self.num_envs, self._source_dim), dtype=np.float32)
        users = self._user_block(source)
        users[..., USER_BUDGET] = user_budget_j / cfg.user_energy_budget_j[1]
        users[..., USER_SENSING_RATE] = sensing_rate_bps / cfg.sensing_rate_bps[1]
        source[:, self._budgets : self._relative] = uav_budget_j / cfg.uav_energy_budget_j[1]
        return source

    def observe(
        self, source: np.ndarray, user_position, uav_position, association
    ) -> tuple[np.ndarray, np.ndarray]:
        """(user_obs (E, K, du), uav_obs (E, U, dv)), new float32 arrays, of the given positions in m
        and the previous slot's association (E, K) (-1 = none); the moving entries of ``source`` are
        overwritten."""
        E, K, U = self.num_envs, self.layout.num_users, self.layout.num_uavs
        self._user_block(source)[..., USER_POSITION] = user_position * self._position_scale[:2]
        source[:, self._uavs : self._budgets] = (uav_position * self._position_scale).reshape(E, 3 * U)
        if self.layout.user_relative_features:
            # from the float32 positions just written: the numbers a policy computes from the observation
            rel = source[:, self._relative : self._flags].reshape(E, K, U, RELATIVE_PER_UAV)
            uav_xy = self._uav_block(source)[:, None, :, :2]  # (E, 1, U, 2)
            rel[...] = relative_features(self._user_block(source)[..., USER_POSITION], uav_xy, self._aspect)
        if self.layout.uav_sees_association:
            # 1.0 where user k chose this UAV in the previous slot
            flags = source[:, self._flags :].reshape(E, U, K)
            flags[...] = association[:, None, :] == self._uav_range[None, :, None]
        return source[:, self._user_map], source[:, self._uav_map]
