"""Gauss-Markov users with reflection and UAV kinematics (mcs.model.mobility;
book: Modelling decisions, 'Clamps at the limits of the flight space')."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mcs.model.config import ScenarioConfig
from mcs.model.mobility import gauss_markov_stationary_speed, gauss_markov_step, uav_kinematics_step

CFG = ScenarioConfig()
QUIET = ScenarioConfig(gm_speed_noise_mps=0.0, gm_direction_noise_rad=0.0)  # deterministic motion
PROPERTY = settings(max_examples=60, deadline=None)


def _floats(low, high):
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


# ---------------------------------------------------------------- Gauss-Markov users


def test_gauss_markov_step_matches_hand_computation():
    """One step from the centre of the area (no wall) against the paper's equations, same draws."""
    rng_shape = (3, 4)
    setup = np.random.default_rng(0)
    position = setup.uniform(400.0, 600.0, rng_shape + (2,))
    speed = setup.uniform(0.0, 4.0, rng_shape)
    direction = setup.uniform(-math.pi, math.pi, rng_shape)
    mean_direction = setup.uniform(-math.pi, math.pi, rng_shape)

    new_pos, new_speed, new_dir, new_mean = gauss_markov_step(
        position, speed, direction, mean_direction, np.random.default_rng(42), CFG
    )

    noise = np.random.default_rng(42).standard_normal((2,) + rng_shape)  # documented draw order
    c1 = c2 = 0.5
    hand_speed = np.maximum(c1 * speed + (1 - c1) * 2.0 + math.sqrt(1 - c1**2) * 1.0 * noise[0], 0.0)
    hand_dir = c2 * direction + (1 - c2) * mean_direction + math.sqrt(1 - c2**2) * 0.5 * noise[1]
    hand_x = position[..., 0] + speed * np.cos(direction) * 1.0  # the old speed and direction move
    hand_y = position[..., 1] + speed * np.sin(direction) * 1.0
    np.testing.assert_allclose(new_speed, hand_speed, rtol=0, atol=1e-12)
    np.testing.assert_allclose(new_pos[..., 0], hand_x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(new_pos[..., 1], hand_y, rtol=0, atol=1e-9)
    # the angles may be shifted by a common multiple of 2 pi (mean kept in [-pi, pi))
    np.testing.assert_allclose(new_dir - new_mean, hand_dir - mean_direction, atol=1e-12)
    np.testing.assert_allclose(np.cos(new_dir), np.cos(hand_dir), atol=1e-12)
    np.testing.assert_allclose(np.sin(new_dir), np.sin(hand_dir), atol=1e-12)
    np.testing.assert_allclose(np.cos(new_mean), np.cos(mean_direction), atol=1e-12)
    for array in (new_pos, new_speed, new_dir, new_mean):
        assert array.dtype == np.float64
    assert new_pos.shape == rng_shape + (2,) and new_speed.shape == rng_shape


def test_speed_is_clipped_at_zero():
    cfg = ScenarioConfig(gm_mean_speed_mps=0.0, gm_speed_noise_mps=5.0)
    rng = np.random.default_rng(3)
    speed = np.zeros(10_000)
    _, new_speed, _, _ = gauss_markov_step(
        np.full((10_000, 2), 500.0), speed, np.zeros(10_000), np.zeros(10_000), rng, cfg
    )
    assert new_speed.min() == 0.0
    assert 0.4 < (new_speed == 0.0).mean() < 0.6  # half of N(0, sigma) is negative


@pytest.mark.parametrize(
    "start, direction, end, new_direction",
    [
        # x-wall at X_max: moving east at 2 m/s from x = 999 lands at 1001 -> 999, alpha 0 -> pi
        ((999.0, 500.0), 0.0, (999.0, 500.0), math.pi),
        # x-wall at 0: moving west from x = 1 -> -1 -> 1, alpha pi -> 0
        ((1.0, 500.0), math.pi, (1.0, 500.0), 0.0),
        # y-wall at Y_max: north from y = 999.5 -> 1001.5 -> 998.5, alpha pi/2 -> -pi/2
        ((500.0, 999.5), math.pi / 2, (500.0, 998.5), -math.pi / 2),
        # y-wall at 0: south from y = 0.5 -> -1.5 -> 1.5, alpha -pi/2 -> pi/2
        ((500.0, 0.5), -math.pi / 2, (500.0, 1.5), math.pi / 2),
        # corner: north-east at 45 degrees, both walls: alpha -> alpha - pi
        ((999.0, 999.0), math.pi / 4, (1000.0 - (2 * math.sqrt(0.5) - 1.0),) * 2, -3 * math.pi / 4),
        # landing exactly on the wall is inside and reflects nothing
        ((998.0, 500.0), 0.0, (1000.0, 500.0), 0.0),
    ],
)
def test_reflection_hand_examples(start, direction, end, new_direction):
    """Zero noise, speed 2 m/s at its mean, direction equal to the mean direction."""
    pos, speed, alpha, mean = gauss_markov_step(
        np.array([start]),
        np.array([2.0]),
        np.array([direction]),
        np.array([direction]),
        np.random.default_rng(0),
        QUIET,
    )
    np.testing.assert_allclose(pos[0], end, atol=1e-9)
    assert speed[0] == pytest.approx(2.0)
    for angle in (alpha[0], mean[0]):  # the mean direction is reflected too
        assert math.cos(angle) == pytest.approx(math.cos(new_direction), abs=1e-12)
        assert math.sin(angle) == pytest.approx(math.sin(new_direction), abs=1e-12)


def test_reflection_turns_the_user_back():
    """A user walking straight into a wall (zero noise) bounces and stays inside for many slots."""
    pos = np.array([[990.0, 500.0]])
    speed, alpha, mean = np.array([2.0]), np.array([0.0]), np.array([0.0])
    xs = []
    for _ in range(40):
        pos, speed, alpha, mean = gauss_markov_step(pos, speed, alpha, mean, np.random.default_rng(0), QUIET)
        xs.append(pos[0, 0])
    xs = np.array(xs)
    assert xs.max() <= 1000.0
    # 5 slots east to exactly 1000 (no flip), the 6th to 1002 -> 998 (flip), then 34 slots west
    assert xs[4] == 1000.0 and xs[5] == pytest.approx(998.0)
    assert xs[-1] == pytest.approx(998.0 - 2.0 * 34)
    assert math.cos(alpha[0]) == pytest.approx(-1.0)


def test_multiple_folds_for_steps_longer_than_the_area():
    """Steps longer than the area fold back inside; the parity of the folds decides the flip."""
    cfg = ScenarioConfig(gm_speed_noise_mps=0.0, gm_direction_noise_rad=0.0)
    # 500 + 2300 = 2800: folds = 2 (even), offset 800 -> x = 800, direction unchanged
    pos, _, alpha, _ = gauss_markov_step(
        np.array([[500.0, 500.0]]),
        np.array([2300.0]),
        np.array([0.0]),
        np.array([0.0]),
        np.random.default_rng(0),
        cfg,
    )
    assert pos[0, 0] == pytest.approx(800.0) and math.cos(alpha[0]) == pytest.approx(1.0)
    # 500 + 1300 = 1800: folds = 1 (odd), offset 800 -> x = 200, direction reversed
    pos, _, alpha, _ = gauss_markov_step(
        np.array([[500.0, 500.0]]),
        np.array([1300.0]),
        np.array([0.0]),
        np.array([0.0]),
        np.random.default_rng(0),
        cfg,
    )
    assert pos[0, 0] == pytest.approx(200.0) and math.cos(alpha[0]) == pytest.approx(-1.0)


@PROPERTY
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 30),
    max_speed=_floats(0.0, 3000.0),
    angle_scale=_floats(0.0, 20.0),
)
def test_reflection_keeps_users_inside(seed, n, max_speed, angle_scale):
    gen = np.random.default_rng(seed)
    position = gen.uniform(0.0, 1.0, (n, 2)) * np.array([CFG.area_x_m, CFG.area_y_m])
    speed = gen.uniform(0.0, max_speed, n)
    direction = gen.uniform(-angle_scale, angle_scale, n)
    mean = gen.uniform(-angle_scale, angle_scale, n)
    new_pos, new_speed, new_dir, new_mean = gauss_markov_step(
        position, speed, direction, mean, np.random.default_rng(seed), CFG
    )
    assert np.all(new_pos >= 0.0) and np.all(new_pos[:, 0] <= CFG.area_x_m)
    assert np.all(new_pos[:, 1] <= CFG.area_y_m)
    assert np.all(new_speed >= 0.0)
    assert np.all(new_mean >= -math.pi - 1e-12) and np.all(new_mean < math.pi + 1e-12)
    # reflections only flip the sign of (alpha - alpha_bar): its magnitude follows the AR(1)
    noise = np.random.default_rng(seed).standard_normal((2, n))
    hand_gap = 0.5 * (direction - mean) + math.sqrt(0.75) * 0.5 * noise[1]
    np.testing.assert_allclose(np.abs(new_dir - new_mean), np.abs(hand_gap), atol=1e-9)
    # where no wall was hit the motion is the plain update
    moved = position + (speed * CFG.slot_s)[:, None] * np.stack((np.cos(direction), np.sin(direction)), -1)
    inside = np.all((moved >= 0.0) & (moved <= 1000.0), axis=1)
    np.testing.assert_allclose(new_pos[inside], moved[inside], atol=1e-9)


def test_stationary_speed_formula():
    assert gauss_markov_stationary_speed(CFG) == (2.0, 1.0)
    cfg = ScenarioConfig(gm_speed_memory=0.9, gm_mean_speed_mps=3.0, gm_speed_noise_mps=0.25)
    assert gauss_markov_stationary_speed(cfg) == (3.0, 0.25)
    # c1 = 1: constant speed, every law is stationary; the c1 -> 1 limit is returned (seeds the env)
    assert gauss_markov_stationary_speed(ScenarioConfig(gm_speed_memory=1.0)) == (2.0, 1.0)


def _simulate_speeds(cfg, users=4000, burn_in=20, slots=300, seed=1):
    rng = np.random.default_rng(seed)
    position = rng.uniform(0.0, 1000.0, (users, 2))
    speed = np.full(users, cfg.gm_mean_speed_mps)
    direction = rng.uniform(-math.pi, math.pi, users)
    mean = direction.copy()
    samples = []
    for slot in range(burn_in + slots):
        position, speed, direction, mean = gauss_markov_step(position, speed, direction, mean, rng, cfg)
        if slot >= burn_in:
            samples.append(speed)
    return np.array(samples)


def test_stationary_mean_speed_from_long_simulation():
    """Default scenario: the clipped speed's mean is v_bar plus a small positive bias.

    About 2 % of the unclipped N(2, 1) draws are negative; clipping them at 0 raises the mean by
    ~0.018 m/s (E[max(0, -X)] = 0.0085 for one step, compounded by the AR(1) memory) and lowers the
    std to ~0.97. 1.2 M samples with correlation 0.5 give a standard error of ~0.002 m/s.
    """
    mean, std = gauss_markov_stationary_speed(CFG)
    samples = _simulate_speeds(CFG)
    assert 0.0 < samples.mean() - mean < 0.03
    assert abs(samples.std() - std) < 0.05


def test_stationary_speed_without_clipping_is_exact():
    """Far from 0 (v_bar = 10 sigma) clipping never happens and the AR(1) law is matched tightly."""
    cfg = ScenarioConfig(gm_mean_speed_mps=10.0, gm_speed_noise_mps=1.0, gm_speed_memory=0.7)
    mean, std = gauss_markov_stationary_speed(cfg)
    samples = _simulate_speeds(cfg, seed=2)
    assert samples.mean() == pytest.approx(mean, abs=0.01)
    assert samples.std() == pytest.approx(std, abs=0.01)
    lag1 = np.corrcoef(samples[:-1].ravel(), samples[1:].ravel())[0, 1]
    assert lag1 == pytest.approx(0.7, abs=0.01)  # the memory c1 is the lag-1 autocorrelation


def test_gauss_markov_shape_error():
    with pytest.raises(ValueError, match="position"):
        gauss_markov_step(
            np.zeros((4, 3)), np.zeros(4), np.zeros(4), np.zeros(4), np.random.default_rng(0), CFG
        )


# ---------------------------------------------------------------- UAV kinematics


def test_uav_kinematics_hand_example_inside():
    pos, vel, acc, out = uav_kinematics_step(
        np.array([500.0, 500.0, 200.0]), np.array([10.0, 0.0, 1.0]), np.array([0.5, -1.0 / 3.0, 0.0]), CFG
    )
    np.testing.assert_allclose(acc, [1.5, -1.0, 0.0])  # a = a_max * action (norm 1.80 <= 3)
    np.testing.assert_allclose(pos, [500 + 10 + 0.75, 500 - 0.5, 201.0])  # q + v delta + a delta^2 / 2
    np.testing.assert_allclose(vel, [11.5, -1.0, 1.0])
    assert out == 0.0


def test_uav_kinematics_acceleration_rescaled():
    _, vel, acc, _ = uav_kinematics_step(
        np.array([500.0, 500.0, 200.0]), np.zeros(3), np.array([1.0, 1.0, 1.0]), CFG
    )
    np.testing.assert_allclose(acc, [math.sqrt(3.0)] * 3)  # |3 (1,1,1)| = 5.196 > 3 -> 3 / sqrt(3) each
    np.testing.assert_allclose(np.linalg.norm(acc), 3.0)
    np.testing.assert_allclose(vel, acc * 1.0)


def test_uav_kinematics_speed_rescaled():
    _, vel, _, _ = uav_kinematics_step(
        np.array([500.0, 500.0, 200.0]), np.array([29.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), CFG
    )
    np.testing.assert_allclose(vel, [30.0, 0.0, 0.0])  # 29 + 3 = 32 -> 30


def test_uav_out_of_area_hand_examples():
    # east wall: 995 + 10 + 1.5 = 1006.5 -> 1000, out 6.5 m; velocity kept
    pos, vel, _, out = uav_kinematics_step(
        np.array([995.0, 500.0, 200.0]), np.array([10.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), CFG
    )
    np.testing.assert_allclose(pos, [1000.0, 500.0, 200.0])
    assert out == pytest.approx(6.5)
    np.testing.assert_allclose(vel, [13.0, 0.0, 0.0])
    # corner: a = 3 (1, 1)/sqrt 2, x = y = 995 + 10 + 1.5/sqrt 2 = 1006.0607 -> out = sqrt 2 * 6.0607
    pos, _, acc, out = uav_kinematics_step(
        np.array([995.0, 995.0, 200.0]), np.array([10.0, 10.0, 0.0]), np.array([1.0, 1.0, 0.0]), CFG
    )
    np.testing.assert_allclose(acc, [3 / math.sqrt(2), 3 / math.sqrt(2), 0.0])
    np.testing.assert_allclose(pos[:2], [1000.0, 1000.0])
    assert out == pytest.approx(math.sqrt(2) * (5.0 + 1.5 / math.sqrt(2)), rel=1e-12)
    # south-west: 3 - 5 - 0 = -2 in x and 1 - 5 = -4 in y -> out = sqrt(4 + 16)
    pos, _, _, out = uav_kinematics_step(
        np.array([3.0, 1.0, 200.0]), np.array([-5.0, -5.0, 0.0]), np.zeros(3), CFG
    )
    np.testing.assert_allclose(pos, [0.0, 0.0, 200.0])
    assert out == pytest.approx(math.sqrt(20.0))


def test_uav_altitude_clamped_and_vz_zeroed():
    # climbing through Z_max: 299 + 5 = 304 -> 300, v_z -> 0 (the horizontal part stays)
    pos, vel, _, _ = uav_kinematics_step(
        np.array([500.0, 500.0, 299.0]), np.array([2.0, 0.0, 5.0]), np.zeros(3), CFG
    )
    assert pos[2] == 300.0 and vel[2] == 0.0 and vel[0] == 2.0
    # diving through Z_min: 101 - 3 - 1.5 -> 100
    pos, vel, _, _ = uav_kinematics_step(
        np.array([500.0, 500.0, 101.0]), np.array([0.0, 0.0, -3.0]), np.array([0.0, 0.0, -1.0]), CFG
    )
    assert pos[2] == 100.0 and vel[2] == 0.0
    # inside the band v_z is untouched
    pos, vel, _, _ = uav_kinematics_step(
        np.array([500.0, 500.0, 200.0]), np.array([0.0, 0.0, -3.0]), np.zeros(3), CFG
    )
    assert pos[2] == 197.0 and vel[2] == -3.0


def test_uav_kinematics_shapes_and_errors():
    pos, vel, acc, out = uav_kinematics_step(
        np.full((4, 5, 3), 200.0), np.zeros((4, 5, 3)), np.zeros((4, 5, 3)), CFG
    )
    assert pos.shape == vel.shape == acc.shape == (4, 5, 3) and out.shape == (4, 5)
    with pytest.raises(ValueError, match="accel_action"):
        uav_kinematics_step(np.zeros((5, 3)), np.zeros((5, 3)), np.zeros((5, 2)), CFG)
    with pytest.raises(ValueError, match="velocity"):
        uav_kinematics_step(np.zeros((5, 3)), np.zeros((5, 4)), np.zeros((5, 3)), CFG)


@PROPERTY
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 16),
    action_scale=_floats(0.0, 3.0),  # raw actions up to 3: norms far above 1 included
    speed_scale=_floats(0.0, 1.0),
)
def test_uav_kinematics_limits_hold_for_random_actions(seed, n, action_scale, speed_scale):
    gen = np.random.default_rng(seed)
    position = np.stack([gen.uniform(0, 1000, n), gen.uniform(0, 1000, n), gen.uniform(100, 300, n)], -1)
    direction = gen.normal(size=(n, 3))
    direction /= np.maximum(np.linalg.norm(direction, axis=-1, keepdims=True), 1e-12)
    velocity = direction * (gen.uniform(0, 1, (n, 1)) * speed_scale * CFG.max_speed_mps)
    action = gen.uniform(-action_scale, action_scale, (n, 3))
    new_pos, new_vel, acc, out = uav_kinematics_step(position, velocity, action, CFG)
    tol = 1e-9
    assert np.all(np.linalg.norm(new_vel, axis=-1) <= CFG.max_speed_mps + tol)
    assert np.all(np.linalg.norm(acc, axis=-1) <= CFG.max_accel_mps2 + tol)
    assert np.all((new_pos[:, 2] >= 100.0) & (new_pos[:, 2] <= 300.0))
    assert np.all((new_pos[:, :2] >= 0.0) & (new_pos[:, :2] <= 1000.0))
    assert np.all(out >= 0.0)
    # a is a_max * action unless that is longer than a_max, then the same direction at norm a_max
    raw = CFG.max_accel_mps2 * action
    short = np.linalg.norm(raw, axis=-1) <= CFG.max_accel_mps2
    np.testing.assert_allclose(acc[short], raw[short], atol=1e-12)
    np.testing.assert_allclose(np.cross(acc, raw), 0.0, atol=1e-9)
    # the unclamped horizontal position and the excursion
    unclamped = position[:, :2] + velocity[:, :2] + 0.5 * acc[:, :2]
    excursion = np.linalg.norm(unclamped - np.clip(unclamped, 0.0, 1000.0), axis=-1)
    np.testing.assert_allclose(out, excursion, atol=1e-9)
    inside = np.all((unclamped >= 0) & (unclamped <= 1000), axis=-1)
    np.testing.assert_allclose(new_pos[inside, :2], unclamped[inside], atol=1e-9)
