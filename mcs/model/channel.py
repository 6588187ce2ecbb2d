"""The user -> UAV channel: distance, large-scale gain, Rician fading and the uplink rate
(book: chapter 2, 'The OFDMA uplink rate').

Every function broadcasts over leading batch dimensions and works in float64 SI units.
"""

from __future__ import annotations

import math

import numpy as np

from mcs.model.config import ScenarioConfig

_LN2 = math.log(2.0)


def link_distance(user_xy, uav_xyz):
    """3-D distance d_{k,u} = ||q_u - q_k|| in m between every user and every UAV (users at z = 0).

    d_{k,u} = sqrt((x_u - x_k)^2 + (y_u - y_k)^2 + z_u^2).

    Args:
        user_xy: (..., K, 2) user positions in m.
        uav_xyz: (..., U, 3) UAV positions in m.

    Returns:
        (..., K, U) distances in m.
    """
    user_xy = np.asarray(user_xy, dtype=np.float64)
    uav_xyz = np.asarray(uav_xyz, dtype=np.float64)
    if user_xy.shape[-1:] != (2,) or uav_xyz.shape[-1:] != (3,):
        raise ValueError(
            f"user_xy must be (..., K, 2) and uav_xyz (..., U, 3), got {user_xy.shape} and {uav_xyz.shape}"
        )
    dx = user_xy[..., :, None, 0] - uav_xyz[..., None, :, 0]
    dy = user_xy[..., :, None, 1] - uav_xyz[..., None, :, 1]
    dz = uav_xyz[..., None, :, 2]
    return np.sqrt(dx * dx + dy * dy + dz * dz)


def large_scale_gain(distance_m, cfg: ScenarioConfig):
    """Large-scale channel power gain G = beta0 / d^2 (dimensionless), d in m (paper eq. 3)."""
    distance_m = np.asarray(distance_m, dtype=np.float64)
    return cfg.gain_at_1m / (distance_m * distance_m)


def rician_power_gain(rng: np.random.Generator, shape, cfg: ScenarioConfig, los_phase=None):
    """Samples of the small-scale power gain ``|g_hat|^2`` (dimensionless, ``E|g_hat|^2 = 1``).

    g_hat = sqrt(K_a / (K_a + 1)) e^{j phi} + sqrt(1 / (K_a + 1)) g_tilde,  g_tilde ~ CN(0, 1),

    so ``|g_hat|^2 = (a cos phi + s n_1)^2 + (a sin phi + s n_2)^2`` with a = sqrt(K_a/(K_a+1)),
    s = sqrt(1/(2 (K_a+1))) and n_1, n_2 independent standard normals; ``E|g_hat|^2 = a^2 + 2 s^2 = 1``.

    Args:
        rng: numpy Generator; one ``standard_normal((2,) + shape)`` draw per call.
        shape: shape of the sample, e.g. (E, K, U).
        cfg: the scenario (``cfg.rician_k`` is K_a, linear).
        los_phase: phase phi of the LoS component in rad, broadcastable to ``shape``. ``None``
            uses phi = 0: CN(0, 1) is circularly symmetric, so the law of ``|g_hat|^2`` does not depend
            on phi, and a random phase would cost two more draws per link for the same distribution.

    Returns:
        float64 array of ``shape``.
    """
    shape = (int(shape),) if isinstance(shape, int | np.integer) else tuple(shape)
    k_factor = cfg.rician_k
    los = math.sqrt(k_factor / (k_factor + 1.0))
    scatter = math.sqrt(0.5 / (k_factor + 1.0))
    noise = rng.standard_normal((2,) + shape)
    if los_phase is None:
        real = los + scatter * noise[0]
        imag = scatter * noise[1]
    else:
        phase = np.asarray(los_phase, dtype=np.float64)
        real = los * np.cos(phase) + scatter * noise[0]
        imag = los * np.sin(phase) + scatter * noise[1]
    return real * real + imag * imag


def uplink_rate(bandwidth_hz, channel_power_gain, cfg: ScenarioConfig):
    """Uplink rate ``R = B log2(1 + p |g|^2 / (N0 B))`` in bit/s, and R = 0 where B = 0.

    Args:
        bandwidth_hz: B_{k,u} in Hz, >= 0.
        channel_power_gain: ``|g|^2 = G |g_hat|^2`` (dimensionless), broadcastable with ``bandwidth_hz``.
        cfg: the scenario (p = ``cfg.tx_power_w`` in W, N0 = ``cfg.noise_w_per_hz`` in W/Hz).

    Raises:
        ValueError: if any bandwidth is negative or NaN.
    """
    bandwidth_hz = np.asarray(bandwidth_hz, dtype=np.float64)
    channel_power_gain = np.asarray(channel_power_gain, dtype=np.float64)
    if not (bandwidth_hz >= 0.0).all():  # one pass; NaN fails the comparison too
        bad = bandwidth_hz[~(bandwidth_hz >= 0.0)].flat[0]
        raise ValueError(f"bandwidth_hz must be >= 0, got {bad!r}")
    has_band = bandwidth_hz > 0.0
    safe_band = np.where(has_band, bandwidth_hz, 1.0)
    snr = (cfg.tx_power_w / cfg.noise_w_per_hz) * channel_power_gain / safe_band
    # log1p keeps full precision at low SNR, where log2(1 + snr) would round snr away
    return np.where(has_band, (safe_band / _LN2) * np.log1p(snr), 0.0)


def rate_at(horizontal_m, altitude_m, bandwidth_hz, cfg: ScenarioConfig, fading=1.0):
    """Uplink rate (bit/s) of a user at a horizontal distance from a UAV at an altitude, with the
    small-scale power gain ``fading`` (1: its mean): ``uplink_rate`` at the 3-D distance
    (book: chapter 2, 'The OFDMA uplink rate')."""
    distance = np.sqrt(np.square(horizontal_m) + np.square(altitude_m))
    return uplink_rate(bandwidth_hz, large_scale_gain(distance, cfg) * fading, cfg)
