"""Data sensed, offloaded and computed in one slot, in bits (paper Sec. II-C;
book: chapter 3, 'Data in one slot').

A slot of length delta = ``cfg.slot_s`` (s) is split by user k as: xi1 delta for sensing, then of
the rest (1 - xi1) xi2 delta for the uplink and (1 - xi1)(1 - xi2) delta for the UAV's computing;
local computing runs during the whole (1 - xi1) delta. Every function broadcasts over leading
batch dimensions, float64 in and out.
"""

from __future__ import annotations

import numpy as np

from mcs.model.config import ScenarioConfig


def check_time_fraction(name: str, value) -> np.ndarray:
    """``value`` as a float64 array, or ``ValueError`` naming ``name`` unless all entries lie in (0, 1).

    One pass over the data (``|x - 1/2| < 1/2`` is False for NaN as well as outside the open interval).
    """
    value = np.asarray(value, dtype=np.float64)
    if not (np.abs(value - 0.5) < 0.5).all():
        bad = value[~(np.abs(value - 0.5) < 0.5)].flat[0]
        raise ValueError(f"{name} must lie in the open interval (0, 1), got {bad!r}")
    return value


def sensed_bits(xi1, sensing_rate_bps, cfg: ScenarioConfig):
    """Sensed data D^s = xi1 o delta in bit; o = sensing rate in bit/s, delta in s."""
    xi1 = check_time_fraction("xi1", xi1)
    return xi1 * np.asarray(sensing_rate_bps, dtype=np.float64) * cfg.slot_s


def offloaded_bits(xi1, xi2, rate_bps, cfg: ScenarioConfig):
    """Offloaded data D^t = (1 - xi1) xi2 R delta in bit; R = uplink rate in bit/s, delta in s."""
    xi1 = check_time_fraction("xi1", xi1)
    xi2 = check_time_fraction("xi2", xi2)
    return (1.0 - xi1) * xi2 * np.asarray(rate_bps, dtype=np.float64) * cfg.slot_s


def local_bits(local_cpu_hz, xi1, cycles_per_bit, cfg: ScenarioConfig):
    """Locally computed data D_loc = f_k (1 - xi1) delta / C_k in bit.

    f_k in Hz (cycles/s), C_k in cycles/bit, delta in s.
    """
    xi1 = check_time_fraction("xi1", xi1)
    return (
        np.asarray(local_cpu_hz, dtype=np.float64)
        * ((1.0 - xi1) * cfg.slot_s)
        / np.asarray(cycles_per_bit, dtype=np.float64)
    )


def uav_computed_bits(uav_cpu_hz, xi1, xi2, cycles_per_bit, cfg: ScenarioConfig):
    """Data computed by the UAV for the user, D^comp = f_{k,u} (1 - xi1)(1 - xi2) delta / C_u in bit.

    f_{k,u} in Hz (the UAV's CPU share for this user), C_u in cycles/bit, delta in s.
    """
    xi1 = check_time_fraction("xi1", xi1)
    xi2 = check_time_fraction("xi2", xi2)
    return (
        np.asarray(uav_cpu_hz, dtype=np.float64)
        * ((1.0 - xi1) * (1.0 - xi2) * cfg.slot_s)
        / np.asarray(cycles_per_bit, dtype=np.float64)
    )


def processed_bits(local_bits, offloaded_bits, sensed_bits, computed_bits):
    """The data a user's slot processes, ``D_loc + min(D^comp, D^t, D^s - D_loc)`` in bit: the UAV
    computes at most what arrived, and nothing counts twice (book: Modelling decisions, 'The
    processed-data metric'). The energy conditions (a user or UAV over its budget) are the caller's."""
    sent = np.minimum(offloaded_bits, np.maximum(sensed_bits - local_bits, 0.0))  # D^t <= D^s - D_loc
    return local_bits + np.minimum(computed_bits, sent)  # D^comp <= D^t
