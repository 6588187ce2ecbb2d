"""Distances, large-scale gain, Rician fading and the uplink rate (mcs.model.channel)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from mcs.model.channel import large_scale_gain, link_distance, rician_power_gain, uplink_rate
from mcs.model.config import ScenarioConfig

CFG = ScenarioConfig()
P_W = 0.2  # p_k
BETA0 = 1e-3  # -30 dB
N0_W_PER_HZ = 10 ** (-127 / 10) * 1e-3  # -127 dBm/Hz


def test_link_distance_hand_value():
    d = link_distance(np.array([[0.0, 0.0], [3.0, 4.0]]), np.array([[3.0, 4.0, 12.0]]))
    np.testing.assert_allclose(d, [[13.0], [12.0]])  # 3-4-12 -> 13; straight below -> altitude


def test_link_distance_batched_against_loops():
    rng = np.random.default_rng(0)
    users = rng.uniform(0, 1000, (3, 6, 2))
    uavs = np.concatenate([rng.uniform(0, 1000, (3, 4, 2)), rng.uniform(100, 300, (3, 4, 1))], -1)
    d = link_distance(users, uavs)
    assert d.shape == (3, 6, 4) and d.dtype == np.float64
    for e in range(3):
        for k in range(6):
            for u in range(4):
                expected = np.linalg.norm(np.append(users[e, k], 0.0) - uavs[e, u])
                assert d[e, k, u] == pytest.approx(expected, rel=1e-14)
    with pytest.raises(ValueError, match="user_xy"):
        link_distance(np.zeros((6, 3)), uavs[0])


def test_large_scale_gain():
    assert large_scale_gain(100.0, CFG) == pytest.approx(BETA0 / 1e4, rel=1e-12)
    np.testing.assert_allclose(large_scale_gain(np.array([1.0, 10.0, 1000.0]), CFG), [1e-3, 1e-5, 1e-9])


@pytest.mark.parametrize("distance_m, spec_mbps", [(100.0, 13.0), (200.0, 8.7), (400.0, 4.5), (800.0, 1.8)])
def test_rate_at_known_distance(distance_m, spec_mbps):
    """The sizing of the book's scenario: 2.5 MHz per user, |g_hat|^2 = 1 (the mean fading gain)."""
    bandwidth = 2.5e6
    gain = large_scale_gain(distance_m, CFG) * 1.0
    rate = uplink_rate(bandwidth, gain, CFG)
    snr = P_W * BETA0 / (distance_m**2 * N0_W_PER_HZ * bandwidth)  # 40.1 at 100 m
    assert rate == pytest.approx(bandwidth * math.log2(1.0 + snr), rel=1e-12)
    assert rate / 1e6 == pytest.approx(spec_mbps, abs=0.5 if distance_m == 100.0 else 0.05)


def test_rate_hand_value_100m():
    # SNR = 0.2 * 1e-3 / (1e4 * 10^-15.7 * 2.5e6) = 40.09; 2.5e6 * log2(41.09) = 13.39 Mbit/s
    assert uplink_rate(2.5e6, 1e-7, CFG) == pytest.approx(13.39e6, rel=1e-3)


def test_rate_zero_bandwidth_and_errors():
    rate = uplink_rate(np.array([0.0, 1.0, 1e6]), np.array([1e-7, 1e-7, 1e-7]), CFG)
    assert rate[0] == 0.0
    assert 0.0 < rate[1] < 1e3  # B log2(1 + c/B) -> 0 as B -> 0: continuous at 0
    assert rate.dtype == np.float64
    with pytest.raises(ValueError, match=r"bandwidth_hz.*-1\.0"):
        uplink_rate(np.array([1e6, -1.0]), 1e-7, CFG)
    with pytest.raises(ValueError, match="bandwidth_hz"):
        uplink_rate(np.array([np.nan]), 1e-7, CFG)


def test_rate_broadcasts_and_matches_shannon():
    rng = np.random.default_rng(1)
    bandwidth = rng.uniform(0, 10e6, (4, 20, 1))
    gain = rng.uniform(1e-9, 1e-6, (4, 1, 5))
    rate = uplink_rate(bandwidth, gain, CFG)
    assert rate.shape == (4, 20, 5)
    expected = bandwidth * np.log2(1 + P_W * gain / (N0_W_PER_HZ * bandwidth))
    np.testing.assert_allclose(rate, expected, rtol=1e-12)


@settings(max_examples=60, deadline=None)
@given(bandwidth=st.floats(1.0, 1e8), gain=st.floats(1e-14, 1e-3), factor=st.floats(1.001, 100.0))
def test_rate_increases_with_bandwidth_and_gain(bandwidth, gain, factor):
    rate = uplink_rate(bandwidth, gain, CFG)
    assert rate > 0.0
    assert uplink_rate(bandwidth * factor, gain, CFG) > rate
    assert uplink_rate(bandwidth, gain * factor, CFG) > rate
    # and never beats the wideband limit p |g|^2 / (N0 ln 2)
    assert rate <= P_W * gain / (N0_W_PER_HZ * math.log(2)) * (1 + 1e-12)


def _moment_k_factor(power):
    """Moment estimator of the Rician K: gamma = Var P / (E P)^2 = (2K+1)/(K+1)^2, K = s / (1 - s),
    s = sqrt(1 - gamma)."""
    gamma = power.var() / power.mean() ** 2
    s = math.sqrt(1.0 - gamma)
    return s / (1.0 - s)


@pytest.mark.parametrize("k_db", [10.0, 0.0, 5.0])
def test_rician_mean_one_and_k_factor(k_db):
    cfg = ScenarioConfig(rician_k_db=k_db)
    power = rician_power_gain(np.random.default_rng(7), (1000, 1000), cfg)
    assert power.shape == (1000, 1000) and power.dtype == np.float64
    assert np.all(power >= 0.0)
    assert power.mean() == pytest.approx(1.0, abs=2e-3)  # E|g_hat|^2 = 1; std/sqrt(n) ~ 4e-4
    k_true = 10 ** (k_db / 10)
    assert _moment_k_factor(power) == pytest.approx(k_true, rel=0.03)


def test_rician_amplitude_follows_the_rice_law():
    """|g_hat| ~ Rice(b = sqrt(2 K), scale = sqrt(1 / (2 (K+1)))): a KS test on 20 000 samples."""
    k = CFG.rician_k
    amplitude = np.sqrt(rician_power_gain(np.random.default_rng(11), 20_000, CFG))
    law = stats.rice(math.sqrt(2 * k), scale=math.sqrt(0.5 / (k + 1)))
    assert stats.kstest(amplitude, law.cdf).pvalue > 1e-3


def test_rician_los_phase_does_not_change_the_law():
    power0 = rician_power_gain(np.random.default_rng(5), 400_000, CFG)
    phase = np.random.default_rng(6).uniform(-math.pi, math.pi, 400_000)
    power_phi = rician_power_gain(np.random.default_rng(5), 400_000, CFG, los_phase=phase)
    assert power_phi.mean() == pytest.approx(1.0, abs=3e-3)
    assert power_phi.var() == pytest.approx(power0.var(), rel=0.02)
    # a fixed phase pi flips the LoS sign; with the same draws: (-a + s n1)^2 + (s n2)^2
    flipped = rician_power_gain(np.random.default_rng(5), 10, CFG, los_phase=math.pi)
    noise = np.random.default_rng(5).standard_normal((2, 10))
    a, s = math.sqrt(10 / 11), math.sqrt(0.5 / 11)
    np.testing.assert_allclose(flipped, (-a + s * noise[0]) ** 2 + (s * noise[1]) ** 2, rtol=1e-12)
    plain = rician_power_gain(np.random.default_rng(5), 10, CFG)
    np.testing.assert_allclose(plain, (a + s * noise[0]) ** 2 + (s * noise[1]) ** 2, rtol=1e-12)


def test_rician_seeded_and_low_k_is_rayleigh():
    a = rician_power_gain(np.random.default_rng(3), (2, 3, 4), CFG)
    b = rician_power_gain(np.random.default_rng(3), (2, 3, 4), CFG)
    assert np.array_equal(a, b)
    # K -> 0: |g_hat|^2 ~ Exp(1), so P(|g_hat|^2 > 1) = e^-1
    power = rician_power_gain(np.random.default_rng(4), 200_000, ScenarioConfig(rician_k_db=-40.0))
    assert (power > 1.0).mean() == pytest.approx(math.exp(-1.0), abs=5e-3)
