"""A batch of UAV-assisted mobile crowdsensing networks, stepped together in numpy.

``VectorUAVMCS(cfg, num_envs, seed)`` holds ``E = num_envs`` independent copies of the network
(K users, U UAVs) in arrays with a leading environment axis, and advances all of them
with one call. It is the only implementation of the dynamics: the PettingZoo view
(:mod:`mcs.pettingzoo_env`) and the single-agent view (:mod:`mcs.centralized_env`) wrap it with
``num_envs=1``. The physics is composed from :mod:`mcs.mobility`, :mod:`mcs.channel`,
:mod:`mcs.computing`, :mod:`mcs.energy` and :mod:`mcs.theorem1`; nothing here re-derives a formula.

Observation (float32, every entry scaled into about [0, 1];
book: Modelling decisions, 'Observations and state')
    ``user_obs (E, K, 5 + 3U)``: user k sees
    ``[x_k/X, y_k/Y, 0, E_k^max/E_hi, o_k/o_hi]`` then, per UAV u, ``[x_u/X, y_u/Y, z_u/Z_max]``
    (E_hi, o_hi the upper ends of the ranges they are drawn from). With
    ``cfg.user_relative_features`` it also sees, per UAV, ``[(x_u-x_k)/X, (y_u-y_k)/Y, d_h/X]``
    (d_h the horizontal distance): 5 + 6U entries.
    ``uav_obs (E, U, 3U + 1 + 3K)``: UAV u sees ``[x_u/X, y_u/Y, z_u/Z_max]``, the other UAVs'
    positions in index order (3 each), ``E_u^max/E_hi``, then per user ``[x_k/X, y_k/Y, 0]``. With
    ``cfg.uav_sees_association`` K more entries, 1.0 where user k chose this UAV in the previous slot.
    :meth:`state` ``(E, state_dim)``: all user observations, all UAV observations, then ``slot / N``
    when ``cfg.state_time_feature``.

Action (raw units, clipped to [-1, 1] and mapped by x = (a + 1) / 2;
book: Modelling decisions, 'From actions to decisions')
    ``user_actions (E, K, 2 + U)``: ``xi_1 = eps + (1 - 2 eps) x_0``, ``xi_2 = eps + (1 - 2 eps) x_1``
    (eps = 0.01); relaxed association ``x_{2+u}``: the user joins ``argmax_u`` when that maximum is
    >= 0.5 (ties go to the lowest index), otherwise it is not scheduled this slot. The local CPU
    frequency is not an action: Theorem 1 gives it once every other decision is known.
    ``uav_actions (E, U, 3 + 2K)``: acceleration ``a_max * a[0:3]`` (rescaled to norm a_max),
    bandwidth weights ``x[3:3+K]`` and CPU weights ``x[3+K:3+2K]``, normalised over the users
    associated with the UAV (equal split when their weights sum to 0).
    NaN or inf raises ``ValueError`` naming the agent (``"user_3"``, ``"uav_1"``), a wrong shape
    raises ``ValueError`` naming the array and the expected shape.

Reward (float64, Mbit; penalty factors from ``cfg.penalty_*``; book: Modelling decisions, 'The rewards')
    User k: ``D_loc + sum_u beta D^comp + P^e_k + P^c_k + P^t_k``. With the default
    ``cfg.user_reward == "objective"`` the data term counts only when the user is scheduled (as the
    objective does); ``"paper"`` counts ``D_loc`` always (the paper's printed reward).
    UAV u: ``sum_k beta_{k,u} (D_loc + D^comp) + P^e_u + P^t_u + P^r_u + P^c_u``; the area term uses
    the distance by which the slot's unclamped motion left the area, the separation term
    ``-mu sum_{u'} max(d_min - ||q_u - q_u'||, 0)`` (an erratum) the positions the slot's motion
    produced, so both are consequences of this slot's action. Flight energy uses the velocity
    during the slot (its value at the start of the slot, ``E^p = P(v[n]) delta``).

Episode end
    Every episode lasts ``cfg.num_slots`` steps and ends by truncation (``VectorStep.done``);
    all environments run in lockstep. Stepping after the end raises ``RuntimeError``.

Info (per step, arrays over environments)
    ``processed_mbit (E,)`` the processed-data metric (book: Modelling decisions, 'The processed-data
    metric'; D^t capped at what was sensed, D^comp at
    what was transmitted, a user over its energy budget contributes 0, a UAV over its budget
    computes 0), ``objective_mbit (E,)`` the paper-literal objective, ``user_processed_mbit (E, K)``,
    ``violations`` (name -> ``(E,)`` int counts: ``user_energy``, ``data``, ``uav_energy``, ``area``,
    ``separation`` count agents; ``uav_idle_cpu`` counts users given more UAV CPU than their uplink
    fed), ``violating_agents (E,)`` (agents breaking a hard constraint: all but ``uav_idle_cpu``),
    ``scheduled``, ``association`` (-1 = not scheduled), ``xi (E, K, 2)``, ``local_cpu_hz``, and for
    analysis ``bandwidth_hz``, ``uav_cpu_hz`` (per user), ``user_energy_j``, ``uav_energy_j``,
    ``sensed_mbit``, ``offloaded_mbit``, ``local_mbit``, ``computed_mbit`` (per user),
    ``uav_acceleration (E, U, 3)`` and ``out_of_area_m (E, U)``.

Slot order (book: Modelling decisions, 'One slot, in order'): observe; actions -> decisions; channels
from the positions at the
start of the slot with fresh small-scale fading; rates, data, f_k*, energies, rewards, metric;
then the UAVs move by their acceleration and the users by Gauss-Markov.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mcs.channel import large_scale_gain, link_distance, rician_power_gain, uplink_rate
from mcs.computing import local_bits, offloaded_bits, processed_bits, sensed_bits, uav_computed_bits
from mcs.config import ScenarioConfig
from mcs.energy import flight_power, local_cpu_energy, sensing_energy, transmit_energy, uav_cpu_energy
from mcs.mobility import gauss_markov_stationary_speed, gauss_markov_step, uav_kinematics_step
from mcs.theorem1 import optimal_local_cpu

# xi in [eps, 1 - eps], the paper's open interval (0, 1) (book: Modelling decisions, 'From actions to decisions')
XI_EPS = 0.01
ASSOCIATION_THRESHOLD = 0.5  # a user is scheduled when max_u beta_{k,u} >= 0.5
BITS_PER_MBIT = 1e6
# D_loc + D^t may exceed D^s by rounding when Theorem 1's data bound is active (~1e-9 bit at 1e7 bits);
# a data violation is counted only above this slack.
DATA_TOLERANCE_BITS = 1e-3

VIOLATION_NAMES = ("user_energy", "data", "uav_energy", "area", "separation", "uav_idle_cpu")


@dataclass
class VectorStep:
    """What :meth:`VectorUAVMCS.step` returns for one slot of all environments."""

    user_obs: np.ndarray  # (E, K, user_obs_dim) float32, observations of the next slot
    uav_obs: np.ndarray  # (E, U, uav_obs_dim) float32
    user_rewards: np.ndarray  # (E, K) float64, Mbit
    uav_rewards: np.ndarray  # (E, U) float64, Mbit
    done: bool  # True after cfg.num_slots steps (truncation)
    info: dict  # see the module docstring


class VectorUAVMCS:
    """``num_envs`` copies of the crowdsensing network in lockstep (see the module docstring).

    Parameters
    ----------
    cfg : ScenarioConfig, optional
        The scenario; ``ScenarioConfig()`` (the paper's) when omitted.
    num_envs : int
        Number of environments E.
    seed : int or None
        Seed of the ``np.random.Generator(PCG64)`` that draws every random quantity; ``None`` takes
        fresh OS entropy. ``reset(seed=...)`` reseeds; the same seed gives bitwise identical episodes.

    State arrays (read them, e.g. for plots; tests may set them between steps):
    ``user_position (E, K, 2)``, ``user_speed``, ``user_direction``, ``user_mean_direction (E, K)``,
    ``uav_position (E, U, 3)``, ``uav_velocity (E, U, 3)``, ``sensing_rate_bps``,
    ``user_cycles_per_bit``, ``user_energy_budget_j (E, K)``, ``uav_cycles_per_bit``,
    ``uav_energy_budget_j (E, U)``, ``association (E, K)`` (the previous slot's, -1 = none).
    """

    def __init__(self, cfg: ScenarioConfig | None = None, num_envs: int = 1, seed: int | None = 0):
        if cfg is None:
            cfg = ScenarioConfig()
        if not isinstance(cfg, ScenarioConfig):
            raise ValueError(f"cfg must be a ScenarioConfig, got {type(cfg).__name__}")
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.cfg = cfg
        self.num_envs = int(num_envs)
        self.num_users = K = cfg.num_users
        self.num_uavs = U = cfg.num_uavs
        self.user_action_dim = 2 + U
        self.uav_action_dim = 3 + 2 * K
        self.user_obs_dim = 5 + 3 * U + (3 * U if cfg.user_relative_features else 0)
        self.uav_obs_dim = 3 * U + 1 + 3 * K + (K if cfg.uav_sees_association else 0)
        self.state_dim = K * self.user_obs_dim + U * self.uav_obs_dim + (1 if cfg.state_time_feature else 0)
        self.rng = np.random.Generator(np.random.PCG64(seed))
        self.slot = 0
        self._needs_reset = True
        self._build_constants()
        self._build_observation_bounds()

    # ------------------------------------------------------------------ construction helpers
    def _build_constants(self) -> None:
        cfg, E, K, U = self.cfg, self.num_envs, self.num_users, self.num_uavs
        self._user_shape = (E, K, self.user_action_dim)
        self._uav_shape = (E, U, self.uav_action_dim)
        # flat index of (env e, UAV 0) in an (E, U) array; + association gives the user's UAV
        self._uav_offset = (np.arange(E) * U)[:, None]
        # flat index of (env e, UAV 0, bandwidth weight of user k) in the (E, U, 3 + 2K) action
        self._weight_offset = (np.arange(E) * U * self.uav_action_dim)[:, None] + 3 + np.arange(K)[None, :]
        self._uav_range = np.arange(U)
        # other UAVs in index order, for UAV u's observation
        self._others = np.array([[j for j in range(U) if j != u] for u in range(U)], dtype=np.intp)
        self._others = self._others.reshape(U, U - 1)
        self._off_diagonal = 1.0 - np.eye(U)
        self._ones_u = np.ones(U)
        # bit u (from the top) marks "UAV u holds the maximum"; the highest set bit is the first maximum
        self._first_max_bits = 2.0 ** np.arange(U - 1, -1, -1) if U <= 52 else None
        self._position_scale = np.array([1.0 / cfg.area_x_m, 1.0 / cfg.area_y_m, 1.0 / cfg.altitude_max_m])
        self._user_scale = self._position_scale[:2]
        self._xi_gain = 1.0 - 2.0 * XI_EPS
        self._build_observation_maps()

    def _build_observation_maps(self) -> None:
        """Index maps that gather both observations from one per-environment source row.

        Source row (float32, length ``source_dim``): per user ``[x/X, y/Y, 0, E^max/E_hi, o/o_hi]``
        (5K), per UAV ``[x/X, y/Y, z/Z_max]`` (3U), per UAV ``E^max/E_hi`` (U), then optionally the
        relative features (3 per user and UAV) and the association flags (K per UAV).
        """
        cfg, K, U = self.cfg, self.num_users, self.num_uavs
        users, uavs, budgets = 0, 5 * K, 5 * K + 3 * U
        relative = budgets + U
        flags = relative + (3 * U * K if cfg.user_relative_features else 0)
        self._source_dim = flags + (U * K if cfg.uav_sees_association else 0)
        self._source_relative, self._source_flags = relative, flags
        k, u = np.arange(K)[:, None], np.arange(U)[:, None]
        user_map = [users + 5 * k + np.arange(5)[None, :], np.broadcast_to(uavs + np.arange(3 * U), (K, 3 * U))]
        if cfg.user_relative_features:
            user_map.append(relative + 3 * U * k + np.arange(3 * U)[None, :])
        own = uavs + 3 * u + np.arange(3)[None, :]
        others = (uavs + 3 * self._others[:, :, None] + np.arange(3)).reshape(U, 3 * (U - 1))
        user_triplets = (users + 5 * np.arange(K)[:, None] + np.arange(3)).reshape(1, 3 * K)
        uav_map = [own, others, budgets + u, np.broadcast_to(user_triplets, (U, 3 * K))]
        if cfg.uav_sees_association:
            uav_map.append(flags + K * u + np.arange(K)[None, :])
        self._user_obs_map = np.concatenate(user_map, axis=1).astype(np.intp)
        self._uav_obs_map = np.concatenate(uav_map, axis=1).astype(np.intp)
        assert self._user_obs_map.shape == (K, self.user_obs_dim)
        assert self._uav_obs_map.shape == (U, self.uav_obs_dim)

    def _build_observation_bounds(self) -> None:
        """Honest Box bounds (float32) of every observation entry and of the state."""
        cfg, K, U = self.cfg, self.num_users, self.num_uavs
        user_low = np.zeros(self.user_obs_dim)
        user_high = np.ones(self.user_obs_dim)
        if cfg.user_relative_features:
            rel = slice(5 + 3 * U, self.user_obs_dim)
            rel_low = np.tile([-1.0, -1.0, 0.0], U)
            # horizontal distance / X <= diagonal / X (a hair more against float32 rounding)
            rel_high = np.tile([1.0, 1.0, float(np.hypot(1.0, cfg.area_y_m / cfg.area_x_m)) + 1e-6], U)
            user_low[rel], user_high[rel] = rel_low, rel_high
        uav_low = np.zeros(self.uav_obs_dim)
        uav_high = np.ones(self.uav_obs_dim)
        self.user_obs_low = user_low.astype(np.float32)
        self.user_obs_high = user_high.astype(np.float32)
        self.uav_obs_low = uav_low.astype(np.float32)
        self.uav_obs_high = uav_high.astype(np.float32)
        time_low, time_high = ([0.0], [1.0]) if cfg.state_time_feature else ([], [])
        self.state_low = np.concatenate([np.tile(user_low, K), np.tile(uav_low, U), time_low]).astype(np.float32)
        self.state_high = np.concatenate([np.tile(user_high, K), np.tile(uav_high, U), time_high]).astype(
            np.float32
        )

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Start a new episode in every environment; returns ``(user_obs, uav_obs)``.

        ``seed`` reseeds the generator (``np.random.Generator(PCG64(seed))``); ``None`` continues it.
        """
        if seed is not None:
            self.rng = np.random.Generator(np.random.PCG64(seed))
        cfg, rng, E, K, U = self.cfg, self.rng, self.num_envs, self.num_users, self.num_uavs
        # initial positions: users and UAVs uniform in the area, UAV altitude uniform
        # (book: Modelling decisions, 'Chosen constants of the default scenario')
        self.user_position = rng.uniform(0.0, 1.0, (E, K, 2)) * np.array([cfg.area_x_m, cfg.area_y_m])
        low = np.array([0.0, 0.0, cfg.altitude_min_m])
        high = np.array([cfg.area_x_m, cfg.area_y_m, cfg.altitude_max_m])
        self.uav_position = low + rng.uniform(0.0, 1.0, (E, U, 3)) * (high - low)
        self.uav_velocity = np.zeros((E, U, 3))
        # per-user and per-UAV constants of the episode, drawn uniformly from their ranges
        self.sensing_rate_bps = rng.uniform(*cfg.sensing_rate_bps, (E, K))
        self.user_cycles_per_bit = rng.uniform(*cfg.user_cycles_per_bit, (E, K))
        self.user_energy_budget_j = rng.uniform(*cfg.user_energy_budget_j, (E, K))
        self.uav_cycles_per_bit = rng.uniform(*cfg.uav_cycles_per_bit, (E, U))
        self.uav_energy_budget_j = rng.uniform(*cfg.uav_energy_budget_j, (E, U))
        # Gauss-Markov state from its stationary distribution around each user's own mean direction
        mean_speed, std_speed = gauss_markov_stationary_speed(cfg)
        self.user_mean_direction = rng.uniform(-np.pi, np.pi, (E, K))
        noise = rng.standard_normal((2, E, K))
        self.user_speed = np.maximum(mean_speed + std_speed * noise[0], 0.0)
        self.user_direction = self.user_mean_direction + cfg.gm_direction_noise_rad * noise[1]
        self.association = np.full((E, K), -1, dtype=np.intp)
        # the observation source row; entries that stay fixed for the episode are written once here
        self._source = np.zeros((E, self._source_dim), dtype=np.float32)
        user_block = self._source[:, : 5 * K].reshape(E, K, 5)
        user_block[..., 3] = self.user_energy_budget_j / cfg.user_energy_budget_j[1]
        user_block[..., 4] = self.sensing_rate_bps / cfg.sensing_rate_bps[1]
        self._source[:, 5 * K + 3 * U : 5 * K + 4 * U] = self.uav_energy_budget_j / cfg.uav_energy_budget_j[1]
        self.slot = 0
        self._needs_reset = False
        self._observe()
        return self._user_obs, self._uav_obs

    # ------------------------------------------------------------------ observations
    def _observe(self) -> None:
        """Build the observations of the current positions.

        The moving entries are written into the source row, then each observation is one gather.
        """
        cfg, E, K, U = self.cfg, self.num_envs, self.num_users, self.num_uavs
        source = self._source
        source[:, : 5 * K].reshape(E, K, 5)[..., 0:2] = self.user_position * self._user_scale
        source[:, 5 * K : 5 * K + 3 * U] = (self.uav_position * self._position_scale).reshape(E, 3 * U)
        if cfg.user_relative_features:
            rel = source[:, self._source_relative : self._source_relative + 3 * U * K].reshape(E, K, U, 3)
            dx = self.uav_position[:, None, :, 0] - self.user_position[:, :, None, 0]  # (E, K, U)
            dy = self.uav_position[:, None, :, 1] - self.user_position[:, :, None, 1]
            rel[..., 0] = dx / cfg.area_x_m
            rel[..., 1] = dy / cfg.area_y_m
            rel[..., 2] = np.sqrt(dx * dx + dy * dy) / cfg.area_x_m
        if cfg.uav_sees_association:
            # 1.0 where user k chose this UAV in the previous slot
            flags = source[:, self._source_flags :].reshape(E, U, K)
            flags[...] = self.association[:, None, :] == self._uav_range[None, :, None]
        self._user_obs = source[:, self._user_obs_map]  # (E, K, user_obs_dim), a new array
        self._uav_obs = source[:, self._uav_obs_map]  # (E, U, uav_obs_dim)

    def state(self) -> np.ndarray:
        """Global state ``(E, state_dim)`` float32: all user obs, all UAV obs, then slot / N (optional)."""
        if self._needs_reset:
            raise RuntimeError("call reset() before state()")
        E = self.num_envs
        parts = [self._user_obs.reshape(E, -1), self._uav_obs.reshape(E, -1)]
        if self.cfg.state_time_feature:
            parts.append(np.full((E, 1), self.slot / self.cfg.num_slots, dtype=np.float32))
        return np.concatenate(parts, axis=1)

    # ------------------------------------------------------------------ action validation
    def _as_actions(self, actions, name: str, expected: tuple, agent_prefix: str) -> np.ndarray:
        """The actions as float64 (no copy when they already are); ValueError on a wrong shape or NaN/inf."""
        array = np.asarray(actions, dtype=np.float64)
        if array.shape != expected:
            raise ValueError(f"{name} must have shape {expected} (num_envs, agents, action_dim), got {array.shape}")
        finite = np.isfinite(array)
        if not finite.all():
            env, agent, dim = (int(i) for i in np.argwhere(~finite)[0])
            where = f" in environment {env}" if self.num_envs > 1 else ""
            raise ValueError(f"{agent_prefix}_{agent}{where}: action[{dim}] = {array[env, agent, dim]!r} is not finite")
        return array

    def _first_argmax(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(argmax, max)`` over the leading axis of ``values`` (U, E, K), ties to the lowest index.

        Equal to ``values.argmax(0)`` and ``values.max(0)``; numpy's arg-reductions over a short axis
        cost ~10x more than this elementwise form: mark the maxima, read them as the bits of one
        number (UAV 0 the highest bit) and take the position of its highest set bit with frexp.
        """
        top = values.max(axis=0)
        if self._first_max_bits is None:  # more UAVs than float64 bits: plain argmax
            return values.argmax(axis=0), top
        is_top = (values == top).reshape(len(values), -1)
        code = (self._first_max_bits @ is_top).reshape(top.shape)  # in [2^(U-1-u*), 2^(U-u*))
        return (len(values) - np.frexp(code)[1]).astype(np.intp), top

    # ------------------------------------------------------------------ step
    def step(self, user_actions, uav_actions) -> VectorStep:
        """Advance every environment by one slot; see the module docstring ("Slot order")."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        cfg = self.cfg
        if self.slot >= cfg.num_slots:
            raise RuntimeError("episode ended; call reset()")
        E, K, U = self.num_envs, self.num_users, self.num_uavs
        user_raw = self._as_actions(user_actions, "user_actions", self._user_shape, "user")
        uav_raw = self._as_actions(uav_actions, "uav_actions", self._uav_shape, "uav")

        # --- 2. actions -> decisions
        # action entry first: (2 + U, E, K), so the reductions over UAVs run over the leading axis
        user_x = np.array(user_raw.transpose(2, 0, 1), order="C")
        np.clip(user_x, -1.0, 1.0, out=user_x)
        user_x += 1.0
        user_x *= 0.5
        xi1 = XI_EPS + self._xi_gain * user_x[0]  # (E, K)
        xi2 = XI_EPS + self._xi_gain * user_x[1]
        best, top = self._first_argmax(user_x[2:])  # relaxed association beta_{k,u}, ties -> lowest u
        scheduled = top >= ASSOCIATION_THRESHOLD  # (E, K)
        sched = scheduled.astype(np.float64)
        user_uav = (best + self._uav_offset).ravel()  # flat (env, UAV) index of each user's UAV

        accel_action = np.clip(uav_raw[..., 0:3], -1.0, 1.0)
        # the weight UAV u gives user k, read at the user's own UAV (only these entries are mapped)
        weight_index = self._weight_offset + best * self.uav_action_dim
        uav_raw_flat = uav_raw.reshape(-1)
        weights = np.stack([uav_raw_flat[weight_index], uav_raw_flat[weight_index + K]])  # raw, (2, E, K)
        np.clip(weights, -1.0, 1.0, out=weights)
        weights += 1.0
        weights *= 0.5 * sched  # x = (a + 1) / 2; 0 for unscheduled users
        bw_weight, cpu_weight = weights[0], weights[1]
        # per-UAV sums over associated users: the normalisers of the splits
        n_slots = E * U
        members = np.bincount(user_uav, weights=sched.ravel(), minlength=n_slots)
        bw_sum = np.bincount(user_uav, weights=bw_weight.ravel(), minlength=n_slots)
        cpu_sum = np.bincount(user_uav, weights=cpu_weight.ravel(), minlength=n_slots)
        members_k = members[user_uav].reshape(E, K)
        bw_sum_k = bw_sum[user_uav].reshape(E, K)
        cpu_sum_k = cpu_sum[user_uav].reshape(E, K)
        equal_share = sched / np.maximum(members_k, 1.0)  # equal split when the weights sum to 0
        bw_share = np.where(bw_sum_k > 0.0, bw_weight / np.where(bw_sum_k > 0.0, bw_sum_k, 1.0), equal_share)
        cpu_share = np.where(cpu_sum_k > 0.0, cpu_weight / np.where(cpu_sum_k > 0.0, cpu_sum_k, 1.0), equal_share)
        bandwidth = cfg.bandwidth_hz * bw_share  # B_{k,u}, (E, K)
        uav_cpu = cfg.uav_cpu_hz * cpu_share  # f_{k,u}, (E, K)

        # --- 3. channels from the positions at the start of the slot, fresh fading
        uav_of_user = self.uav_position.reshape(n_slots, 3)[user_uav].reshape(E, K, 1, 3)
        distance = link_distance(self.user_position[:, :, None, :], uav_of_user)[..., 0, 0]  # (E, K)
        fading = rician_power_gain(self.rng, (E, K), cfg)
        channel_gain = large_scale_gain(distance, cfg) * fading  # |g|^2 = G |g_hat|^2
        rate = uplink_rate(bandwidth, channel_gain, cfg)  # 0 for unscheduled users (B = 0)

        # --- 4. data, Theorem 1, energies
        sensing_rate = self.sensing_rate_bps
        user_cycles = self.user_cycles_per_bit
        d_sensed = sensed_bits(xi1, sensing_rate, cfg)
        d_offloaded = offloaded_bits(xi1, xi2, rate, cfg)  # sum_u beta D^t
        e_sense = sensing_energy(d_sensed, cfg)
        e_tx = transmit_energy(xi1, xi2, cfg) * sched  # sum_u beta E^t
        f_local = optimal_local_cpu(
            sensed_bits=d_sensed,
            offloaded_bits=d_offloaded,
            sensing_energy_j=e_sense,
            tx_energy_j=e_tx,
            xi1=xi1,
            cycles_per_bit=user_cycles,
            energy_budget_j=self.user_energy_budget_j,
            f_max_hz=cfg.user_cpu_hz,
            cfg=cfg,
        )
        d_local = local_bits(f_local, xi1, user_cycles, cfg)
        e_local = local_cpu_energy(f_local, xi1, cfg)
        user_energy = e_sense + e_tx + e_local  # E_k
        uav_cycles_k = self.uav_cycles_per_bit.reshape(n_slots)[user_uav].reshape(E, K)
        d_computed = uav_computed_bits(uav_cpu, xi1, xi2, uav_cycles_k, cfg)  # 0 when f_{k,u} = 0
        e_compute = uav_cpu_energy(uav_cpu, xi1, xi2, cfg)
        flight_energy = flight_power(self.uav_velocity, cfg) * cfg.slot_s  # E^p_u = P_u delta
        uav_energy = np.bincount(user_uav, weights=e_compute.ravel(), minlength=n_slots).reshape(E, U)
        uav_energy += flight_energy  # E_u

        # --- 5. motion (computed now: the area and separation terms of this slot's reward use it)
        new_uav_position, new_uav_velocity, uav_accel, out_of_area = uav_kinematics_step(
            self.uav_position, self.uav_velocity, accel_action, cfg
        )
        q = np.array(new_uav_position.transpose(2, 0, 1), order="C")  # (3, E, U)
        gap = q[:, :, :, None] - q[:, :, None, :]  # (3, E, U, U)
        gap *= gap
        separation = np.sqrt(gap[0] + gap[1] + gap[2])  # ||q_u - q_u'||, (E, U, U)
        shortfall = np.maximum(cfg.min_separation_m - separation, 0.0) * self._off_diagonal
        shortfall_sum = shortfall @ self._ones_u  # sum_{u' != u} max(d_min - ||q_u - q_u'||, 0), (E, U)
        new_user_state = gauss_markov_step(
            self.user_position, self.user_speed, self.user_direction, self.user_mean_direction, self.rng, cfg
        )

        # --- metric (book: Modelling decisions, 'The processed-data metric')
        tolerance = cfg.energy_tolerance_j
        user_over = user_energy > self.user_energy_budget_j + tolerance
        uav_over = uav_energy > self.uav_energy_budget_j + tolerance
        data_violation = d_local + d_offloaded > d_sensed + DATA_TOLERANCE_BITS
        idle_cpu = scheduled & (d_computed > d_offloaded)
        # a UAV over its budget computes nothing
        d_computed_ok = np.where(uav_over.reshape(n_slots)[user_uav].reshape(E, K), 0.0, d_computed)
        d_processed = processed_bits(d_local, d_offloaded, d_sensed, d_computed_ok)
        user_processed = np.where(scheduled & ~user_over, d_processed, 0.0) / BITS_PER_MBIT
        area_violation = out_of_area > 0.0
        separation_violation = shortfall_sum > 0.0
        violations = {
            "user_energy": user_over.sum(axis=1),
            "data": data_violation.sum(axis=1),
            "uav_energy": uav_over.sum(axis=1),
            "area": area_violation.sum(axis=1),
            "separation": separation_violation.sum(axis=1),
            "uav_idle_cpu": idle_cpu.sum(axis=1),
        }
        violating_agents = (user_over | data_violation).sum(axis=1) + (
            uav_over | area_violation | separation_violation
        ).sum(axis=1)

        # --- rewards, Mbit; F(x, 0, b) = -max(x - b, 0) for x >= 0
        local_mbit = d_local / BITS_PER_MBIT
        computed_mbit = d_computed / BITS_PER_MBIT
        offloaded_mbit = d_offloaded / BITS_PER_MBIT
        sensed_mbit = d_sensed / BITS_PER_MBIT
        data_mbit = local_mbit + computed_mbit
        served_mbit = data_mbit * sched  # sum_u beta (D_loc + D^comp), the paper-literal objective
        over_compute_mbit = np.maximum(computed_mbit - offloaded_mbit, 0.0)  # D^comp beyond D^t
        # objective-aligned: D_loc only when scheduled; the paper's printed reward counts it always
        user_gain = served_mbit if cfg.user_reward == "objective" else data_mbit
        user_rewards = (
            user_gain
            - cfg.penalty_user_energy * np.maximum(user_energy - self.user_energy_budget_j, 0.0)  # P^e_k
            - cfg.penalty_user_data * np.maximum(local_mbit + offloaded_mbit - sensed_mbit, 0.0)  # P^c_k
            - cfg.penalty_user_compute * over_compute_mbit  # P^t_k
        )
        uav_served = np.bincount(user_uav, weights=served_mbit.ravel(), minlength=n_slots).reshape(E, U)
        uav_over_compute = np.bincount(user_uav, weights=over_compute_mbit.ravel(), minlength=n_slots)
        uav_rewards = (
            uav_served
            - cfg.penalty_uav_energy * np.maximum(uav_energy - self.uav_energy_budget_j, 0.0)  # P^e_u
            - cfg.penalty_uav_compute * uav_over_compute.reshape(E, U)  # P^t_u
            - cfg.penalty_area * out_of_area  # P^r_u
            - cfg.penalty_separation * shortfall_sum  # P^c_u
        )

        association = np.where(scheduled, best, -1)
        info = {
            "processed_mbit": user_processed.sum(axis=1),
            "objective_mbit": served_mbit.sum(axis=1),
            "user_processed_mbit": user_processed,
            "violations": violations,
            "violating_agents": violating_agents,
            "scheduled": scheduled,
            "association": association,
            "xi": np.stack([xi1, xi2], axis=-1),
            "local_cpu_hz": f_local,
            "bandwidth_hz": bandwidth,
            "uav_cpu_hz": uav_cpu,
            "user_energy_j": user_energy,
            "uav_energy_j": uav_energy,
            "sensed_mbit": sensed_mbit,
            "offloaded_mbit": offloaded_mbit,
            "local_mbit": local_mbit,
            "computed_mbit": computed_mbit,
            "uav_acceleration": uav_accel,
            "out_of_area_m": out_of_area,
        }

        # --- the next slot starts
        self.uav_position, self.uav_velocity = new_uav_position, new_uav_velocity
        (self.user_position, self.user_speed, self.user_direction, self.user_mean_direction) = new_user_state
        self.association = association
        self.slot += 1
        self._observe()
        return VectorStep(
            user_obs=self._user_obs,
            uav_obs=self._uav_obs,
            user_rewards=user_rewards,
            uav_rewards=uav_rewards,
            done=self.slot >= cfg.num_slots,
            info=info,
        )
