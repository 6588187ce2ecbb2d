"""The scenario: every constant of the system model, in SI units.

``ScenarioConfig()`` with no arguments is the paper's scenario, with the constants the paper leaves
open settled as the book says (book: Modelling decisions, 'Constants taken from a source' and
'Chosen constants of the default scenario'). Quantities drawn at reset (sensing rates, cycles per
bit, energy budgets) are given as ``(low, high)`` ranges of a uniform distribution. Penalty factors
of the rewards (book: Modelling decisions, 'Penalty factors') live here too, so that one object
describes one experiment.

Every field declares what it accepts (:mod:`mcs.core.validation`) and is checked on construction; a bad
value raises ``ValueError`` naming the field. A valid value that is implausible by orders of
magnitude (a bandwidth below 1 kHz, a separation the area cannot hold, ...) gives one
:class:`ImplausibleScenarioWarning` listing everything that looks wrong
(:meth:`ScenarioConfig.implausible`), and the scenario is built all the same.

:func:`at_paper_density` gives the overrides of a larger network at one of the paper's densities;
:data:`~mcs.model.config.LARGE_NETWORK` is the one the experiments use, five times the paper's.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass

from mcs.core.validation import (
    POSITIVE_INT,
    check,
    check_known_fields,
    choice,
    finite,
    flag,
    low_high,
    non_negative,
    one_of,
    positive,
    positive_int,
    probability,
    validate,
)

USER_REWARDS = ("objective", "paper")


class ImplausibleScenarioWarning(UserWarning):
    """A scenario whose values are valid but implausible by orders of magnitude (a typo, usually)."""


def db_to_linear(db: float) -> float:
    """Decibels to a linear power ratio."""
    return 10.0 ** (db / 10.0)


def dbm_to_watt(dbm: float) -> float:
    """dBm (or dBm/Hz) to W (or W/Hz)."""
    return 10.0 ** ((dbm - 30.0) / 10.0)


@dataclass(frozen=True)
class ScenarioConfig:
    """One scenario of the UAV-assisted crowdsensing network."""

    # --- network and time ---
    num_users: int = positive_int(20)  # K
    num_uavs: int = positive_int(5)  # U
    area_x_m: float = positive(1000.0)  # X_max
    area_y_m: float = positive(1000.0)  # Y_max
    num_slots: int = positive_int(20)  # N
    slot_s: float = positive(1.0)  # delta; T = N * delta = 20 s

    # --- users: sensing and computing ---
    sensing_rate_bps: tuple[float, float] = low_high((5e6, 10e6))  # o_k ~ U[5, 10] Mbit/s, drawn at reset
    user_cycles_per_bit: tuple[float, float] = low_high((100.0, 500.0))  # C_k, drawn at reset
    uav_cycles_per_bit: tuple[float, float] = low_high((100.0, 500.0))  # C_u, drawn at reset
    user_cpu_hz: float = positive(1e9)  # f_k^max
    uav_cpu_hz: float = positive(8e9)  # f_u^max
    kappa: float = positive(1e-28)  # effective switched capacitance, users and UAVs
    sensing_energy_j_per_bit: float = non_negative(1e-8)  # e_k
    tx_power_w: float = positive(0.2)  # p_k
    user_energy_budget_j: tuple[float, float] = low_high((0.05, 0.25))  # E_k^max per slot, drawn at reset
    uav_energy_budget_j: tuple[float, float] = low_high((250.0, 350.0))  # E_u^max per slot, drawn at reset

    # --- channel ---
    bandwidth_hz: float = positive(10e6)  # B_u, per UAV
    gain_at_1m_db: float = finite(-30.0)  # beta0
    noise_dbm_per_hz: float = finite(-127.0)  # N0
    rician_k_db: float = finite(10.0)  # K_a

    # --- UAV kinematics ---
    altitude_min_m: float = positive(100.0)  # Z_min
    altitude_max_m: float = positive(300.0)  # Z_max
    max_speed_mps: float = positive(30.0)  # v_max
    max_accel_mps2: float = positive(3.0)  # a_max
    min_separation_m: float = non_negative(50.0)  # d_min

    # --- rotary-wing flight power (Zeng, Xu, Zhang 2019) ---
    blade_profile_power_w: float = non_negative(79.86)  # P0
    induced_power_w: float = non_negative(88.63)  # P_i
    rotor_solidity: float = non_negative(0.05)  # s
    hover_induced_velocity_mps: float = positive(3.6)  # v0 (the paper's value; Zeng et al. have 4.03)
    tip_speed_mps: float = positive(120.0)  # U_tip = Omega r
    fuselage_drag_ratio: float = non_negative(0.6)  # d0
    air_density_kg_m3: float = positive(1.225)  # rho
    rotor_disc_area_m2: float = positive(0.503)  # A
    climb_weight_n: float = non_negative(20.0)  # G in G * max(v_z, 0)

    # --- user mobility: Gauss-Markov ---
    gm_speed_memory: float = probability(0.5)  # c1
    gm_direction_memory: float = probability(0.5)  # c2
    gm_mean_speed_mps: float = non_negative(2.0)  # v_bar
    gm_speed_noise_mps: float = non_negative(1.0)  # std of Psi'
    gm_direction_noise_rad: float = non_negative(0.5)  # std of Psi

    # --- rewards: data in Mbit, energy in J, distance in m ---
    # (book: Modelling decisions, 'The rewards' and 'Penalty factors')
    user_reward: str = choice("objective", USER_REWARDS)  # "objective" (D_loc only when scheduled) or "paper"
    penalty_user_energy: float = non_negative(200.0)  # mu^e, Mbit per J over budget
    penalty_user_data: float = non_negative(2.0)  # mu^c, per Mbit processed beyond sensed
    penalty_user_compute: float = non_negative(1.0)  # mu^t, per Mbit computed beyond transmitted
    penalty_uav_energy: float = non_negative(50.0)  # mu_bar^e, Mbit per J over budget
    penalty_uav_compute: float = non_negative(1.0)  # mu_bar^t, per Mbit computed beyond transmitted
    penalty_area: float = non_negative(1.0)  # mu_bar^r, per m outside the area
    penalty_separation: float = non_negative(1.0)  # mu_bar^c, per m closer than d_min

    # --- observations (book: Modelling decisions, 'Observations and state') ---
    user_relative_features: bool = flag(False)  # add (dx, dy, distance) to each UAV in the user observation
    uav_sees_association: bool = flag(False)  # add "user k chose me last slot" to the UAV observation
    state_time_feature: bool = flag(True)  # append slot / N to the global state
    compact_state: bool = flag(False)  # the global state holds each agent's own quantities once (4K + 4U)

    # --- numerics ---
    # budgets are compared with this slack (book: Modelling decisions, 'Numerics')
    energy_tolerance_j: float = non_negative(1e-9)

    def __post_init__(self) -> None:
        validate(self)
        if self.altitude_min_m > self.altitude_max_m:
            raise ValueError(
                "ScenarioConfig.altitude_min_m must not exceed altitude_max_m, got "
                f"{self.altitude_min_m!r} > {self.altitude_max_m!r}"
            )
        doubts = self.implausible()
        if doubts:
            warnings.warn(
                "ScenarioConfig looks implausible: " + "; ".join(doubts),
                ImplausibleScenarioWarning,
                stacklevel=3,
            )

    def implausible(self) -> list[str]:
        """What looks wrong by orders of magnitude (empty for the paper's scenario and its variants)."""
        checks = (
            (self.bandwidth_hz < 1e3, f"bandwidth_hz = {self.bandwidth_hz:g} is below 1 kHz"),
            (self.uav_cpu_hz < 1e6, f"uav_cpu_hz = {self.uav_cpu_hz:g} is below 1 MHz"),
            (self.user_cpu_hz < 1e6, f"user_cpu_hz = {self.user_cpu_hz:g} is below 1 MHz"),
            (self.sensing_rate_bps[1] < 1e3, f"sensing_rate_bps = {self.sensing_rate_bps} is below 1 kbit/s"),
            (
                min(self.area_x_m, self.area_y_m) < 10.0 or max(self.area_x_m, self.area_y_m) > 1e5,
                f"the area {self.area_x_m:g} m x {self.area_y_m:g} m is outside 10 m to 100 km",
            ),
            (
                self.min_separation_m > math.hypot(self.area_x_m, self.area_y_m),
                f"min_separation_m = {self.min_separation_m:g} exceeds the area's diagonal "
                f"{math.hypot(self.area_x_m, self.area_y_m):.0f} m",
            ),
            (self.tx_power_w > 100.0, f"tx_power_w = {self.tx_power_w:g} is above 100 W"),
            (self.max_speed_mps > 200.0, f"max_speed_mps = {self.max_speed_mps:g} is above 200 m/s"),
            (self.slot_s > 3600.0, f"slot_s = {self.slot_s:g} is above an hour"),
        )
        return [text for bad, text in checks if bad]

    # --- derived quantities ---
    @property
    def horizon_s(self) -> float:
        """T = N * delta."""
        return self.num_slots * self.slot_s

    @property
    def gain_at_1m(self) -> float:
        """beta0 as a linear power ratio."""
        return db_to_linear(self.gain_at_1m_db)

    @property
    def noise_w_per_hz(self) -> float:
        """N0 in W/Hz."""
        return dbm_to_watt(self.noise_dbm_per_hz)

    @property
    def rician_k(self) -> float:
        """K_a as a linear ratio."""
        return db_to_linear(self.rician_k_db)

    @property
    def hover_power_w(self) -> float:
        """P(0) = P0 + P_i."""
        return self.blade_profile_power_w + self.induced_power_w

    def replace(self, **changes) -> "ScenarioConfig":
        """``dataclasses.replace`` as a method."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """The fields as a JSON-ready dict (ranges as lists)."""
        return {
            f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
            for f in dataclasses.fields(self)
        }

    @classmethod
    def from_dict(cls, data: dict) -> "ScenarioConfig":
        """Inverse of :meth:`to_dict`; unknown keys raise ``ValueError``."""
        check_known_fields(cls, data)
        return cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()})


DENSITIES = ("uavs", "users")


def at_paper_density(num_users: int, num_uavs: int, keep: str = "uavs") -> dict:
    """ScenarioConfig overrides for ``num_users`` users and ``num_uavs`` UAVs in an area grown from the
    paper's so that one density stays the paper's: the UAVs per square metre (``keep="uavs"``) or the
    users per square metre (``keep="users"``); each side is scaled by the square root of the ratio.
    Every UAV keeps its own band and CPU, so nothing else grows with the network.

    With another ratio of users to UAVs than the paper's, the two densities and the users per UAV
    cannot all stay the paper's. Keeping the UAVs' density keeps what each UAV faces (the area it
    covers, hence its distances to the users and how long it takes to cross its share) and changes
    only the users per UAV, which the two counts fix whatever the area (book: Modelling decisions,
    'A network five times larger')."""
    for name, value in (("num_users", num_users), ("num_uavs", num_uavs)):
        check(name, value, POSITIVE_INT)
    check("keep", keep, one_of(DENSITIES))
    paper = ScenarioConfig()
    grown = num_uavs / paper.num_uavs if keep == "uavs" else num_users / paper.num_users
    side = math.sqrt(grown)
    overrides = {
        "num_users": num_users,
        "num_uavs": num_uavs,
        "area_x_m": paper.area_x_m * side,
        "area_y_m": paper.area_y_m * side,
    }
    ScenarioConfig(**overrides)  # validated like every scenario
    return overrides


#: Five times the paper's network (K = 100, U = 20) at the paper's UAVs per square metre, 2 km x 2 km.
LARGE_NETWORK = at_paper_density(100, 20)


def resolve_cfg(cfg) -> ScenarioConfig:
    """``cfg``, or the paper's ``ScenarioConfig()`` for ``None``; ValueError for anything else."""
    if cfg is None:
        return ScenarioConfig()
    if not isinstance(cfg, ScenarioConfig):
        raise ValueError(f"cfg must be a ScenarioConfig or None, got {type(cfg).__name__}")
    return cfg
