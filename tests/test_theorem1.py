"""Theorem 1 (mcs.model.theorem1) against hand values and a brute-force maximiser on random instances.

The problem of user k in one slot, with everything but its CPU frequency f fixed:

    maximise    D_loc(f) = f (1 - xi1) delta / C
    subject to  0 <= f <= f_max
                D_loc(f) + D^t <= D^s                               (data)
                E^s + E^t + kappa f^3 (1 - xi1) delta <= E^max       (energy)

An instance is *infeasible* when no f in [0, f_max] satisfies both constraints. Both constraints
are tightest at f = 0, so that happens exactly when f = 0 already breaks one of them: D^t > D^s
(the uplink alone carries more than was sensed) or E^s + E^t > E^max (sensing and uplink alone
over-spend the budget). The theorem's max(0, ...) then returns 0, and so does the brute force by
convention (the least harmful frequency; nothing is computed locally).
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mcs.model.computing import local_bits, offloaded_bits, sensed_bits
from mcs.model.config import ScenarioConfig
from mcs.model.energy import local_cpu_energy, sensing_energy, transmit_energy
from mcs.model.theorem1 import BOUND_NAMES, local_cpu_bounds, optimal_local_cpu

# the arguments of Theorem 1 in order; an instance of the brute force carries kappa and slot_s itself,
# the theorem reads them from its scenario
FIELDS = (
    "sensed_bits",
    "offloaded_bits",
    "sensing_energy_j",
    "tx_energy_j",
    "xi1",
    "cycles_per_bit",
    "energy_budget_j",
    "f_max_hz",
    "cfg",
)
INSTANCE_FIELDS = FIELDS[:-1] + ("kappa", "slot_s")
SLOTS = (0.5, 1.0, 1.5, 2.0)  # delta of the random instances, s
KAPPAS = (0.5e-28, 1e-28, 2e-28)  # kappa of the random instances, J s^2


def on_instances(function, inst):
    """``function`` (``optimal_local_cpu`` or ``local_cpu_bounds``) on every instance of ``inst``, one
    call per scenario (kappa, slot_s) among them, reassembled in the instances' order."""
    flat = {k: v[:, 0] for k, v in inst.items()}
    out = None
    for kappa, slot in sorted(set(zip(flat["kappa"].tolist(), flat["slot_s"].tolist(), strict=True))):
        rows = (flat["kappa"] == kappa) & (flat["slot_s"] == slot)
        args = {k: v[rows] for k, v in flat.items() if k not in ("kappa", "slot_s")}
        result = function(**args, cfg=ScenarioConfig(kappa=kappa, slot_s=slot))
        parts = result if isinstance(result, dict) else {"value": result}
        if out is None:
            out = {k: np.zeros(rows.size, dtype=v.dtype) for k, v in parts.items()}
        for k, v in parts.items():
            out[k][rows] = v
    return out if isinstance(result, dict) else out["value"]


# ---------------------------------------------------------------- brute force


def _feasible(inst, f):
    """The two constraints at frequency f (any shape broadcasting with the (n, 1) instance fields)."""
    active_time = (1.0 - inst["xi1"]) * inst["slot_s"]
    d_loc = f * active_time / inst["cycles_per_bit"]
    data_ok = d_loc + inst["offloaded_bits"] <= inst["sensed_bits"]
    energy = inst["sensing_energy_j"] + inst["tx_energy_j"] + inst["kappa"] * f**3 * active_time
    return data_ok & (energy <= inst["energy_budget_j"])


def _best_on_grid(inst, low, high, points):
    """The grid point of [low, high] (per instance) with the largest feasible D_loc.

    Returns (best f, any grid point feasible, grid step). D_loc is evaluated and maximised over the
    feasible points; nothing assumes the feasible set is an interval.
    """
    grid = low[:, None] + (high - low)[:, None] * np.linspace(0.0, 1.0, points)
    ok = _feasible(inst, grid)
    d_loc = grid * (1.0 - inst["xi1"]) * inst["slot_s"] / inst["cycles_per_bit"]
    best = np.argmax(np.where(ok, d_loc, -np.inf), axis=1)
    return grid[np.arange(len(grid)), best], ok.any(axis=1), (high - low) / (points - 1)


def brute_force_local_cpu(inst, points=257, bisection_steps=60):
    """Maximise D_loc by search: a coarse grid over [0, f_max], a second grid over the cell right of
    the best point, then bisection on the feasibility boundary inside the remaining cell.

    Returns (f, f_coarse, any_feasible): the refined maximiser, the coarse-grid maximiser (its gap
    to the optimum is at most one coarse step) and whether any f is feasible; f = 0 where nothing is.
    """
    f_max = inst["f_max_hz"][:, 0]
    n = len(f_max)
    coarse, found, step = _best_on_grid(inst, np.zeros(n), f_max, points)
    fine, _, fine_step = _best_on_grid(inst, coarse, np.minimum(coarse + step, f_max), points)
    low, high = fine, np.minimum(fine + fine_step, f_max)
    column = {k: v[:, 0] for k, v in inst.items()}
    high_ok = _feasible(column, high)
    for _ in range(bisection_steps):
        mid = 0.5 * (low + high)
        ok = _feasible(column, mid)
        low, high = np.where(ok, mid, low), np.where(ok, high, mid)
    refined = np.where(high_ok, np.minimum(fine + fine_step, f_max), low)
    refined = np.where(found, refined, 0.0)  # nothing feasible: 0 by convention
    return refined, np.where(found, coarse, 0.0), found


def random_instances(rng, n):
    """Instances in and around the paper's scenario (delta in :data:`SLOTS`, kappa in :data:`KAPPAS`,
    within a factor 2 of 1e-28, f_max in [0.2, 2] GHz). Of 20 000: ~10 500 feasible (f_max-, data- and
    energy-bound in roughly 2 : 1 : 1) and ~9 500 infeasible, by the data constraint (R large), the energy
    constraint (E^max small against the uplink energy) or both."""
    cfg = ScenarioConfig(slot_s=1.0)
    xi1 = rng.uniform(0.01, 0.99, n)
    xi2 = rng.uniform(0.01, 0.99, n)
    slot = rng.choice(SLOTS, n)
    sensing_rate = rng.uniform(5e6, 10e6, n)
    rate = rng.uniform(0.0, 20e6, n) * (rng.uniform(size=n) < 0.8)  # 20 % unscheduled users: D^t = 0
    d_s = sensed_bits(xi1, sensing_rate, cfg) * slot
    d_t = offloaded_bits(xi1, xi2, rate, cfg) * slot
    inst = {
        "sensed_bits": d_s,
        "offloaded_bits": d_t,
        "sensing_energy_j": sensing_energy(d_s, cfg),
        "tx_energy_j": transmit_energy(xi1, xi2, cfg) * slot * (rate > 0),
        "xi1": xi1,
        "cycles_per_bit": rng.uniform(100.0, 500.0, n),
        "energy_budget_j": rng.uniform(0.0, 0.3, n),
        "f_max_hz": rng.uniform(0.2e9, 2e9, n),
        "kappa": rng.choice(KAPPAS, n),
        "slot_s": slot,
    }
    return {k: v[:, None] for k, v in inst.items()}


def boundary_instances():
    """Hand-made instances on the edges: f^1 = 0 exactly (D^t = D^s), f^2 = 0 exactly (dyadic
    energies that add up without rounding), both, and f^1 = f^max."""
    base = {
        "sensed_bits": 4e6,
        "offloaded_bits": 1e6,
        "sensing_energy_j": 0.03125,
        "tx_energy_j": 0.0625,
        "xi1": 0.5,
        "cycles_per_bit": 200.0,
        "energy_budget_j": 0.25,
        "f_max_hz": 1e9,
        "kappa": 1e-28,
        "slot_s": 1.0,
    }
    cases = [
        {"offloaded_bits": 4e6},  # f^1 = 0: only f = 0 is feasible
        {"energy_budget_j": 0.09375},  # f^2 = 0: E^s + E^t = E^max exactly
        {"offloaded_bits": 4e6, "energy_budget_j": 0.09375},
        {"offloaded_bits": 4e6 - 2.5e6},  # f^1 = 2.5e6 * 200 / 0.5 = 1e9 = f^max
        {"offloaded_bits": 4e6 + 1.0},  # data infeasible by one bit
        {"energy_budget_j": 0.09375 - 2.0**-20},  # energy infeasible by ~1 uJ
    ]
    rows = [{**base, **case} for case in cases]
    return {k: np.array([row[k] for row in rows], dtype=np.float64)[:, None] for k in INSTANCE_FIELDS}


def _theorem(inst):
    return on_instances(optimal_local_cpu, inst)


# ---------------------------------------------------------------- agreement on random instances


def test_theorem_agrees_with_brute_force_on_20000_random_instances():
    inst = random_instances(np.random.default_rng(2024), 20_000)
    f_star = _theorem(inst)
    f_brute, f_coarse, feasible = brute_force_local_cpu(inst)
    f_max = inst["f_max_hz"][:, 0]
    bounds = on_instances(local_cpu_bounds, inst)

    # the instance mix covers every regime
    infeasible_data = inst["offloaded_bits"][:, 0] > inst["sensed_bits"][:, 0]
    infeasible_energy = (inst["sensing_energy_j"] + inst["tx_energy_j"] > inst["energy_budget_j"])[:, 0]
    for regime in (0, 1, 2):
        assert np.sum(bounds["active"] == regime) > 1000, BOUND_NAMES[regime]
    assert infeasible_data.sum() > 500 and infeasible_energy.sum() > 500
    assert np.sum(infeasible_data & ~infeasible_energy) > 300
    assert np.sum(infeasible_energy & ~infeasible_data) > 300

    # infeasible instances: no grid point is feasible, the theorem returns exactly 0, active = -1
    infeasible = infeasible_data | infeasible_energy
    assert np.sum(~infeasible) >= 10_000
    np.testing.assert_array_equal(feasible, ~infeasible)
    assert np.all(f_star[infeasible] == 0.0)
    assert np.all(bounds["active"][infeasible] == -1)
    assert np.all((bounds["f_data"] < 0)[infeasible_data])
    assert np.all((bounds["f_energy"] < 0)[infeasible_energy])

    # feasible instances: the coarse grid is below the theorem by at most one grid step (f_max / 256)
    ok = ~infeasible
    coarse_step = f_max / 256
    gap_coarse = (f_star - f_coarse)[ok]
    assert np.all(gap_coarse >= -1e-12 * f_max[ok])
    assert np.all(gap_coarse <= coarse_step[ok] * (1 + 1e-12))
    # ... and after refinement (step f_max / 65536, then 60 bisections) they agree to 1e-10 f_max
    np.testing.assert_array_less(np.abs(f_star - f_brute)[ok], 1e-10 * f_max[ok])
    # the same in the objective: relative gap of D_loc
    d_star = (
        local_bits(f_star, inst["xi1"][:, 0], inst["cycles_per_bit"][:, 0], ScenarioConfig())
        * inst["slot_s"][:, 0]
    )
    d_brute = (
        local_bits(f_brute, inst["xi1"][:, 0], inst["cycles_per_bit"][:, 0], ScenarioConfig())
        * inst["slot_s"][:, 0]
    )
    positive = ok & (d_star > 0)
    assert np.max(np.abs(d_star - d_brute)[positive] / d_star[positive]) < 1e-8

    # the theorem's value is itself feasible (to rounding) and in [0, f_max]
    assert np.all((f_star >= 0) & (f_star <= f_max))
    column = {k: v[:, 0] for k, v in inst.items()}
    slack = {
        **column,
        "sensed_bits": column["sensed_bits"] * (1 + 1e-12) + 1e-6,
        "energy_budget_j": column["energy_budget_j"] + 1e-15,
    }
    assert np.all(_feasible(slack, f_star)[ok])


def test_theorem_on_boundary_instances():
    inst = boundary_instances()
    f_star = _theorem(inst)
    f_brute, _, feasible = brute_force_local_cpu(inst)
    np.testing.assert_array_equal(feasible, [True, True, True, True, False, False])
    np.testing.assert_allclose(f_star, [0.0, 0.0, 0.0, 1e9, 0.0, 0.0], atol=0)
    # On the energy boundary (E^s + E^t = E^max) float64 cannot see the local energy of a few kHz:
    # kappa f^3 (1 - xi1) delta stays below one ulp of E^max up to f = cbrt(ulp / (kappa (1 - xi1) delta))
    # = 6.5 kHz, so the brute force finds "feasible" points up to there. That is its resolution.
    energy_resolution_hz = math.cbrt(np.spacing(0.09375) / (1e-28 * 0.5 * 1.0))
    assert 5e3 < f_brute[1] <= energy_resolution_hz
    np.testing.assert_allclose(f_brute, f_star, atol=energy_resolution_hz)
    np.testing.assert_allclose(np.delete(f_brute, 1), np.delete(f_star, 1), atol=1e-10 * 1e9)
    bounds = on_instances(local_cpu_bounds, inst)
    np.testing.assert_array_equal(bounds["active"], [-1, -1, -1, 0, -1, -1])  # f^max wins the tie (index 0)
    assert bounds["f_data"][3] == bounds["f_max"][3] == 1e9


# ---------------------------------------------------------------- hand values


BASE = {
    "sensed_bits": 4e6,
    "offloaded_bits": 1e6,
    "sensing_energy_j": 0.04,
    "tx_energy_j": 0.05,
    "xi1": 0.5,
    "cycles_per_bit": 200.0,
    "energy_budget_j": 0.25,
    "f_max_hz": 1e9,
    "cfg": ScenarioConfig(),
}


@pytest.mark.parametrize(
    "changes, f_expected, active",
    [
        # f^1 = 3e6 * 200 / 0.5 = 1.2e9, f^2 = cbrt(0.16 / 5e-29) = cbrt(3.2e27) = 1.474e9: f^max binds
        ({}, 1e9, 0),
        # D^t = 3 Mbit: f^1 = 1e6 * 200 / 0.5 = 4e8
        ({"offloaded_bits": 3e6}, 4e8, 1),
        # E^max = 0.1 J: f^2 = cbrt(0.01 / 5e-29) = cbrt(2e26) = 5.848e8
        ({"energy_budget_j": 0.1}, math.cbrt(2e26), 2),
        # data infeasible: f^1 = -1e6 * 200 / 0.5 = -4e8 < 0 -> 0
        ({"offloaded_bits": 5e6}, 0.0, -1),
        # energy infeasible: E^max = 0.05 < 0.09; f^2 = -cbrt(0.04 / 5e-29) = -cbrt(8e26) -> 0
        ({"energy_budget_j": 0.05}, 0.0, -1),
    ],
)
def test_hand_values(changes, f_expected, active):
    args = {**BASE, **changes}
    assert optimal_local_cpu(**args) == pytest.approx(f_expected, rel=1e-12, abs=0.0)
    bounds = local_cpu_bounds(**args)
    assert bounds["active"] == active
    assert bounds["f_opt"] == pytest.approx(f_expected, rel=1e-12, abs=0.0)
    assert bounds["f_max"] == 1e9


def test_bounds_hand_values_and_real_cube_root():
    bounds = local_cpu_bounds(**BASE)
    assert bounds["f_data"] == pytest.approx(1.2e9, rel=1e-14)
    assert bounds["f_energy"] == pytest.approx(math.cbrt(3.2e27), rel=1e-14)
    negative = local_cpu_bounds(**{**BASE, "energy_budget_j": 0.05})
    assert negative["f_energy"] == pytest.approx(-math.cbrt(8e26), rel=1e-14)  # real, not NaN
    assert negative["f_data"] == pytest.approx(1.2e9, rel=1e-14)


def test_positional_keyword_and_broadcasting():
    positional = optimal_local_cpu(*(BASE[k] for k in FIELDS))
    assert positional == optimal_local_cpu(**BASE)
    rng = np.random.default_rng(1)
    args = {
        **BASE,
        "offloaded_bits": rng.uniform(0, 5e6, (4, 20)),
        "energy_budget_j": rng.uniform(0, 0.3, (4, 1)),
        "xi1": np.full((20,), 0.5),
    }
    f = optimal_local_cpu(**args)
    assert f.shape == (4, 20) and f.dtype == np.float64
    bounds = local_cpu_bounds(**args)
    for name in BOUND_NAMES + ("f_opt", "active"):
        assert bounds[name].shape == (4, 20)
    assert bounds["active"].dtype == np.int64
    np.testing.assert_array_equal(bounds["f_opt"], f)
    # f* equals the bound that "active" names, and 0 where active is -1
    stacked = np.stack([bounds[name] for name in BOUND_NAMES])
    chosen = np.take_along_axis(stacked, np.maximum(bounds["active"], 0)[None], 0)[0]
    np.testing.assert_array_equal(np.where(bounds["active"] >= 0, chosen, 0.0), f)


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"xi1": 1.0}, "xi1"),
        ({"xi1": 0.0}, "xi1"),
        ({"xi1": np.array([0.5, np.nan])}, "xi1"),
        ({"cfg": 1e-28}, "cfg"),
        ({"cfg": None}, "cfg"),
    ],
)
def test_bad_arguments_raise(changes, field):
    with pytest.raises(ValueError, match=field):
        optimal_local_cpu(**{**BASE, **changes})
    with pytest.raises(ValueError, match=field):
        local_cpu_bounds(**{**BASE, **changes})


# ---------------------------------------------------------------- properties and the physics chain


@settings(max_examples=80, deadline=None)
@given(
    xi1=st.floats(0.01, 0.99),
    xi2=st.floats(0.01, 0.99),
    rate=st.floats(0.0, 3e7),
    budget=st.floats(0.0, 0.3),
    cycles=st.floats(100.0, 500.0),
    sensing_rate=st.floats(5e6, 1e7),
    f_max=st.floats(1e8, 2e9),
)
def test_optimal_and_feasible_property(xi1, xi2, rate, budget, cycles, sensing_rate, f_max):
    """f* is feasible and optimal: f* = f_max, or the data or the energy constraint is tight at f*
    (D_loc is increasing in f, so a slack constraint would allow a larger f)."""
    cfg = ScenarioConfig()
    d_s = sensed_bits(xi1, sensing_rate, cfg)
    inst = {
        "sensed_bits": d_s,
        "offloaded_bits": offloaded_bits(xi1, xi2, rate, cfg),
        "sensing_energy_j": sensing_energy(d_s, cfg),
        "tx_energy_j": transmit_energy(xi1, xi2, cfg),
        "xi1": xi1,
        "cycles_per_bit": cycles,
        "energy_budget_j": budget,
        "f_max_hz": f_max,
        "kappa": cfg.kappa,
        "slot_s": cfg.slot_s,
    }
    f_star = float(optimal_local_cpu(**{k: inst[k] for k in FIELDS[:-1]}, cfg=cfg))
    assert 0.0 <= f_star <= f_max
    column = {k: np.float64(v) for k, v in inst.items()}
    feasible_at_zero = bool(_feasible(column, 0.0))
    if not feasible_at_zero:
        assert f_star == 0.0
        return
    slack = {
        **column,
        "sensed_bits": column["sensed_bits"] * (1 + 1e-12) + 1e-6,
        "energy_budget_j": column["energy_budget_j"] + 1e-15,
    }
    assert _feasible(slack, f_star)
    active_time = (1.0 - xi1) * cfg.slot_s
    data_slack = inst["sensed_bits"] - inst["offloaded_bits"] - f_star * active_time / cycles
    local_energy = cfg.kappa * f_star**3 * active_time
    energy_slack = budget - inst["sensing_energy_j"] - inst["tx_energy_j"] - local_energy
    at_f_max = f_star == f_max
    data_tight = abs(data_slack) <= 1e-12 * inst["sensed_bits"] + 1e-6
    energy_tight = abs(energy_slack) <= 1e-15
    assert at_f_max or data_tight or energy_tight


def test_physics_chain_spends_at_most_the_budget():
    """Numerics (book: Modelling decisions, 'Numerics'): with f* from float64 physics,
    E_k = E^s + E^t + E_loc(f*) stays within 1 nJ of
    E^max for every user that can meet its budget (float32 here overspent by ~1e-9 J)."""
    cfg = ScenarioConfig()
    rng = np.random.default_rng(9)
    shape = (256, 20)
    xi1, xi2 = rng.uniform(0.01, 0.99, (2,) + shape)
    d_s = sensed_bits(xi1, rng.uniform(5e6, 10e6, shape), cfg)
    d_t = offloaded_bits(xi1, xi2, rng.uniform(0, 20e6, shape), cfg)
    e_s, e_t = sensing_energy(d_s, cfg), transmit_energy(xi1, xi2, cfg)
    budget = rng.uniform(0.05, 0.25, shape)
    cycles = rng.uniform(100, 500, shape)
    f_star = optimal_local_cpu(d_s, d_t, e_s, e_t, xi1, cycles, budget, cfg.user_cpu_hz, cfg)
    total = e_s + e_t + local_cpu_energy(f_star, xi1, cfg)
    can_meet = e_s + e_t <= budget
    assert np.all(total[can_meet] <= budget[can_meet] + cfg.energy_tolerance_j)
    assert np.all((local_bits(f_star, xi1, cycles, cfg) + d_t <= d_s * (1 + 1e-12))[d_t <= d_s])
