"""Rendering of the PettingZoo face: PettingZoo's render_test and a two-aircraft frame."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import render_test
from pettingzoo.utils.conversions import parallel_to_aec

from marl_atc.env import parallel_env

# Converging at the same level, one of them well off its desired state, so every element of
# the drawing (rings, hints, labels, side view) has something to show.
TWO_AIRCRAFT = [
    {"x_m": -40_000.0, "y_m": 0.0, "z_m": 8000.0, "heading_deg": 90.0, "speed_mps": 230.0,
     "desired_alt_m": 9000.0, "desired_speed_mps": 240.0, "desired_heading_deg": 60.0},
    {"x_m": 40_000.0, "y_m": 0.0, "z_m": 8000.0, "heading_deg": 270.0, "speed_mps": 230.0,
     "desired_alt_m": 8000.0, "desired_speed_mps": 230.0, "desired_heading_deg": 270.0},
]


def test_pettingzoo_render_test():
    # render_test wants an AEC env factory that takes render_mode (docs/model.md §11).
    render_test(lambda render_mode=None: parallel_to_aec(
        parallel_env(render_mode=render_mode, max_total=6)))


def test_rgb_array_frame_of_two_aircraft(tmp_path):
    env = parallel_env(render_mode="rgb_array", scenario=TWO_AIRCRAFT)
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
    assert frame.ndim == 3 and frame.shape[2] == 3 and min(frame.shape[:2]) >= 200
    # Not blank: many distinct colours, including the controllable-aircraft blue.
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 50
    blue = (frame[..., 2] > 150) & (frame[..., 0] < 80)
    assert blue.sum() > 100
    for _ in range(33):  # into C2: one aircraft turns uncontrollable (drawn orange)
        infos = env.step({})[4]
    assert sorted(info["controllable"] for info in infos.values()) == [False, True]
    later = env.render()
    assert later.shape == frame.shape and not np.array_equal(later, frame)
    orange = (later[..., 0] > 200) & (later[..., 1] > 100) & (later[..., 1] < 160) \
        & (later[..., 2] < 60)
    assert orange.sum() > 30

    import matplotlib.image

    path = tmp_path / "frame.png"
    matplotlib.image.imsave(path, later)
    assert path.stat().st_size > 1000
    assert matplotlib.image.imread(path).shape[:2] == later.shape[:2]
    env.close()
    assert env._renderer is None


def test_human_mode_returns_none_and_close_releases_the_figure():
    import matplotlib.pyplot as plt

    n_before = len(plt.get_fignums())
    env = parallel_env(render_mode="human", scenario=TWO_AIRCRAFT)
    env.reset(seed=0)  # human mode draws on reset and every step
    env.step({})
    assert env.render() is None
    assert len(plt.get_fignums()) == n_before + 1
    env.close()
    assert len(plt.get_fignums()) == n_before


def test_render_without_mode_warns_and_returns_none():
    env = parallel_env()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_trails_follow_each_aircraft_and_fade():
    """Every frame adds each aircraft's position to its trail; positions older than TRAIL_S
    fall off, a departed aircraft's trail goes, and a new episode starts without trails."""
    from matplotlib.collections import LineCollection

    from marl_atc.env.render import TRAIL_S

    env = parallel_env(render_mode="rgb_array", scenario=TWO_AIRCRAFT)
    env.reset(seed=0)
    env.render()
    renderer = env._renderer
    n_frames = int(TRAIL_S / 5.0) + 6
    for _ in range(n_frames):
        env.step({})
        env.render()
    trails = renderer._trails
    assert sorted(trails) == sorted(env.agents) and len(trails) == 2
    for pts in trails.values():
        times = [t for t, _, _ in pts]
        assert times[-1] - times[0] < TRAIL_S and len(pts) == int(TRAIL_S / 5.0)
        assert np.hypot(pts[-1][1] - pts[0][1], pts[-1][2] - pts[0][2]) > 20.0  # km moved
    # the trail collection is the one with an alpha per segment (heading vectors and desired
    # hints are line collections too)
    n_seg = 2 * (int(TRAIL_S / 5.0) - 1)
    lines = [a for a in renderer._dynamic if isinstance(a, LineCollection)
             and len(a.get_segments()) == n_seg and len(a.get_colors()) == n_seg]
    assert len(lines) == 1
    alpha = lines[0].get_colors()[:, 3]
    assert alpha.min() < alpha.max() <= 0.9
    env.reset(seed=1)
    env.render()
    assert all(len(pts) == 1 for pts in renderer._trails.values())
    env.close()
