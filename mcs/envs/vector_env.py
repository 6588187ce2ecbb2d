"""A batch of UAV-assisted mobile crowdsensing networks, stepped together in numpy.

``VectorUAVMCS(cfg, num_envs, seed)`` holds ``E = num_envs`` independent copies of the network
(K users, U UAVs) in arrays with a leading environment axis, and advances all of them
with one call. It is the only implementation of the dynamics: the PettingZoo view
(:mod:`mcs.envs.pettingzoo_env`) and the single-agent view (:mod:`mcs.envs.centralized_env`) wrap it with
``num_envs=1``. The physics is composed from :mod:`mcs.model.mobility`, :mod:`mcs.model.channel`,
:mod:`mcs.model.computing`, :mod:`mcs.model.energy` and :mod:`mcs.model.theorem1`; nothing here re-derives a
formula.

Observation (float32, every entry scaled into about [0, 1]; the table of what sits where is
:mod:`mcs.model.layout`'s, ``env.layout`` the :class:`~mcs.model.layout.ObsLayout` of this scenario;
book: Modelling decisions, 'Observations and state'):

- ``user_obs (E, K, 5 + 3U)``: user k sees its own position, ``E_k^max``, ``o_k`` and every UAV's
  position; with ``cfg.user_relative_features`` also, per UAV, ``[(x_u-x_k)/X, (y_u-y_k)/Y, d_h/X]``
  (d_h the horizontal distance, :func:`mcs.model.layout.relative_features`): 5 + 6U entries.
- ``uav_obs (E, U, 3U + 1 + 3K)``: UAV u sees its own position, the other UAVs' in index order,
  ``E_u^max`` and every user's position; with ``cfg.uav_sees_association`` K more entries, 1.0
  where user k chose this UAV in the previous slot.
- :meth:`~mcs.envs.vector_env.VectorUAVMCS.state` ``(E, state_dim)``: all user observations, all UAV
  observations, then ``slot / N`` when ``cfg.state_time_feature``.

Action (raw units, clipped to [-1, 1] and mapped by x = (a + 1) / 2;
book: Modelling decisions, 'From actions to decisions'):

- ``user_actions (E, K, 2 + U)``: ``xi_1 = eps + (1 - 2 eps) x_0``, ``xi_2 = eps + (1 - 2 eps) x_1``
  (eps = 0.01); relaxed association ``x_{2+u}``: the user joins ``argmax_u`` when that maximum is
  >= 0.5 (ties go to the lowest index), otherwise it is not scheduled this slot. The local CPU
  frequency is not an action: Theorem 1 gives it once every other decision is known.
- ``uav_actions (E, U, 3 + 2K)``: acceleration ``a_max * a[0:3]`` (rescaled to norm a_max),
  bandwidth weights ``x[3:3+K]`` and CPU weights ``x[3+K:3+2K]``, normalised over the users
  associated with the UAV (equal split when their weights sum to 0).

NaN or inf raises ``ValueError`` naming the agent (``"user_3"``, ``"uav_1"``), a wrong shape
raises ``ValueError`` naming the array and the expected shape.

Reward (float64, Mbit; penalty factors from ``cfg.penalty_*``; book: Modelling decisions, 'The rewards'):

- User k: ``D_loc + sum_u beta D^comp + P^e_k + P^c_k + P^t_k``. With the default
  ``cfg.user_reward == "objective"`` the data term counts only when the user is scheduled (as the
  objective does); ``"paper"`` counts ``D_loc`` always (the paper's printed reward).
- UAV u: ``sum_k beta_{k,u} (D_loc + D^comp) + P^e_u + P^t_u + P^r_u + P^c_u``; the area term uses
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
from the positions at the start of the slot with fresh small-scale fading; rates, data, f_k*,
energies; the UAVs' motion and the users' Gauss-Markov step; constraints, metric, rewards; the next
slot starts at the new positions. :mod:`mcs.model.slot` holds these stages, one function each.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mcs.core.seeds import generator_state, restore_generator
from mcs.core.validation import Rule, check, check_int, is_int
from mcs.envs.observation import ObservationBuilder
from mcs.model.config import ScenarioConfig
from mcs.model.mobility import gauss_markov_stationary_speed
from mcs.model.slot import (  # noqa: F401 -- the constants are part of this module's interface
    ASSOCIATION_THRESHOLD,
    BITS_PER_MBIT,
    DATA_TOLERANCE_BITS,
    VIOLATION_NAMES,
    XI_EPS,
    BatchIndex,
    check_constraints,
    decide,
    move,
    processed_mbit,
    rewards,
    slot_info,
    slot_outcome,
)

_USER_ARRAYS = (
    "sensing_rate_bps",
    "user_cycles_per_bit",
    "user_energy_budget_j",
    "user_mean_direction",
    "user_speed",
    "user_direction",
)
_UAV_ARRAYS = ("uav_cycles_per_bit", "uav_energy_budget_j")
_ATTRIBUTES = {"source": "_source", "user_obs": "_user_obs", "uav_obs": "_uav_obs"}  # state name -> attribute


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
    ``layout`` (:class:`mcs.model.layout.ObsLayout`) says where everything sits in the observations,
    ``index`` (:class:`mcs.model.slot.BatchIndex`) holds the batch's index arrays the stages use.
    :meth:`state_dict` / :meth:`load_state_dict` save and restore the dynamic state (checkpoints).
    """

    def __init__(self, cfg: ScenarioConfig | None = None, num_envs: int = 1, seed: int | None = 0):
        if cfg is None:
            cfg = ScenarioConfig()
        if not isinstance(cfg, ScenarioConfig):
            raise ValueError(f"cfg must be a ScenarioConfig, got {type(cfg).__name__}")
        check_int("num_envs", num_envs, 1)
        self.cfg = cfg
        self.num_envs = E = int(num_envs)
        self.num_users = K = cfg.num_users
        self.num_uavs = U = cfg.num_uavs
        self._observations = ObservationBuilder(cfg, E)
        self.layout = layout = self._observations.layout
        self.index = BatchIndex(E, layout)
        self.user_action_dim, self.uav_action_dim = layout.user_action_dim, layout.uav_action_dim
        self.user_obs_dim, self.uav_obs_dim, self.state_dim = (
            layout.user_obs_dim,
            layout.uav_obs_dim,
            layout.state_dim,
        )
        #: For each state entry, the quantity it copies, (state_dim,) int (ObservationBuilder.state_sources)
        self.state_sources = self._observations.state_sources()
        for name in (
            "user_obs_low",
            "user_obs_high",
            "uav_obs_low",
            "uav_obs_high",
            "state_low",
            "state_high",
        ):
            setattr(self, name, getattr(self._observations, name))
        self._user_shape = (E, K, self.user_action_dim)
        self._uav_shape = (E, U, self.uav_action_dim)
        self.rng = np.random.Generator(np.random.PCG64(seed))
        self.slot = 0
        self._needs_reset = True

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
        self._source = self._observations.start_episode(
            self.user_energy_budget_j, self.sensing_rate_bps, self.uav_energy_budget_j
        )
        self.slot = 0
        self._needs_reset = False
        self._observe()
        return self._user_obs, self._uav_obs

    # ------------------------------------------------------------------ checkpoints
    def _state_shapes(self) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
        """Name -> (shape, dtype) of every array an episode changes (what :meth:`state_dict` saves)."""
        E, K, U, f64 = self.num_envs, self.num_users, self.num_uavs, np.dtype(np.float64)
        shapes = {
            "user_position": ((E, K, 2), f64),
            "uav_position": ((E, U, 3), f64),
            "uav_velocity": ((E, U, 3), f64),
        }
        shapes.update({name: ((E, K), f64) for name in _USER_ARRAYS})
        shapes.update({name: ((E, U), f64) for name in _UAV_ARRAYS})
        shapes["association"] = ((E, K), np.dtype(np.intp))
        shapes["source"] = ((E, self._observations.source_dim), np.dtype(np.float32))
        shapes["user_obs"] = ((E, K, self.user_obs_dim), np.dtype(np.float32))
        shapes["uav_obs"] = ((E, U, self.uav_obs_dim), np.dtype(np.float32))
        return shapes

    def state_dict(self) -> dict:
        """The dynamic state, enough to continue exactly from here: ``rng`` (the generator's state,
        :func:`mcs.core.seeds.generator_state`), ``slot``, ``needs_reset`` and ``arrays`` (name -> a copy of
        every per-environment array an episode changes: positions, velocities, speeds, directions, the
        episode's constants, the association, the observation source row and the observations; empty
        before the first :meth:`reset`). Plain ints, strings and numpy arrays, no pickled objects."""
        arrays = (
            {}
            if self._needs_reset
            else {name: np.array(getattr(self, _ATTRIBUTES.get(name, name))) for name in self._state_shapes()}
        )
        return {
            "rng": generator_state(self.rng),
            "slot": int(self.slot),
            "needs_reset": bool(self._needs_reset),
            "arrays": arrays,
        }

    def load_state_dict(self, state: dict) -> None:
        """Inverse of :meth:`state_dict`, on an environment of the same scenario and ``num_envs``; a
        missing entry or an array of another shape or dtype raises ``ValueError`` naming it (and
        changes nothing)."""
        try:
            rng, slot, needs_reset = state["rng"], state["slot"], state["needs_reset"]
            arrays = state["arrays"]
        except (KeyError, TypeError) as exc:
            raise ValueError(f"not an environment state (no {exc})") from exc
        slots = Rule(
            f"an int in [0, {self.cfg.num_slots}]", lambda v: is_int(v) and 0 <= v <= self.cfg.num_slots
        )
        check("environment state: slot", slot, slots)
        expected = {} if needs_reset else self._state_shapes()
        if set(arrays) != set(expected):
            raise ValueError(f"environment state: arrays {sorted(arrays)}, expected {sorted(expected)}")
        loaded = {}
        for name, (shape, dtype) in expected.items():
            array = np.asarray(arrays[name])
            if array.shape != shape or array.dtype != dtype:
                raise ValueError(
                    f"environment state: {name} is {array.dtype}{list(array.shape)}, "
                    f"expected {dtype}{list(shape)} (another scenario or num_envs?)"
                )
            loaded[_ATTRIBUTES.get(name, name)] = array.copy()
        self.rng = restore_generator(rng)
        for attribute, array in loaded.items():
            setattr(self, attribute, array)
        self.slot, self._needs_reset = slot, bool(needs_reset)

    # ------------------------------------------------------------------ observations
    def _observe(self) -> None:
        """The observations of the current positions (new arrays, see :mod:`mcs.envs.observation`)."""
        self._user_obs, self._uav_obs = self._observations.observe(
            self._source, self.user_position, self.uav_position, self.association
        )

    def state(self) -> np.ndarray:
        """Global state ``(E, state_dim)`` float32: all user obs, all UAV obs, then slot / N (optional)."""
        if self._needs_reset:
            raise RuntimeError("call reset() before state()")
        return self.layout.state(self._user_obs, self._uav_obs, self.slot / self.cfg.num_slots)

    # ------------------------------------------------------------------ action validation
    def _as_actions(self, actions, name: str, expected: tuple, agent_prefix: str) -> np.ndarray:
        """The actions as float64 (no copy when they already are); ValueError on a wrong shape or NaN/inf."""
        array = np.asarray(actions, dtype=np.float64)
        if array.shape != expected:
            raise ValueError(
                f"{name} must have shape {expected} (num_envs, agents, action_dim), got {array.shape}"
            )
        finite = np.isfinite(array)
        if not finite.all():
            env, agent, dim = (int(i) for i in np.argwhere(~finite)[0])
            where = f" in environment {env}" if self.num_envs > 1 else ""
            raise ValueError(
                f"{agent_prefix}_{agent}{where}: action[{dim}] = {array[env, agent, dim]!r} is not finite"
            )
        return array

    # ------------------------------------------------------------------ step
    def step(self, user_actions, uav_actions) -> VectorStep:
        """Advance every environment by one slot; see the module docstring ("Slot order")."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        if self.slot >= self.cfg.num_slots:
            raise RuntimeError("episode ended; call reset()")
        user_raw = self._as_actions(user_actions, "user_actions", self._user_shape, "user")
        uav_raw = self._as_actions(uav_actions, "uav_actions", self._uav_shape, "uav")
        decisions = decide(user_raw, uav_raw, self.index, self.cfg)
        outcome = slot_outcome(self, decisions)  # draws the fading
        motion = move(self, decisions.accel_action)  # draws the users' mobility noise
        constraints = check_constraints(self, decisions, outcome, motion)
        user_processed = processed_mbit(self.index, decisions, outcome, constraints)
        user_rewards, uav_rewards = rewards(self, decisions, outcome, motion)
        info = slot_info(decisions, outcome, motion, constraints, user_processed)
        self._advance(motion, decisions.association)
        return VectorStep(
            self._user_obs,
            self._uav_obs,
            user_rewards,
            uav_rewards,
            done=self.slot >= self.cfg.num_slots,
            info=info,
        )

    def _advance(self, motion, association: np.ndarray) -> None:
        """The next slot starts: the motion's positions, this slot's association, new observations."""
        self.uav_position, self.uav_velocity = motion.uav_position, motion.uav_velocity
        (self.user_position, self.user_speed, self.user_direction, self.user_mean_direction) = (
            motion.user_state
        )
        self.association = association
        self.slot += 1
        self._observe()
