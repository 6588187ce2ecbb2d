"""Tests of mcs.envs.render: the scene drawing and the rgb_array render modes."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from mcs.envs.pettingzoo_env import UAVMCSEnv
from mcs.envs.render import draw_env, draw_scene, render_env, render_rgb_array
from mcs.envs.vector_env import VectorUAVMCS
from mcs.model.config import ScenarioConfig

CFG = ScenarioConfig(num_users=5, num_uavs=2)
USERS = np.array([[100.0, 100.0], [900.0, 900.0], [500.0, 500.0], [200.0, 800.0], [800.0, 200.0]])
UAVS = np.array([[150.0, 150.0, 120.0], [850.0, 850.0, 280.0]])
ASSOCIATION = np.array([0, 1, -1, 0, 1])


def test_draw_scene_draws_users_uavs_and_associations():
    fig = Figure()
    ax = fig.add_subplot(1, 1, 1)
    uavs = draw_scene(ax, CFG, USERS, UAVS, ASSOCIATION)
    lines = [c for c in ax.collections if isinstance(c, LineCollection)]
    assert len(lines) == 1 and len(lines[0].get_segments()) == 4  # one line per scheduled user
    np.testing.assert_array_equal(lines[0].get_segments()[1], [[900.0, 900.0], [850.0, 850.0]])
    np.testing.assert_array_equal(uavs.get_offsets(), UAVS[:, :2])
    np.testing.assert_array_equal(uavs.get_array(), UAVS[:, 2])  # colour = altitude
    texts = [t.get_text() for t in ax.texts]
    assert "uav_0\n120 m" in texts and "uav_1\n280 m" in texts
    assert len(fig.axes) == 2  # the altitude colour bar


def test_render_rgb_array_shape_and_content():
    image = render_rgb_array(CFG, USERS, UAVS, ASSOCIATION, width_px=320, height_px=240)
    assert image.shape == (240, 320, 3) and image.dtype == np.uint8
    assert image.min() < 100 < image.max()  # not a blank canvas
    other = render_rgb_array(CFG, USERS, UAVS[::-1], ASSOCIATION, width_px=320, height_px=240)
    assert not np.array_equal(image, other)


def test_bad_shapes_raise():
    fig = Figure()
    ax = fig.add_subplot(1, 1, 1)
    with pytest.raises(ValueError, match="user_xy"):
        draw_scene(ax, CFG, USERS[:, :1], UAVS)
    with pytest.raises(ValueError, match="uav_xyz"):
        draw_scene(ax, CFG, USERS, UAVS[:, :2])
    with pytest.raises(ValueError, match="association"):
        draw_scene(ax, CFG, USERS, UAVS, ASSOCIATION[:3])


def test_draw_env_reads_the_vector_state():
    env = VectorUAVMCS(CFG, num_envs=2, seed=0)
    with pytest.raises(RuntimeError, match="reset"):
        render_env(env)
    env.reset()
    fig = Figure()
    uavs = draw_env(fig.add_subplot(1, 1, 1), env, index=1)
    np.testing.assert_array_equal(uavs.get_offsets(), env.uav_position[1, :, :2])
    assert render_env(env, 1).shape[2] == 3


def test_pettingzoo_render_modes():
    env = UAVMCSEnv(CFG, render_mode="rgb_array")
    env.reset(seed=1)
    env.step({a: env.action_space(a).sample() for a in env.agents})
    image = env.render()
    assert image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8
    quiet = UAVMCSEnv(CFG)
    quiet.reset(seed=1)
    with pytest.warns(UserWarning, match="render_mode"):
        assert quiet.render() is None
