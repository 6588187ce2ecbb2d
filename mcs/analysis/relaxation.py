"""The relaxed problem of one slot and its certified bound (steps 4 and 5 of :mod:`mcs.analysis.bounds`).

:func:`slot_bounds` prices the pooled bandwidth and CPU with multipliers lambda, nu >= 0, searches
for good multipliers on an approximate dual function, and then certifies each user's priced maximum
Phi_k at the multipliers found; :mod:`mcs.analysis.bounds` explains why any multipliers give a valid bound
and applies it to the slots of whole episodes.

User k's inner problem and its certified maximum
------------------------------------------------
With T = 1 - xi1, uplink time a = T xi2 delta and UAV computing time c = T (1 - xi2) delta, the user
keeps x = D_loc and y = its capped UAV data, y <= D^t = a R(B), y <= f c / C_u, x + y <= D^s. Given
(xi1, xi2), the best x is its largest value (moving data from y to x keeps the value and frees
resources): ``x = min(f^max T delta / C_k, D^s, cbrt(A) (T delta)^(2/3) / (cbrt(kappa) C_k))`` with
``A = E_k^max + tol - e_k o_k xi1 delta - p T xi2 delta`` (no scheduled point if A < 0), and the
cheapest CPU for y is f = y C_u / c, so

    Phi_k = max_{xi1, xi2} [ x + max_{0 <= B <= B_u} ( min(a R(B), Y) (1 - nu / c) - lambda B ) ],
    Y = min(D^s - x, c f^max / C_u).

The inner maximum over B is of a concave function: below B_Y = R^{-1}(Y / a) it is bounded by a
tangent line at a numerical maximiser (a concave function lies below its tangents), above B_Y by
``Y (1 - nu/c) - lambda B_Y``, with B_Y replaced by an estimate certified to lie below it (R is
increasing, so R(B) <= Y / a proves B <= B_Y); no solver accuracy is trusted. Over a cell
[xi1_lo, xi1_hi] x [xi2_lo, xi2_hi] of (xi1, xi2), every quantity is replaced by its most favourable
end (D^s at xi1_hi; T at xi1_lo; a at xi2_hi; c at xi2_lo; A with the sensing energy at xi1_lo and
the uplink energy at (1 - xi1_hi) xi2_lo): the same formula
then bounds every point of the cell, because the value is nondecreasing in D^s, T, A, a and c
separately. A branch and bound over cells (covering [eps, 1 - eps]^2, eps = ``XI_EPS``) returns the
largest cell bound, refining the cells that could still beat the best point found. The result is
multiplied by ``1 + SAFETY`` against rounding.

Tightness settings (``depth`` of the branch and bound, the multiplier search) change only how
tight the bound is, never its validity.
"""

from __future__ import annotations

import math

import numpy as np

from mcs.envs.vector_env import BITS_PER_MBIT, XI_EPS
from mcs.model.config import ScenarioConfig, resolve_cfg

_LN2 = math.log(2.0)
SAFETY = 1e-9  # relative margin added to every bound against floating-point rounding
# coarse grid of the multipliers (lambda in bit/Hz, nu in s) that starts the pattern search
LAMBDA_GRID = (0.0, 0.05, 0.1, 0.2, 0.4, 0.8, 1.6)
NU_GRID = (0.0, 0.03, 0.06, 0.12, 0.25, 0.5, 1.0)


# ---------------------------------------------------------------------- rate helpers
def _rate(bandwidth, snr_hz):
    """R(B) = B log2(1 + S / B) in bit/s (``S = p |g|^2 / N0`` in Hz), 0 at B = 0."""
    safe = np.where(bandwidth > 0.0, bandwidth, 1.0)
    return np.where(bandwidth > 0.0, safe / _LN2 * np.log1p(snr_hz / safe), 0.0)


def _rate_slope(bandwidth, snr_hz):
    """R'(B) = (ln(1 + s) - s / (1 + s)) / ln 2 with s = S / B (B > 0)."""
    s = snr_hz / bandwidth
    return (np.log1p(s) - s / (1.0 + s)) / _LN2


def _stationary_bandwidth(weight, lam, snr_hz, iterations: int = 4):
    """Approximate argmax_B of weight R(B) - lam B (inf where lam = 0); only a tangent point, so its
    accuracy matters to the tightness, never to the validity."""
    positive = lam > 0.0
    target = np.where(positive, lam * _LN2 / np.maximum(weight, 1e-300), 1.0)
    # h(s) = ln(1+s) - s/(1+s) = target: asymptotes s^2/2 (small s) and ln s - 1 (large s), then Newton
    s = np.where(
        target < 0.5,
        np.sqrt(2.0 * target) * (1.0 + np.sqrt(2.0 * target) / 1.5),
        np.exp(np.minimum(target, 40.0) + 1.0),
    )
    s = np.maximum(s, 1e-12)
    for _ in range(iterations):
        h = np.log1p(s) - s / (1.0 + s) - target
        dh = s / ((1.0 + s) * (1.0 + s))
        s = np.clip(s - h / dh, s * 0.25, s * 4.0)
    return np.where(positive, snr_hz / s, np.inf)


def _bandwidth_lower(rate, snr_hz, iterations: int = 5):
    """A bandwidth B_lo with R(B_lo) <= rate (so B_lo <= R^{-1}(rate)); inf if rate >= S / ln 2.

    Newton on ln(1 + v) = alpha v (v = S / B, alpha = rate ln2 / S) from a start right of the root;
    the result is then certified by evaluating R, and replaced by 0 (always valid) where that fails.
    """
    alpha = rate * _LN2 / snr_hz
    reachable = alpha < 1.0
    solvable = reachable & (alpha > 0.0)
    a = np.where(solvable, alpha, 0.5)
    v = np.where(a < 0.5, 2.0 * np.log(1.0 / a) / a, 2.0 * (1.0 - a) / (a * a))  # right of the root
    for _ in range(iterations):
        g = np.log1p(v) - a * v
        dg = 1.0 / (1.0 + v) - a
        step = np.where(dg < 0.0, g / np.where(dg < 0.0, dg, -1.0), -v)  # left of the root: double v
        v = np.clip(v - step, v * 0.5, v * 2.0)
    band = snr_hz / v * (1.0 - 1e-9)
    band = np.where(_rate(band, snr_hz) <= rate, band, 0.0)  # R increasing: R(band) <= rate certifies it
    return np.where(reachable, np.where(solvable, band, 0.0), np.inf)


def _offload_bound(up_time, comp_time, cap_bits, snr_hz, lam, nu, band_max):
    """Upper bound of max_{0 <= B <= band_max} min(a R(B), Y) (1 - nu / c) - lam B (bits)."""
    margin = 1.0 - nu / comp_time
    active = (margin > 0.0) & (cap_bits > 0.0)
    weight = up_time * margin  # w
    capped = cap_bits * margin
    # B_Y: below it the cap is not reached; on [B_Y, B_u] the value is at most capped - lam B_Y
    band_cap = _bandwidth_lower(np.where(active, cap_bits, 0.0) / up_time, snr_hz)
    top = np.minimum(band_cap, band_max)
    below = band_cap < band_max
    piece_high = np.where(below, capped - lam * np.where(below, band_cap, 0.0), -np.inf)
    # on [0, top]: value <= w R(B) - lam B, concave: bounded by its tangent at a near-maximiser
    b0 = _stationary_bandwidth(weight, lam, snr_hz)
    b0 = np.clip(np.where(np.isnan(b0), top, b0), np.minimum(1.0, top), top)
    b0 = np.where(b0 > 0.0, b0, 1.0)
    f0 = weight * _rate(b0, snr_hz) - lam * b0
    slope = weight * _rate_slope(b0, snr_hz) - lam
    piece_low = f0 + np.where(slope >= 0.0, slope * np.maximum(top - b0, 0.0), -slope * b0)
    piece_low = np.where(top > 0.0, np.minimum(piece_low, capped), 0.0)
    value = np.maximum(np.maximum(piece_low, piece_high), 0.0)
    return np.where(active, value, 0.0)


def _cell_bound(xi1_lo, xi1_hi, xi2_lo, xi2_hi, user, lam, nu, cfg: ScenarioConfig):
    """Upper bound (bits) of user k's priced value over a cell of (xi1, xi2); -inf where no point of
    the cell keeps the user within its budget. ``user``: dict of per-problem arrays."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return _cell_bound_raw(xi1_lo, xi1_hi, xi2_lo, xi2_hi, user, lam, nu, cfg)


def _cell_bound_raw(xi1_lo, xi1_hi, xi2_lo, xi2_hi, user, lam, nu, cfg: ScenarioConfig):
    delta = cfg.slot_s
    o, cycles, budget, snr = user["o"], user["cycles"], user["budget"], user["snr"]
    sensed = xi1_hi * o * delta
    active = (1.0 - xi1_lo) * delta
    spare = (
        budget
        + cfg.energy_tolerance_j
        - cfg.sensing_energy_j_per_bit * o * delta * xi1_lo
        - cfg.tx_power_w * delta * (1.0 - xi1_hi) * xi2_lo
    )
    feasible = spare >= 0.0
    local = np.minimum(cfg.user_cpu_hz * active / cycles, sensed)
    local = np.minimum(local, np.cbrt(np.maximum(spare, 0.0) / cfg.kappa) * active ** (2.0 / 3.0) / cycles)
    up_time = active * xi2_hi
    comp_time = active * (1.0 - xi2_lo)
    cap = np.minimum(sensed - local, comp_time * user["uav_bits_rate"])
    offload = _offload_bound(up_time, comp_time, cap, snr, lam, nu, cfg.bandwidth_hz)
    return np.where(feasible, local + offload, -np.inf)


def _certified_max(
    user,
    lam,
    nu,
    cfg,
    initial: int = 8,
    depth: int = 6,
    tol_bits: float = 1000.0,
    rel_tol: float = 2e-3,
    chunk: int = 4096,
):
    """max(0, an upper bound of Phi) for every problem (bits), by branch and bound over xi cells.

    Cells start as an ``initial`` x ``initial`` grid of [eps, 1 - eps]^2; a cell that could still beat
    its problem's best point is split into four, at most ``depth`` times. A problem is finished when no
    cell can beat its best point by more than ``max(tol_bits, rel_tol * best)``. Every discarded cell's
    bound enters the answer, so the answer is the largest bound over a set of cells that covers the
    square, whatever the tolerances and the depth (they only decide how tight it is).
    """
    P = len(user["o"])
    out = np.empty(P)
    edges = np.linspace(XI_EPS, 1.0 - XI_EPS, initial + 1)
    lo1, lo2 = (v.ravel() for v in np.meshgrid(edges[:-1], edges[:-1], indexing="ij"))
    for start in range(0, P, chunk):
        idx = np.arange(start, min(start + chunk, P))
        n = len(idx)
        best = np.zeros(n)  # the unscheduled user: 0
        bound = np.zeros(n)  # max over discarded cells' bounds (and 0)
        pid = np.repeat(np.arange(n), initial * initial)
        c1, c2 = np.tile(lo1, n), np.tile(lo2, n)
        width = edges[1] - edges[0]
        for level in range(depth + 1):
            sub = {key: value[idx][pid] for key, value in user.items()}
            lam_p, nu_p = lam[idx][pid], nu[idx][pid]
            ub = _cell_bound(c1, c1 + width, c2, c2 + width, sub, lam_p, nu_p, cfg)
            m1, m2 = c1 + width / 2, c2 + width / 2
            point = _cell_bound(m1, m1, m2, m2, sub, lam_p, nu_p, cfg)
            np.maximum.at(best, pid, point)
            top = np.full(n, -np.inf)
            np.maximum.at(top, pid, ub)
            gap = np.maximum(tol_bits, rel_tol * best)
            open_problem = (top > best + gap)[pid]
            keep = open_problem & (ub > best[pid]) if level < depth else np.zeros(len(pid), dtype=bool)
            np.maximum.at(bound, pid[~keep], ub[~keep])
            if level == depth or not keep.any():
                break
            pid, c1, c2 = pid[keep], c1[keep], c2[keep]
            width /= 2.0
            pid = np.repeat(pid, 4)
            c1 = np.repeat(c1, 4) + np.tile([0.0, 0.0, width, width], len(c1))
            c2 = np.repeat(c2, 4) + np.tile([0.0, width, 0.0, width], len(c2))
        out[idx] = bound
    return out


# ---------------------------------------------------------------------- one slot, many slots
def _problems(cfg, sensing_rate, user_cycles, user_budget, uav_cycles, fading):
    """Per-problem arrays (flattened over leading axes) of the users' inner problems."""
    snr = cfg.tx_power_w * cfg.gain_at_1m * fading / (cfg.noise_w_per_hz * cfg.altitude_min_m**2)
    uav_bits_rate = cfg.uav_cpu_hz / np.min(uav_cycles, axis=-1)
    shape = fading.shape
    return {
        "o": np.broadcast_to(sensing_rate, shape).ravel().astype(np.float64),
        "cycles": np.broadcast_to(user_cycles, shape).ravel().astype(np.float64),
        "budget": np.broadcast_to(user_budget, shape).ravel().astype(np.float64),
        "snr": snr.ravel().astype(np.float64),
        "uav_bits_rate": np.broadcast_to(uav_bits_rate[..., None], shape).ravel().astype(np.float64),
    }


class _ApproxDual:
    """Phi on a fixed grid of (xi1, xi2) points, for the search over the multipliers only."""

    def __init__(self, cfg, user, num_slots_total, num_users, points: int = 8):
        grid = np.linspace(XI_EPS, 1.0 - XI_EPS, points)
        g1, g2 = (v.ravel() for v in np.meshgrid(grid, grid, indexing="ij"))
        self.cfg, self.shape = cfg, (num_slots_total, num_users, len(g1))
        rep = {key: np.repeat(value, len(g1)) for key, value in user.items()}
        x1, x2 = np.tile(g1, len(user["o"])), np.tile(g2, len(user["o"]))
        self.args = (x1, x2, rep)

    def __call__(self, lam, nu):
        """Approximate dual function (bits) per slot for per-slot multipliers lam, nu."""
        x1, x2, rep = self.args
        per = self.shape[1] * self.shape[2]
        value = _cell_bound(x1, x1, x2, x2, rep, np.repeat(lam, per), np.repeat(nu, per), self.cfg)
        value = np.maximum(value.reshape(self.shape).max(axis=2), 0.0).sum(axis=1)
        return value


def _dual_terms(cfg, uav_cycles):
    """sum_u B_u and sum_u f_u^max / C_u per slot (bits per unit of each multiplier)."""
    return cfg.num_uavs * cfg.bandwidth_hz, cfg.uav_cpu_hz * np.sum(1.0 / uav_cycles, axis=-1)


def _search_multipliers(approx, band_total, cpu_total, iterations: int = 12):
    """Pattern search of min over (lam, nu) >= 0 of the approximate dual, all slots at once."""
    S = approx.shape[0]

    def dual(lam, nu):
        return approx(lam, nu) + lam * band_total + nu * cpu_total

    best_val = np.full(S, np.inf)
    lam = np.zeros(S)
    nu = np.zeros(S)
    for a in LAMBDA_GRID:
        for b in NU_GRID:
            la, nb = np.full(S, a), np.full(S, b)
            val = dual(la, nb)
            better = val < best_val
            best_val, lam, nu = (
                np.where(better, val, best_val),
                np.where(better, la, lam),
                np.where(better, nb, nu),
            )
    step_l, step_n = np.full(S, 0.05), np.full(S, 0.03)
    for _ in range(iterations):
        moved = np.zeros(S, dtype=bool)
        for dl, dn in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            la = np.maximum(lam + dl * step_l, 0.0)
            nb = np.maximum(nu + dn * step_n, 0.0)
            val = dual(la, nb)
            better = val < best_val
            best_val, lam, nu = (
                np.where(better, val, best_val),
                np.where(better, la, lam),
                np.where(better, nb, nu),
            )
            moved |= better
        step_l = np.where(moved, step_l, step_l / 2.0)
        step_n = np.where(moved, step_n, step_n / 2.0)
    return lam, nu


def slot_bounds(
    cfg,
    sensing_rate,
    user_cycles,
    user_budget,
    uav_cycles,
    fading,
    coupled: bool = True,
    search_points: int = 5,
    search_iterations: int = 8,
    depth: int = 6,
) -> dict:
    """Upper bounds (Mbit) on the processed data of slots.

    Args:
        cfg: the scenario.
        sensing_rate, user_cycles, user_budget: (..., K) o_k (bit/s), C_k, E_k^max (J) per slot.
        uav_cycles: (..., U) C_u per slot.
        fading: (..., K) the slot's ``|g_hat_k|^2``.
        coupled: False gives only the uncoupled bound (lambda = nu = 0).
        search_points, search_iterations: the approximate search over the multipliers (any result is
            valid; coarser settings only loosen the bound).
        depth: refinement levels of the branch and bound (more is tighter and slower).

    Returns:
        dict with ``"dual"`` and ``"uncoupled"`` (arrays of the leading shape, Mbit), and the
        multipliers ``"lambda_bit_per_hz"``, ``"nu_s"``.
    """
    cfg = resolve_cfg(cfg)
    fading = np.asarray(fading, dtype=np.float64)
    if fading.ndim < 1 or fading.shape[-1] != cfg.num_users:
        raise ValueError(f"fading must have shape (..., K) with K = {cfg.num_users}, got {fading.shape}")
    if not np.all(np.isfinite(fading)) or np.any(fading < 0.0):
        raise ValueError("fading must be finite and >= 0")
    lead = fading.shape[:-1]
    uav_cycles = np.broadcast_to(np.asarray(uav_cycles, dtype=np.float64), lead + (cfg.num_uavs,))
    user = _problems(cfg, sensing_rate, user_cycles, user_budget, uav_cycles, fading)
    S, K = int(np.prod(lead, dtype=np.int64)), cfg.num_users
    band_total, cpu_total = _dual_terms(cfg, uav_cycles.reshape(S, cfg.num_uavs))
    zeros = np.zeros(S * K)
    free = _certified_max(user, zeros, zeros, cfg, depth=depth).reshape(S, K).sum(axis=1)
    uncoupled = free * (1.0 + SAFETY) / BITS_PER_MBIT
    out = {"uncoupled": uncoupled.reshape(lead)}
    if not coupled:
        return out
    approx = _ApproxDual(cfg, user, S, K, points=search_points)
    lam, nu = _search_multipliers(approx, band_total, cpu_total, iterations=search_iterations)
    priced = _certified_max(user, np.repeat(lam, K), np.repeat(nu, K), cfg, depth=depth)
    dual = priced.reshape(S, K).sum(axis=1) + lam * band_total + nu * cpu_total
    dual = np.minimum(dual * (1.0 + SAFETY) / BITS_PER_MBIT, uncoupled)  # lambda = nu = 0 is a choice too
    if not (np.all(np.isfinite(dual)) and np.all(np.isfinite(uncoupled))):
        raise RuntimeError("a slot bound is not finite")
    out.update({"dual": dual.reshape(lead), "lambda_bit_per_hz": lam.reshape(lead), "nu_s": nu.reshape(lead)})
    return out
