"""Theorem 1: the optimal local CPU frequency of a user in closed form
(book: chapter 5, 'The theorem and a proof').

Given the slot's other decisions, user k maximises D_loc = f (1 - xi1) delta / C_k over
0 <= f <= f_k^max subject to

    data:    D_loc + D^t <= D^s                                   (bits)
    energy:  E^s + E^t + kappa f^3 (1 - xi1) delta <= E_k^max     (J)

where D^t and E^t are already summed over the user's associated UAV (sum_u beta_{k,u} ...).
D_loc is increasing in f and each constraint is an upper bound on f, so the feasible set is the
interval [0, min(f_k^max, f^1, f^2)] and its right end is optimal:

    f^1 = (D^s - D^t) C_k / ((1 - xi1) delta)                      (Hz)
    f^2 = cbrt((E_k^max - E^s - E^t) / (kappa (1 - xi1) delta))     (Hz, real cube root)
    f_k* = max(0, min(f_k^max, f^1, f^2)).

When f^1 < 0 or f^2 < 0 even f = 0 breaks a constraint (the other decisions already over-spend);
the theorem then returns 0, the least harmful frequency. The per-user arguments broadcast (float64);
kappa and delta come from the scenario, ``cfg``, last, as in every physics function of the package.
"""

from __future__ import annotations

import numpy as np

from mcs.model.computing import check_time_fraction
from mcs.model.config import ScenarioConfig

#: The three bounds on f_k* (the CPU's f_k^max, the data bound f^1, the energy bound f^2), in the
#: order of the index ``active`` of :func:`local_cpu_bounds`.
BOUND_NAMES = ("f_max", "f_data", "f_energy")


def _data_and_energy_bounds(
    sensed_bits,
    offloaded_bits,
    sensing_energy_j,
    tx_energy_j,
    xi1,
    cycles_per_bit,
    energy_budget_j,
    cfg: ScenarioConfig,
):
    """f^1 and f^2 of Theorem 1, in Hz."""
    if not isinstance(cfg, ScenarioConfig):
        raise ValueError(f"cfg must be a ScenarioConfig (it holds kappa and slot_s), got {cfg!r}")
    xi1 = check_time_fraction("xi1", xi1)
    active_time = (1.0 - xi1) * cfg.slot_s  # (1 - xi1) delta, s
    f_data = (
        (np.asarray(sensed_bits, dtype=np.float64) - offloaded_bits)
        * np.asarray(cycles_per_bit, dtype=np.float64)
        / active_time
    )
    spare_energy = np.asarray(energy_budget_j, dtype=np.float64) - sensing_energy_j - tx_energy_j
    f_energy = np.cbrt(spare_energy / (cfg.kappa * active_time))
    return f_data, f_energy


def optimal_local_cpu(
    sensed_bits,
    offloaded_bits,
    sensing_energy_j,
    tx_energy_j,
    xi1,
    cycles_per_bit,
    energy_budget_j,
    f_max_hz,
    cfg: ScenarioConfig,
):
    """f_k* = max(0, min(f_k^max, f^1, f^2)) in Hz (Theorem 1; see the module docstring).

    Args:
        sensed_bits: D^s in bit.
        offloaded_bits: sum_u beta_{k,u} D^t_{k,u} in bit (0 for an unscheduled user).
        sensing_energy_j: E^s in J.
        tx_energy_j: sum_u beta_{k,u} E^t_{k,u} in J.
        xi1: sensing share of the slot, in (0, 1).
        cycles_per_bit: C_k in cycles/bit.
        energy_budget_j: E_k^max in J.
        f_max_hz: f_k^max in Hz (``cfg.user_cpu_hz`` in the environment).
        cfg: the scenario; its ``kappa`` (effective switched capacitance, J s^2) and ``slot_s``
            (delta, s) enter the bounds.

    Returns:
        float64 array of the broadcast shape, f_k* in Hz.

    Raises:
        ValueError: xi1 outside (0, 1), or cfg not a ScenarioConfig.
    """
    f_data, f_energy = _data_and_energy_bounds(
        sensed_bits, offloaded_bits, sensing_energy_j, tx_energy_j, xi1, cycles_per_bit, energy_budget_j, cfg
    )
    best = np.minimum(np.minimum(np.asarray(f_max_hz, dtype=np.float64), f_data), f_energy)
    return np.maximum(best, 0.0)


def local_cpu_bounds(
    sensed_bits,
    offloaded_bits,
    sensing_energy_j,
    tx_energy_j,
    xi1,
    cycles_per_bit,
    energy_budget_j,
    f_max_hz,
    cfg: ScenarioConfig,
):
    """The three upper bounds of Theorem 1 and which one binds (same arguments as optimal_local_cpu).

    Returns:
        dict of float64 arrays of the broadcast shape: ``"f_max"`` (f_k^max), ``"f_data"`` (f^1),
        ``"f_energy"`` (f^2), ``"f_opt"`` (f_k*), all in Hz, and ``"active"`` (int64): the index
        0, 1, 2 of the smallest bound in :data:`~mcs.model.theorem1.BOUND_NAMES` order (the first one on
        ties), or -1 where f_k* = 0 (a constraint infeasible even at f = 0, or a zero bound).
    """
    f_data, f_energy = _data_and_energy_bounds(
        sensed_bits, offloaded_bits, sensing_energy_j, tx_energy_j, xi1, cycles_per_bit, energy_budget_j, cfg
    )
    bounds = np.stack(np.broadcast_arrays(np.asarray(f_max_hz, dtype=np.float64), f_data, f_energy))
    active = np.argmin(bounds, axis=0)
    smallest = np.take_along_axis(bounds, active[None], axis=0)[0]
    f_opt = np.maximum(smallest, 0.0)
    return {
        "f_max": bounds[0],
        "f_data": bounds[1],
        "f_energy": bounds[2],
        "f_opt": f_opt,
        "active": np.where(f_opt > 0.0, active, -1).astype(np.int64),
    }
