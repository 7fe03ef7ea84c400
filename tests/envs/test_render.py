"""rgb_array rendering: a top view with obstacles (blue), target (green), CS (purple) and the path."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from conftest import ENV_ID, FORWARD, LEFT, scenario
from matplotlib.figure import Figure

from uavexp.envs.render import draw_top_view, render_top_view
from uavexp.envs.uav_env import UAVNavEnv

SPEC = scenario(
    start=[300.0, 300.0, 80.0],
    target=[800.0, 800.0, 80.0],
    charging_station=[200.0, 700.0, 80.0],
    obstacles=[[500.0, 100.0, 150.0, 150.0, 120.0], [100.0, 450.0, 100.0, 60.0, 40.0]],
    battery=1.0,
)


def _count(img, rgb, tol=40):
    diff = np.abs(img.astype(int) - np.array(rgb)[None, None, :]).max(axis=2)
    return int((diff <= tol).sum())


def _blue(img):
    r, g, b = (img[..., k].astype(int) for k in range(3))
    return int(((b > 150) & (b > r + 50) & (b > g + 30)).sum())


@pytest.fixture(scope="module")
def frames():
    env = gym.make(ENV_ID, render_mode="rgb_array")
    env.reset(options={"scenario": SPEC})
    first = env.render()
    for a in [FORWARD] * 15 + [LEFT] * 15:
        env.step(a)
    second = env.render()
    env.close()
    return first, second


def test_rgb_array_shape_and_dtype(frames):
    for img in frames:
        assert isinstance(img, np.ndarray)
        assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
        assert img.shape[0] > 100 and img.shape[1] > 100


def test_image_changes_after_steps(frames):
    first, second = frames
    assert first.shape == second.shape
    changed = np.abs(first.astype(int) - second.astype(int)).max(axis=2) > 0
    assert changed.sum() > 100  # the path and the UAV moved


def test_colours_of_target_cs_and_obstacles(frames):
    img = frames[1]
    assert _count(img, (0, 128, 0)) > 20  # target: matplotlib 'green'
    assert _count(img, (128, 0, 128)) > 20  # charging station: 'purple'
    assert _blue(img) > 500  # obstacles
    assert _count(img, (255, 0, 0), tol=60) > 5  # start: red


def test_no_obstacles_no_blue():
    env = UAVNavEnv(render_mode="rgb_array")
    env.reset(options={"scenario": {**SPEC, "obstacles": []}})
    img = env.render()
    assert _blue(img) < 50
    assert _count(img, (0, 128, 0)) > 20


def test_render_top_view_size_and_draw_on_axes():
    env = UAVNavEnv()
    env.reset(options={"scenario": SPEC})
    img = render_top_view(env.sim, 0, size_px=300)
    assert img.shape == (300, 300, 3)
    fig = Figure()
    ax = fig.add_subplot()
    draw_top_view(ax, env.sim, 0, np.array([[300.0, 300.0, 80.0], [310.0, 300.0, 80.0]]))
    assert ax.get_xlim() == (0.0, 1000.0) and ax.get_ylim() == (0.0, 1000.0)
    assert len(ax.patches) >= 2 + 3  # two obstacles, target, CS, start
    labels = [t.get_text() for t in ax.texts]
    assert "120" in labels and "40" in labels  # obstacle heights
