"""Energy of users and UAVs in one slot, and the rotary-wing flight power
(book: chapter 3, 'The rotary-wing flight power').

Energies in J, powers in W, speeds in m/s, CPU frequencies in Hz, delta = ``cfg.slot_s`` in s.
Every function broadcasts over leading batch dimensions, float64 in and out.
"""

from __future__ import annotations

import numpy as np

from mcs.model.computing import check_time_fraction
from mcs.model.config import ScenarioConfig


def sensing_energy(sensed_bits, cfg: ScenarioConfig):
    """Sensing energy E^s = e_k D^s in J; D^s in bit, e_k = ``cfg.sensing_energy_j_per_bit`` in J/bit."""
    return cfg.sensing_energy_j_per_bit * np.asarray(sensed_bits, dtype=np.float64)


def transmit_energy(xi1, xi2, cfg: ScenarioConfig):
    """Uplink energy E^t = p (1 - xi1) xi2 delta in J; p = ``cfg.tx_power_w`` in W."""
    xi1 = check_time_fraction("xi1", xi1)
    xi2 = check_time_fraction("xi2", xi2)
    return (cfg.tx_power_w * cfg.slot_s) * (1.0 - xi1) * xi2


def local_cpu_energy(local_cpu_hz, xi1, cfg: ScenarioConfig):
    """Local computing energy E_loc = kappa f_k^3 (1 - xi1) delta in J; f_k in Hz, kappa in J s^2."""
    xi1 = check_time_fraction("xi1", xi1)
    f = np.asarray(local_cpu_hz, dtype=np.float64)
    return (cfg.kappa * cfg.slot_s) * (f * f * f) * (1.0 - xi1)


def uav_cpu_energy(uav_cpu_hz, xi1, xi2, cfg: ScenarioConfig):
    """UAV computing energy for one user, E^comp = kappa f_{k,u}^3 (1 - xi1)(1 - xi2) delta in J."""
    xi1 = check_time_fraction("xi1", xi1)
    xi2 = check_time_fraction("xi2", xi2)
    f = np.asarray(uav_cpu_hz, dtype=np.float64)
    return (cfg.kappa * cfg.slot_s) * (f * f * f) * ((1.0 - xi1) * (1.0 - xi2))


def induced_power(horizontal_speed_mps, cfg: ScenarioConfig):
    """Exact induced power of Zeng, Xu, Zhang (2019) in W at horizontal speed V (m/s):

    P_i (sqrt(1 + V^4 / (4 v0^4)) - V^2 / (2 v0^2))^(1/2),

    evaluated as P_i / sqrt(sqrt(1 + x^2) + x) with x = V^2 / (2 v0^2), which is the same number
    without the cancellation of the printed form at high speed. P_i at hover, ~ P_i v0 / V at high V.
    """
    speed = np.asarray(horizontal_speed_mps, dtype=np.float64)
    x = (speed * speed) / (2.0 * cfg.hover_induced_velocity_mps**2)
    return cfg.induced_power_w / np.sqrt(np.sqrt(1.0 + x * x) + x)


def _horizontal_terms(velocity, cfg: ScenarioConfig):
    """Horizontal speed squared V^2, blade-profile and parasite power (W) of ``velocity`` (..., 3)."""
    velocity = np.asarray(velocity, dtype=np.float64)
    if velocity.shape[-1:] != (3,):
        raise ValueError(f"velocity must have shape (..., 3), got {velocity.shape}")
    speed_sq = velocity[..., 0] ** 2 + velocity[..., 1] ** 2
    profile = cfg.blade_profile_power_w * (1.0 + (3.0 / cfg.tip_speed_mps**2) * speed_sq)
    parasite_coeff = (
        0.5 * cfg.fuselage_drag_ratio * cfg.air_density_kg_m3 * cfg.rotor_solidity * cfg.rotor_disc_area_m2
    )
    parasite = parasite_coeff * speed_sq * np.sqrt(speed_sq)
    return speed_sq, profile, parasite, velocity[..., 2]


def flight_power(velocity, cfg: ScenarioConfig):
    """Flight power P(v) in W of a rotary-wing UAV with velocity v = (v_x, v_y, v_z) in m/s:

    P = P0 (1 + 3 V^2 / U_tip^2) + P_i (sqrt(1 + V^4 / (4 v0^4)) - V^2 / (2 v0^2))^(1/2)
        + d0 rho s A V^3 / 2 + G max(v_z, 0),     V = sqrt(v_x^2 + v_y^2).

    The exact induced term of Zeng et al. (finite at hover: P(0) = P0 + P_i) and the vertical term
    clipped at 0 (descending costs nothing extra); both correct errata of the paper's formula.
    """
    speed_sq, profile, parasite, climb = _horizontal_terms(velocity, cfg)
    return (
        profile
        + induced_power(np.sqrt(speed_sq), cfg)
        + parasite
        + cfg.climb_weight_n * np.maximum(climb, 0.0)
    )


def flight_power_paper(velocity, cfg: ScenarioConfig):
    """The paper's printed flight power in W (kept for the book's errata plot):

    P = P0 (1 + 3 V^2 / U_tip^2) + P_i v0 / V^2 + d0 rho s A V^3 / 2 + G v_z.

    Its induced term has units W s/m and is infinite at hover (inf is returned at V = 0), and G v_z
    is negative when descending.
    """
    speed_sq, profile, parasite, climb = _horizontal_terms(velocity, cfg)
    with np.errstate(divide="ignore"):
        induced = (cfg.induced_power_w * cfg.hover_induced_velocity_mps) / speed_sq
    return profile + induced + parasite + cfg.climb_weight_n * climb


def flight_power_high_speed_limit(velocity, cfg: ScenarioConfig):
    """Flight power in W with the induced term replaced by its high-speed limit P_i v0 / V:

    P = P0 (1 + 3 V^2 / U_tip^2) + P_i v0 / V + d0 rho s A V^3 / 2 + G max(v_z, 0).

    Agrees with :func:`flight_power` as V -> infinity (the induced terms' ratio tends to 1);
    inf at hover.
    """
    speed_sq, profile, parasite, climb = _horizontal_terms(velocity, cfg)
    with np.errstate(divide="ignore"):
        induced = (cfg.induced_power_w * cfg.hover_induced_velocity_mps) / np.sqrt(speed_sq)
    return profile + induced + parasite + cfg.climb_weight_n * np.maximum(climb, 0.0)


def top_speed(budget_j: float, cfg: ScenarioConfig, climb_mps: float = 0.0, compute_j: float = 0.0) -> float:
    """The largest horizontal speed (m/s, on a 1 mm/s grid) whose flight energy in one slot plus
    ``compute_j`` fits ``budget_j``; NaN if not even hovering fits (book: chapter 3, 'What the energy
    budgets mean')."""
    grid = np.linspace(0.0, cfg.max_speed_mps, 30001)
    velocity = np.stack([grid, np.zeros_like(grid), np.full_like(grid, climb_mps)], axis=-1)
    fits = flight_power(velocity, cfg) * cfg.slot_s + compute_j <= budget_j
    return float(grid[fits].max()) if fits.any() else float("nan")
