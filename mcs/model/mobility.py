"""Mobility: Gauss-Markov users with reflecting walls, and UAV kinematics
(book: Modelling decisions, 'Clamps at the limits of the flight space').

Every function broadcasts over leading batch dimensions (environments, users or UAVs) and works in
float64 SI units: positions in m, speeds in m/s, directions in rad, accelerations in m/s^2.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

from mcs.model.config import ScenarioConfig

_TWO_PI = 2.0 * math.pi


def gauss_markov_step(
    position, speed, direction, mean_direction, rng: np.random.Generator, cfg: ScenarioConfig
):
    """One slot of Gauss-Markov user mobility with reflection at the area's walls (paper eq. 1-2).

    Equations (delta = ``cfg.slot_s`` in s)::

        v[n]     = c1 v[n-1] + (1 - c1) v_bar + sqrt(1 - c1^2) Psi',   Psi' ~ N(0, sigma_v^2), m/s
        alpha[n] = c2 alpha[n-1] + (1 - c2) alpha_bar_k + sqrt(1 - c2^2) Psi,  Psi ~ N(0, sigma_a^2), rad
        x[n]     = x[n-1] + v[n-1] cos(alpha[n-1]) delta,   y[n] = y[n-1] + v[n-1] sin(alpha[n-1]) delta

    The old speed and direction move the user; the speed is clipped at >= 0. A user that
    leaves ``[0, X_max] x [0, Y_max]`` is reflected back inside (folded, so even a step longer than
    the area lands inside); an odd number of crossings of an x-wall maps alpha -> pi - alpha, of a
    y-wall alpha -> -alpha, and the user's mean direction alpha_bar_k is reflected the same way.
    Both angles are then shifted by the same multiple of 2 pi so that the mean direction lies in
    [-pi, pi); the AR(1) recursion only sees their difference, so this changes no trajectory.

    Args:
        position: (..., 2) user positions in m.
        speed: (...) speeds v[n-1] in m/s.
        direction: (...) directions alpha[n-1] in rad.
        mean_direction: (...) each user's mean direction alpha_bar_k in rad.
        rng: numpy Generator; one ``standard_normal((2,) + speed.shape)`` draw per call,
            row 0 for the speed noise and row 1 for the direction noise.
        cfg: the scenario (c1, c2, v_bar, sigma_v, sigma_a, delta, X_max, Y_max).

    Returns:
        ``(position, speed, direction, mean_direction)`` after the slot, new float64 arrays.
    """
    position = np.asarray(position, dtype=np.float64)
    speed = np.asarray(speed, dtype=np.float64)
    direction = np.asarray(direction, dtype=np.float64)
    mean_direction = np.asarray(mean_direction, dtype=np.float64)
    if position.shape[-1:] != (2,):
        raise ValueError(f"position must have shape (..., 2), got {position.shape}")
    c1, c2 = cfg.gm_speed_memory, cfg.gm_direction_memory
    noise = rng.standard_normal((2,) + np.broadcast_shapes(speed.shape, direction.shape))
    # paper eq. (1)-(2), speed clipped at 0
    new_speed = (
        c1 * speed
        + (1.0 - c1) * cfg.gm_mean_speed_mps
        + (math.sqrt(1.0 - c1 * c1) * cfg.gm_speed_noise_mps) * noise[0]
    )
    np.maximum(new_speed, 0.0, out=new_speed)
    new_direction = (
        c2 * direction
        + (1.0 - c2) * mean_direction
        + (math.sqrt(1.0 - c2 * c2) * cfg.gm_direction_noise_rad) * noise[1]
    )
    # position update with the old speed and direction, then reflection at the walls
    step = speed * cfg.slot_s
    new_x, flip_x = _reflect(position[..., 0] + step * np.cos(direction), cfg.area_x_m)
    new_y, flip_y = _reflect(position[..., 1] + step * np.sin(direction), cfg.area_y_m)
    new_position = np.stack((new_x, new_y), axis=-1)
    # x-wall: alpha -> pi - alpha; y-wall: alpha -> -alpha (both: alpha -> alpha - pi, same angle as + pi)
    new_mean = np.broadcast_to(mean_direction, new_direction.shape).copy()
    for angle in (new_direction, new_mean):
        np.copyto(angle, math.pi - angle, where=flip_x)
        np.negative(angle, out=angle, where=flip_y)
    # keep the mean direction in [-pi, pi); shift the direction by the same amount
    shift = _TWO_PI * np.floor((new_mean + math.pi) / _TWO_PI)
    new_mean -= shift
    new_direction -= shift
    return new_position, new_speed, new_direction, new_mean


def _reflect(coordinate: np.ndarray, length: float):
    """Fold a coordinate back into [0, length] as a ball bouncing between the walls.

    A triangle wave of period 2 L: r = x mod 2L, x' = L - |L - r|. r > L means an odd number of
    wall crossings, i.e. a net reflection; landing exactly on a wall reflects nothing.
    Returns (folded coordinate, reflected mask).
    """
    period = 2.0 * length
    phase = coordinate - period * np.floor(coordinate / period)
    return length - np.abs(length - phase), phase > length


def gauss_markov_stationary_speed(cfg: ScenarioConfig) -> tuple[float, float]:
    """Mean and standard deviation (m/s) of the stationary law of the *unclipped* speed AR(1).

    With v[n] = c1 v[n-1] + (1 - c1) v_bar + sqrt(1 - c1^2) Psi', Psi' ~ N(0, sigma_v^2) and
    0 <= c1 < 1, the stationary mean m solves m = c1 m + (1 - c1) v_bar, so m = v_bar, and the
    variance s^2 = c1^2 s^2 + (1 - c1^2) sigma_v^2, so s = sigma_v: (v_bar, sigma_v) in m/s. At c1 = 1
    the speed never changes and every law is stationary; the same (v_bar, sigma_v), the limit
    c1 -> 1, is returned, so it can still seed the initial speeds. The simulated speed is clipped at
    0, which raises its mean a little (about +0.018 m/s for the default v_bar = 2, sigma_v = 1).
    """
    return float(cfg.gm_mean_speed_mps), float(cfg.gm_speed_noise_mps)


def _norm(vectors: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis."""
    return np.sqrt(np.einsum("...i,...i->...", vectors, vectors))


def _limit_norm(vectors: np.ndarray, limit: float) -> np.ndarray:
    """Rescale every vector (last axis) whose norm exceeds ``limit`` to norm ``limit``."""
    norm = _norm(vectors)
    scale = limit / np.maximum(norm, limit)  # 1 where norm <= limit
    return vectors * scale[..., None]


def uav_kinematics_step(position, velocity, accel_action, cfg: ScenarioConfig):
    """One slot of UAV motion under a commanded acceleration (paper Sec. II-A).

    Equations (delta = ``cfg.slot_s`` in s)::

        a       = a_max * action, rescaled to norm a_max if longer                    m/s^2
        q[n+1]  = q[n] + v[n] delta + a delta^2 / 2                                   m
        v[n+1]  = v[n] + a delta, rescaled to norm v_max if longer                    m/s

    The altitude is clamped to [Z_min, Z_max] and v_z is set to 0 where it was clamped. The
    horizontal position is clamped to [0, X_max] x [0, Y_max]; the horizontal velocity is kept, so
    a UAV pushing against the wall keeps paying the out-of-area penalty until it turns back.

    Args:
        position: (..., 3) UAV positions q[n] in m.
        velocity: (..., 3) velocities v[n] in m/s.
        accel_action: (..., 3) raw actions, nominally in [-1, 1] (any norm is accepted).
        cfg: the scenario (a_max, v_max, Z_min, Z_max, X_max, Y_max, delta).

    Returns:
        ``(position, velocity, acceleration, out_of_area_m)``: the new q[n+1] (..., 3) and v[n+1]
        (..., 3), the applied acceleration a (..., 3) with ``|a| <= a_max``, and (...) the horizontal
        distance in m by which the unclamped position left the area (0 inside).
    """
    position = np.asarray(position, dtype=np.float64)
    velocity = np.asarray(velocity, dtype=np.float64)
    accel_action = np.asarray(accel_action, dtype=np.float64)
    for name, array in (("position", position), ("velocity", velocity), ("accel_action", accel_action)):
        if array.shape[-1:] != (3,):
            raise ValueError(f"{name} must have shape (..., 3), got {array.shape}")
    delta = cfg.slot_s
    acceleration = _limit_norm(cfg.max_accel_mps2 * accel_action, cfg.max_accel_mps2)
    new_position = position + velocity * delta + (0.5 * delta * delta) * acceleration
    new_velocity = _limit_norm(velocity + acceleration * delta, cfg.max_speed_mps)
    # altitude limits: clamp and stop the vertical motion there
    altitude = new_position[..., 2]
    clamped_z = (altitude < cfg.altitude_min_m) | (altitude > cfg.altitude_max_m)
    np.minimum(np.maximum(altitude, cfg.altitude_min_m, out=altitude), cfg.altitude_max_m, out=altitude)
    np.copyto(new_velocity[..., 2], 0.0, where=clamped_z)
    # horizontal area: clamp each coordinate and measure the excursion
    excursion_sq = 0.0
    for axis, length in ((0, cfg.area_x_m), (1, cfg.area_y_m)):
        coordinate = new_position[..., axis]
        excess = np.maximum(coordinate - length, 0.0) - np.maximum(-coordinate, 0.0)  # signed overshoot
        coordinate -= excess
        excursion_sq = excursion_sq + excess * excess
    out_of_area_m = np.sqrt(excursion_sq)
    return new_position, new_velocity, acceleration, out_of_area_m


def uav_reach_m(t_s, cfg: ScenarioConfig):
    """Distance (m) a UAV covers from rest in ``t_s`` seconds at full acceleration, capped at full
    speed: the farthest it can get (book: chapter 0, 'How far can anything move in one episode?')."""
    t_full = cfg.max_speed_mps / cfg.max_accel_mps2
    accelerating = 0.5 * cfg.max_accel_mps2 * np.minimum(t_s, t_full) ** 2
    cruising = cfg.max_speed_mps * np.maximum(np.asarray(t_s) - t_full, 0.0)
    return accelerating + cruising


def clipped_speed_stationary(
    cfg: ScenarioConfig, grid_step: float = 0.01, top: float = 10.0, iterations: int = 200
) -> tuple[float, float, float]:
    """Mean, standard deviation and P(v = 0) of the stationary law of the clipped speed chain
    ``v' = max(0, c1 v + (1 - c1) v_bar + sqrt(1 - c1^2) sigma N(0, 1))``, by iterating its transition
    kernel on a grid (book: chapter 1, 'The bias from clipping the speed at zero')."""
    c1, v_bar, sigma = cfg.gm_speed_memory, cfg.gm_mean_speed_mps, cfg.gm_speed_noise_mps
    grid = np.arange(0.0, top + grid_step / 2, grid_step)
    edges = np.concatenate([[-np.inf], grid[:-1] + grid_step / 2, [np.inf]])  # cell 0 holds all v <= 0
    centre = c1 * grid + (1 - c1) * v_bar
    transition = np.diff(stats.norm.cdf((edges[None, :] - centre[:, None]) / (np.sqrt(1 - c1**2) * sigma)))
    law = np.full(len(grid), 1.0 / len(grid))
    for _ in range(iterations):
        law = law @ transition
    mean = float(law @ grid)
    return mean, float(np.sqrt(law @ (grid - mean) ** 2)), float(law[0])
