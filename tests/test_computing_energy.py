"""Data per slot (mcs.model.computing) and energy and flight power (mcs.model.energy) against hand values."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mcs.model.computing import local_bits, offloaded_bits, sensed_bits, uav_computed_bits
from mcs.model.config import ScenarioConfig
from mcs.model.energy import (
    flight_power,
    flight_power_high_speed_limit,
    flight_power_paper,
    induced_power,
    local_cpu_energy,
    sensing_energy,
    transmit_energy,
    uav_cpu_energy,
)

CFG = ScenarioConfig()
HALF_SLOT = ScenarioConfig(slot_s=0.5)
# the constants of Zeng et al. (book: Modelling decisions, 'Constants taken from a source')
P0, PI, V0, U_TIP, D0, RHO, S, A, G = 79.86, 88.63, 3.6, 120.0, 0.6, 1.225, 0.05, 0.503, 20.0


# ---------------------------------------------------------------- data (bits)


def test_data_hand_values():
    # D^s = xi1 o delta = 0.4 * 8 Mbit/s * 1 s
    assert sensed_bits(0.4, 8e6, CFG) == pytest.approx(3.2e6, rel=1e-14)
    assert sensed_bits(0.4, 8e6, HALF_SLOT) == pytest.approx(1.6e6, rel=1e-14)
    # D^t = (1 - xi1) xi2 R delta = 0.6 * 0.5 * 10 Mbit/s
    assert offloaded_bits(0.4, 0.5, 10e6, CFG) == pytest.approx(3e6, rel=1e-14)
    # D_loc = f (1 - xi1) delta / C = 1 GHz * 0.6 / 300
    assert local_bits(1e9, 0.4, 300.0, CFG) == pytest.approx(2e6, rel=1e-14)
    # D^comp = f_{k,u} (1 - xi1)(1 - xi2) delta / C_u = 2 GHz * 0.6 * 0.5 / 200
    assert uav_computed_bits(2e9, 0.4, 0.5, 200.0, CFG) == pytest.approx(3e6, rel=1e-14)
    assert uav_computed_bits(2e9, 0.4, 0.5, 200.0, HALF_SLOT) == pytest.approx(1.5e6, rel=1e-14)
    assert offloaded_bits(0.4, 0.5, 0.0, CFG) == 0.0  # no rate, nothing offloaded


def test_slot_partition_adds_up():
    """Sensing, uplink and UAV-computing phases fill the slot: xi1 + (1-xi1) xi2 + (1-xi1)(1-xi2) = 1.

    With unit rates and CPU (o = R = 1 bit/s, f = C = 1) the three data amounts are the phase lengths.
    """
    rng = np.random.default_rng(0)
    xi1, xi2 = rng.uniform(0.01, 0.99, (2, 1000))
    total = (
        sensed_bits(xi1, 1.0, CFG)
        + offloaded_bits(xi1, xi2, 1.0, CFG)
        + uav_computed_bits(1.0, xi1, xi2, 1.0, CFG)
    )
    np.testing.assert_allclose(total, 1.0, rtol=1e-14)
    np.testing.assert_allclose(local_bits(1.0, xi1, 1.0, CFG), 1.0 - xi1, rtol=1e-14)


def test_data_broadcasting_and_dtype():
    xi1 = np.full((4, 20), 0.3)
    xi2 = np.full((4, 20, 1), 0.6)
    rate = np.full((4, 20, 5), 1e6)
    out = offloaded_bits(xi1[..., None], xi2, rate, CFG)
    assert out.shape == (4, 20, 5) and out.dtype == np.float64
    np.testing.assert_allclose(out, 0.7 * 0.6 * 1e6)
    assert local_bits(np.float32(1e9), np.float32(0.5), 100, CFG).dtype == np.float64


@pytest.mark.parametrize("bad", [0.0, 1.0, -0.1, 1.5, math.nan, math.inf])
def test_time_fractions_outside_open_unit_interval_raise(bad):
    for call in (
        lambda: sensed_bits(np.array([0.5, bad]), 1e6, CFG),
        lambda: local_bits(1e9, np.array([bad]), 100.0, CFG),
        lambda: transmit_energy(bad, 0.5, CFG),
        lambda: local_cpu_energy(1e9, bad, CFG),
    ):
        with pytest.raises(ValueError, match=r"xi1.*\(0, 1\).*" + repr(bad)):
            call()
    for call in (
        lambda: offloaded_bits(0.5, np.array([[0.5, bad]]), 1e6, CFG),
        lambda: uav_computed_bits(1e9, 0.5, bad, 100.0, CFG),
        lambda: transmit_energy(0.5, bad, CFG),
        lambda: uav_cpu_energy(1e9, 0.5, bad, CFG),
    ):
        with pytest.raises(ValueError, match="xi2"):
            call()


# ---------------------------------------------------------------- user and UAV energy (J)


def test_energy_hand_values():
    # E^s = e_k D^s = 1e-8 J/bit * 3.2 Mbit
    assert sensing_energy(3.2e6, CFG) == pytest.approx(0.032, rel=1e-14)
    # E^t = p (1 - xi1) xi2 delta = 0.2 W * 0.6 * 0.5 * 1 s
    assert transmit_energy(0.4, 0.5, CFG) == pytest.approx(0.06, rel=1e-14)
    assert transmit_energy(0.4, 0.5, HALF_SLOT) == pytest.approx(0.03, rel=1e-14)
    # E_loc = kappa f^3 (1 - xi1) delta = 1e-28 * 1e27 * 0.6
    assert local_cpu_energy(1e9, 0.4, CFG) == pytest.approx(0.06, rel=1e-14)
    # E^comp = kappa f^3 (1 - xi1)(1 - xi2) delta = 1e-28 * 8e27 * 0.6 * 0.5
    assert uav_cpu_energy(2e9, 0.4, 0.5, CFG) == pytest.approx(0.24, rel=1e-14)
    # the UAV's whole CPU for one user for the whole slot: 1e-28 * (8e9)^3 = 51.2 J
    assert uav_cpu_energy(8e9, 1e-12, 1e-12, CFG) == pytest.approx(51.2, rel=1e-9)


def test_energy_consistent_with_data():
    """Energy per locally computed bit is kappa f^2 C: the cubic CPU law."""
    f = np.linspace(1e8, 1e9, 10)
    per_bit = local_cpu_energy(f, 0.3, CFG) / local_bits(f, 0.3, 250.0, CFG)
    np.testing.assert_allclose(per_bit, 1e-28 * f**2 * 250.0, rtol=1e-13)


# ---------------------------------------------------------------- flight power (W)


def _zeng_by_hand(v_h, v_z):
    """The flight power written out term by term, printed (cancelling) form of the induced term."""
    profile = P0 * (1 + 3 * v_h**2 / U_TIP**2)
    induced = PI * math.sqrt(math.sqrt(1 + v_h**4 / (4 * V0**4)) - v_h**2 / (2 * V0**2))
    parasite = 0.5 * D0 * RHO * S * A * v_h**3
    return profile + induced + parasite + G * max(v_z, 0.0)


def test_hover_power_is_p0_plus_pi():
    assert flight_power(np.zeros(3), CFG) == 168.49
    assert flight_power(np.zeros(3), CFG) == CFG.hover_power_w


def test_power_at_30_mps_by_hand():
    # profile 79.86 * (1 + 3 * 900 / 14400) = 94.834; x = 900 / (2 * 12.96) = 34.722,
    # induced 88.63 * (sqrt(1 + x^2) - x)^0.5 = 10.635; parasite 0.5*0.6*1.225*0.05*0.503*27000 = 249.55
    profile = 79.86 * 1.1875
    x = 900.0 / 25.92
    induced = 88.63 * math.sqrt(math.sqrt(1 + x * x) - x)
    parasite = 0.5 * 0.6 * 1.225 * 0.05 * 0.503 * 27000.0
    by_hand = profile + induced + parasite
    # P(30 m/s) is about 355 W (book: Modelling decisions, 'Chosen constants of the default scenario')
    assert by_hand == pytest.approx(355.02, abs=0.01)
    for v in ([30.0, 0.0, 0.0], [0.0, -30.0, 0.0], [18.0, 24.0, 0.0]):  # any horizontal direction
        assert flight_power(np.array(v), CFG) == pytest.approx(by_hand, rel=1e-12)


@pytest.mark.parametrize("v_h", [0.0, 1.0, 3.6, 7.5, 12.0, 20.0, 30.0])
def test_flight_power_matches_formula(v_h):
    assert flight_power(np.array([v_h, 0.0, 0.0]), CFG) == pytest.approx(_zeng_by_hand(v_h, 0.0), rel=1e-12)


def test_vertical_term_clipped_at_zero():
    hover = flight_power(np.zeros(3), CFG)
    assert flight_power(np.array([0.0, 0.0, 2.0]), CFG) == pytest.approx(hover + 20.0 * 2.0)  # climbing
    assert flight_power(np.array([0.0, 0.0, -5.0]), CFG) == hover  # descending adds nothing
    assert flight_power(np.array([30.0, 0.0, -5.0]), CFG) == flight_power(np.array([30.0, 0.0, 0.0]), CFG)
    assert flight_power(np.array([10.0, 0.0, 3.0]), CFG) == pytest.approx(_zeng_by_hand(10.0, 3.0), rel=1e-12)


def test_power_is_u_shaped_in_speed():
    """Forward flight at ~10 m/s costs less than hovering (the induced power falls faster)."""
    speeds = np.linspace(0.0, 30.0, 3001)
    power = flight_power(np.stack([speeds, np.zeros_like(speeds), np.zeros_like(speeds)], -1), CFG)
    best = speeds[np.argmin(power)]
    assert 9.0 < best < 11.0
    assert power.min() == pytest.approx(122.41, abs=0.01)
    assert np.all(np.diff(power[speeds > best + 0.1]) > 0)


@settings(max_examples=50, deadline=None)
@given(vx=st.floats(-40, 40), vy=st.floats(-40, 40), vz=st.floats(-10, 10))
def test_flight_power_random_velocities(vx, vy, vz):
    power = flight_power(np.array([vx, vy, vz]), CFG)
    assert power == pytest.approx(_zeng_by_hand(math.hypot(vx, vy), vz), rel=1e-9)
    assert power > 0.0


def test_flight_power_batched():
    rng = np.random.default_rng(0)
    v = rng.uniform(-20, 20, (6, 5, 3))
    power = flight_power(v, CFG)
    assert power.shape == (6, 5) and power.dtype == np.float64
    expected = [[_zeng_by_hand(math.hypot(*v[i, j, :2]), v[i, j, 2]) for j in range(5)] for i in range(6)]
    np.testing.assert_allclose(power, expected, rtol=1e-12)
    with pytest.raises(ValueError, match="velocity"):
        flight_power(np.zeros((5, 2)), CFG)


def test_paper_formula_infinite_at_hover_and_its_values():
    assert flight_power_paper(np.zeros(3), CFG) == math.inf
    assert flight_power_high_speed_limit(np.zeros(3), CFG) == math.inf
    # V = 10: profile 79.86 (1 + 300/14400), induced 88.63 * 3.6 / 100, parasite, and G v_z unclipped
    v_h = 10.0
    profile = P0 * (1 + 3 * v_h**2 / U_TIP**2)
    parasite = 0.5 * D0 * RHO * S * A * v_h**3
    paper = flight_power_paper(np.array([v_h, 0.0, -5.0]), CFG)
    assert paper == pytest.approx(profile + PI * V0 / v_h**2 + parasite - G * 5.0, rel=1e-12)
    limit = flight_power_high_speed_limit(np.array([0.0, v_h, -5.0]), CFG)
    assert limit == pytest.approx(profile + PI * V0 / v_h + parasite, rel=1e-12)


def test_high_speed_limit_agrees_with_exact():
    speeds = np.array([5.0, 10.0, 30.0, 100.0, 1000.0])
    exact_induced = induced_power(speeds, CFG)
    limit_induced = PI * V0 / speeds
    ratio = exact_induced / limit_induced
    assert np.all(np.diff(ratio) > 0) and np.all(ratio < 1.0)  # approaches 1 from below
    # sqrt(sqrt(1+x^2) - x) = (2x)^(-1/2) (1 - 1/(8 x^2) + ...) with x = V^2 / (2 v0^2)
    x = speeds**2 / (2 * V0**2)
    np.testing.assert_allclose(1.0 - ratio[2:], 1.0 / (8 * x[2:] ** 2), rtol=1e-2)
    assert ratio[-1] == pytest.approx(1.0, abs=1e-10)
    velocity = np.stack([speeds, np.zeros(5), np.zeros(5)], -1)
    exact = flight_power(velocity, CFG)
    gap = (flight_power_high_speed_limit(velocity, CFG) - exact) / exact
    assert gap[2] < 1e-5 and gap[-1] < 1e-12
    # the printed paper term is another order: P_i v0 / V^2 = (P_i v0 / V) / V
    paper_induced = flight_power_paper(velocity, CFG) - (flight_power(velocity, CFG) - exact_induced)
    np.testing.assert_allclose(paper_induced, limit_induced / speeds, rtol=1e-6, atol=1e-8)  # 9 MW at 1 km/s


def test_induced_power_stable_form():
    assert induced_power(0.0, CFG) == PI
    # at 30 m/s the printed form and the stable form agree; at 1e4 m/s the printed one has cancelled
    x = 900.0 / (2 * V0**2)
    assert induced_power(30.0, CFG) == pytest.approx(PI * math.sqrt(math.sqrt(1 + x * x) - x), rel=1e-11)
    assert induced_power(1e4, CFG) == pytest.approx(PI * V0 / 1e4, rel=1e-12)
