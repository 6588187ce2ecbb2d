"""The helpers the model chapters and their exercises use live in the package, and the numbers the
chapter-2 solution quotes are what they compute."""

from __future__ import annotations

import numpy as np
import pytest

from mcs.model.channel import rate_at
from mcs.model.config import ScenarioConfig
from mcs.model.energy import flight_power, top_speed
from mcs.model.mobility import clipped_speed_stationary, uav_reach_m

CFG = ScenarioConfig()


def test_the_chapter_2_solution_numbers():
    # a user 800 m away horizontally from a UAV at 100 m: 3-D distance 806 m
    assert rate_at(800.0, 100.0, 10e6, CFG) / 1e6 == pytest.approx(2.07, abs=0.005)
    assert rate_at(800.0, 100.0, 2.5e6, CFG) / 1e6 == pytest.approx(1.73, abs=0.005)
    assert (rate_at(800.0, 100.0, 10e6, CFG) - rate_at(800.0, 100.0, 2.5e6, CFG)) / 1e6 == pytest.approx(
        0.34, abs=0.005
    )
    # right below the UAV
    assert rate_at(0.0, 100.0, 2.5e6, CFG) / 1e6 == pytest.approx(13.4, abs=0.05)
    assert rate_at(0.0, 100.0, 10e6, CFG) / 1e6 == pytest.approx(34.6, abs=0.05)


def test_reach_and_top_speed_follow_their_definitions():
    t_full = CFG.max_speed_mps / CFG.max_accel_mps2  # 10 s to full speed
    assert uav_reach_m(t_full, CFG) == pytest.approx(0.5 * CFG.max_accel_mps2 * t_full**2)
    assert uav_reach_m(t_full + 5.0, CFG) == pytest.approx(
        0.5 * CFG.max_accel_mps2 * t_full**2 + 5 * CFG.max_speed_mps
    )
    speed = top_speed(250.0, CFG)
    assert flight_power(np.array([speed, 0.0, 0.0]), CFG) * CFG.slot_s <= 250.0
    assert np.isnan(top_speed(1.0, CFG))  # not even hovering fits a joule


def test_the_clipped_speed_chain_has_a_positive_bias():
    mean, std, at_zero = clipped_speed_stationary(CFG)
    assert mean > CFG.gm_mean_speed_mps and 0 < at_zero < 0.2 and 0 < std < CFG.gm_speed_noise_mps * 2
