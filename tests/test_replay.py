"""Replays (marl_atc/evaluation/replay.py, eval/replay.py): tiny windows, a few frames."""

from __future__ import annotations

import importlib.util
import io
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageSequence

from marl_atc.baselines import make_policy
from marl_atc.evaluation.replay import (
    GifEncoder,
    ReplayWindow,
    fly_frames,
    radar_palette,
    replay_env,
    replay_frames,
    write_replay,
)
from marl_atc.sim.core import BatchedAirspace

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "eval" / "replay.py"
CHECKPOINT = ROOT / "results" / "learned-control" / "checkpoints" / \
    "gat-rl_goalhold_inside16m_seed0.pt"


def decode(data: bytes) -> list[np.ndarray]:
    """Every frame of a GIF as displayed, ``[H, W, 3]`` uint8."""
    return [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(Image.open(
        io.BytesIO(data)))]


def run_cli(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=300)


def test_gif_shows_the_quantised_frames_and_unchanged_pixels_cost_nothing():
    """The decoded GIF equals the frames on the palette, pixel for pixel (the transparent
    differencing is lossless), each within a small colour error of the render."""
    env = replay_env(encounter="head_on", end_s=30.0)
    frames = list(fly_frames(env, make_policy("noop"), 0, ReplayWindow(0.0, 20.0, every=2)))
    assert len(frames) == 3 and frames[0].shape == (640, 1280, 3)
    encoder = GifEncoder(fps=4)
    for f in frames:
        encoder.add(f)
    data = encoder.to_bytes()
    shown = decode(data)
    assert len(shown) == 3
    for k, (got, raw) in enumerate(zip(shown, frames, strict=True)):
        assert np.array_equal(got, encoder.quantised(k))
        assert np.abs(got.astype(int) - raw).mean() < 3.0
    one, still = GifEncoder(), GifEncoder()
    one.add(frames[0])
    for _ in range(3):
        still.add(frames[0])
    assert len(still.to_bytes()) < 1.05 * len(one.to_bytes())   # repeats cost next to nothing
    info = Image.open(io.BytesIO(data)).info
    assert info["duration"] == 250 and info["loop"] == 0


def test_palette_holds_every_renderer_colour():
    palette = radar_palette()
    assert palette.shape[1] == 3 and 2 < palette.shape[0] <= 255
    assert len(np.unique(palette, axis=0)) == palette.shape[0]
    for rgb in ((255, 255, 255), (0, 0, 0), (31, 119, 180), (255, 127, 14), (44, 160, 44),
                (255, 0, 0)):
        assert (palette == rgb).all(axis=1).any(), rgb


def test_window_is_the_evaluation_day_and_counts_frames(tmp_path):
    """An evaluation window starts at start_s of the evaluation day (same seeding, so the same
    aircraft) and holds duration/dt/every + 1 frames."""
    env = replay_env(density=1.0)
    window = ReplayWindow(start_s=300.0, duration_s=10.0, every=1)
    n = write_replay(tmp_path / "w.gif", fly_frames(env, make_policy("mvp"), 3, window), fps=2)
    assert n == window.n_frames(5.0) == 3 and env.time_s == 310.0
    core = BatchedAirspace(env.config, 1)
    core.reset(seeds=[3])
    assert np.array_equal(core.queues[0].table, env.sim.queues[0].table)
    assert len(decode((tmp_path / "w.gif").read_bytes())) == 3
    assert not list(tmp_path.glob(".*.tmp"))                 # the atomic write left nothing


def test_learned_checkpoint_flies_an_encounter(tmp_path):
    if not CHECKPOINT.is_file():
        pytest.skip("the shipped learned checkpoint is not in this checkout")
    env = replay_env(encounter="crossing", end_s=15.0)
    n = write_replay(tmp_path / "c.gif", fly_frames(env, make_policy(str(CHECKPOINT)), 0,
                                                    ReplayWindow(5.0, 10.0, every=2)),
                     scale=0.5)
    assert n == 2
    assert decode((tmp_path / "c.gif").read_bytes())[0].shape == (320, 640, 3)


def test_bad_arguments_raise():
    for bad in ({"start_s": -1.0}, {"duration_s": 0.0}, {"every": 0}, {"every": 1.5}):
        with pytest.raises(ValueError):
            ReplayWindow(**bad)
    for bad in ({"fps": 0.0}, {"scale": 1.5}, {"shades": 1}):
        with pytest.raises(ValueError):
            GifEncoder(**bad)
    with pytest.raises(ValueError, match="uint8"):
        GifEncoder().add(np.zeros((4, 4, 3), np.float32))
    with pytest.raises(ValueError, match="encounter"):
        replay_env(encounter="overtake")
    with pytest.raises(ValueError, match="output must end"):
        write_replay("/tmp/x.avi", [])
    env = replay_env(encounter="crossing", end_s=400.0)     # a crash ends it at 175 s
    with pytest.raises(ValueError, match="before start_s"):
        list(fly_frames(env, make_policy("noop"), 0, ReplayWindow(start_s=300.0)))


def test_cli_help_writes_a_gif_and_reports_errors(tmp_path):
    helped = run_cli("--help")
    assert helped.returncode == 0
    for flag in ("--density", "--seed", "--start-s", "--duration-s", "--fps", "--every", "--out",
                 "--zoom-km", "--zoom-s", "--zoom-agent"):
        assert flag in helped.stdout
    out = tmp_path / "sub" / "clip.gif"
    proc = run_cli("nominal", "--encounter", "crossing", "--duration-s", "10", "--every", "2",
                   "--fps", "5", "--out", str(out))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert len(decode(out.read_bytes())) == 2 and str(out) in proc.stdout


def test_cli_rejects_bad_arguments_with_status_2_and_writes_nothing(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("replay_cli", SCRIPT)
    cli = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cli)
    gif, png = str(tmp_path / "x.gif"), str(tmp_path / "x.png")
    for args in (["mvp", "--every", "0", "--out", gif], ["no_such_policy", "--out", gif],
                 ["mvp", "--out", png], ["mvp", "--start-s", "-5", "--out", gif],
                 ["noop", "--encounter", "crossing", "--start-s", "600", "--out", gif],
                 ["mvp", "--zoom-s", "10", "--out", gif], ["mvp", "--zoom-km", "0", "--out", gif],
                 ["mvp", "--zoom-km", "20", "--zoom-agent", "-1", "--out", gif],
                 # after the head-on pass: neither a loss of separation nor a conflict to zoom on
                 ["noop", "--encounter", "head_on", "--start-s", "200", "--duration-s", "20",
                  "--zoom-km", "20", "--out", gif]):
        assert cli.main(args) == 2, args
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and err.startswith("error:"), err
    assert not list(tmp_path.iterdir())


@pytest.mark.skipif(importlib.util.find_spec("imageio_ffmpeg") is None,
                    reason="imageio-ffmpeg not installed (pip install -e '.[replay]')")
def test_mp4_through_imageio(tmp_path):
    import imageio.v3 as iio

    env = replay_env(encounter="head_on", end_s=10.0)
    n = write_replay(tmp_path / "c.mp4", fly_frames(env, make_policy("noop"), 0,
                                                    ReplayWindow(0.0, 10.0)), fps=2)
    assert n == 3 and iio.imread(tmp_path / "c.mp4", extension=".mp4").shape[0] == 3


# ---------------------------------------------------------------- what the replay shows
def load_cli():
    spec = importlib.util.spec_from_file_location("replay_cli", SCRIPT)
    cli = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cli)
    return cli


def aircraft(x_km: float, y_km: float, heading_deg: float, z_m: float = 8000.0) -> dict:
    """A scenario aircraft at 230 m/s that wants to keep its state."""
    return dict(x_m=x_km * 1000.0, y_m=y_km * 1000.0, z_m=z_m, heading_deg=heading_deg,
                speed_mps=230.0, desired_alt_m=z_m, desired_speed_mps=230.0,
                desired_heading_deg=heading_deg)


# 0, 1: 5 km apart, side by side (loss of separation); 2, 3: head-on 120 km apart at the same
# level (CPA 0 m in 260 s: a predicted conflict); 4: alone, 1500 m lower.
STAGED = [aircraft(0, 0, 90), aircraft(5, 0, 90), aircraft(-60, 40, 90), aircraft(60, 40, 270),
          aircraft(0, -100, 0, z_m=6500.0)]


def synthetic_frame(x_km, y_km, **extra):
    """A RenderFrame of aircraft at ``x_km``, ``y_km`` (FL 262, heading east, controllable)."""
    from marl_atc.env.render import RenderFrame

    n = len(x_km)
    ones = np.ones(n)
    return RenderFrame(names=[f"aircraft_{k}" for k in range(n)],
                       x_m=np.asarray(x_km, float) * 1000.0, y_m=np.asarray(y_km, float) * 1000.0,
                       z_m=8000.0 * ones, heading_deg=90.0 * ones, speed_mps=230.0 * ones,
                       desired_alt_m=8000.0 * ones, desired_speed_mps=230.0 * ones,
                       desired_heading_deg=90.0 * ones, controllable=np.ones(n, bool), **extra)


def scatter_colours(ax) -> dict:
    """``{(x_km, y_km): rgba}`` of every aircraft marker drawn in ``ax``."""
    from matplotlib.collections import PathCollection

    out = {}
    for coll in ax.collections:
        if isinstance(coll, PathCollection) and coll.get_visible():
            faces = coll.get_facecolors()
            for k, (x, y) in enumerate(coll.get_offsets()):
                out[(round(float(x), 3), round(float(y), 3))] = tuple(faces[k % len(faces)])
    return out


def test_los_and_predicted_conflict_are_marked_with_a_c2_circle_and_legend():
    """A staged frame: the LoS pair is red with a thick red C2 circle (radius c2_radius_m)
    each, the converging pair amber, the lone aircraft blue; the legend names both alerts and
    lies outside the top view; the renderer's own CPA (env.render's path) agrees."""
    from matplotlib.collections import PatchCollection
    from matplotlib.colors import to_rgba

    import marl_atc
    from marl_atc.env.render import _CONFLICT, AirspaceRenderer, alert_pairs, frame_from_sim

    env = marl_atc.parallel_env(scenario=STAGED, render_mode="rgb_array")
    env.reset(seed=0)
    frame = frame_from_sim(env.sim)
    assert frame.names == [f"aircraft_{k}" for k in range(5)]
    assert frame.los_pairs.tolist() == [[0, 1]]
    assert frame.conflict_pairs.tolist() == [[0, 1], [2, 3]]      # a LoS pair is predicted too
    air = env.config.airspace
    bare = synthetic_frame([0], [0])
    vars(bare).update({k: v for k, v in vars(frame).items()
                       if k not in ("los_pairs", "conflict_pairs")})
    assert [p.tolist() for p in alert_pairs(bare, air, env.config.cpa_lookahead_s)] == \
        [[[0, 1]], [[0, 1], [2, 3]]]

    renderer = AirspaceRenderer(air, "rgb_array", lookahead_s=env.config.cpa_lookahead_s)
    image = renderer.draw(frame)
    colours = scatter_colours(renderer.ax_top)
    at = {k: (round(frame.x_m[k] / 1000.0, 3), round(frame.y_m[k] / 1000.0, 3)) for k in range(5)}
    assert colours[at[0]] == colours[at[1]] == to_rgba("red")
    assert colours[at[2]] == colours[at[3]] == to_rgba(_CONFLICT)
    assert colours[at[4]] == to_rgba("tab:blue")
    label_colours = {t.get_text().split()[0]: t.get_color() for t in renderer.labels_top}
    assert label_colours["0"] == label_colours["1"] == "red"
    assert label_colours["2"] == _CONFLICT and label_colours["4"] == "tab:blue"

    red_rings = [c for c in renderer.ax_top.collections if isinstance(c, PatchCollection)
                 and c.get_visible() and len(c.get_edgecolors()) == 1
                 and tuple(c.get_edgecolors()[0]) == to_rgba("red")]
    assert len(red_rings) == 1 and len(red_rings[0].get_paths()) == 2
    r_km = air.c2_radius_m / 1000.0
    for path, k in zip(red_rings[0].get_paths(), (0, 1), strict=True):
        box = path.get_extents()
        assert np.allclose([box.width, box.height], 2 * r_km, rtol=1e-3)
        assert np.allclose([box.x0 + r_km, box.y0 + r_km], at[k], atol=1e-3)
    red = (image[..., 0] > 230) & (image[..., 1] < 40) & (image[..., 2] < 40)
    assert red.sum() > 200

    legend = renderer.fig.legends[0]
    texts = [t.get_text() for t in legend.get_texts()]
    assert any(t.startswith("loss of separation") for t in texts)
    assert any(t.startswith("predicted conflict") for t in texts)
    assert not renderer.ax_top.get_legend()
    legend_box = legend.get_window_extent()
    assert legend_box.y1 <= renderer.ax_top.get_window_extent().y0       # below the axes
    renderer.close()


def test_crowded_labels_do_not_overlap_and_the_dropped_are_counted():
    """Sixty aircraft in a 60 km square: every label drawn lies inside its axes and overlaps no
    other (their rendered extents), in the whole-sector view and zoomed; the rest are dropped
    and counted on the frame."""
    from matplotlib.text import Text

    from marl_atc.env.render import AirspaceRenderer, place_labels
    from marl_atc.sim import SimConfig

    rng = np.random.default_rng(0)
    n = 60
    frame = synthetic_frame(rng.uniform(-30, 30, n), rng.uniform(-30, 30, n),
                            action=rng.integers(0, 7, n), los_pairs=np.zeros((0, 2), int),
                            conflict_pairs=np.zeros((0, 2), int))
    renderer = AirspaceRenderer(SimConfig().airspace, "rgb_array")
    for view in (None, ((0.0, 0.0), 35.0)):
        renderer.set_view(*(view or ()))
        renderer.draw(frame)
        for ax, labels, dropped in ((renderer.ax_top, renderer.labels_top,
                                     renderer.n_dropped_top),
                                    (renderer.ax_side, renderer.labels_side,
                                     renderer.n_dropped_side)):
            boxes = np.array([t.get_window_extent().extents for t in labels])
            inside = ax.get_window_extent()
            assert (boxes[:, :2] >= np.array([inside.x0, inside.y0]) - 0.5).all()
            assert (boxes[:, 2:] <= np.array([inside.x1, inside.y1]) + 0.5).all()
            a, b = boxes[:, None], boxes[None, :]
            share = ((a[..., 0] < b[..., 2] - 0.5) & (b[..., 0] < a[..., 2] - 0.5)
                     & (a[..., 1] < b[..., 3] - 0.5) & (b[..., 1] < a[..., 3] - 0.5))
            np.fill_diagonal(share, False)
            assert not share.any()
            assert len(labels) + dropped == n and len(labels) > 5
        assert renderer.n_dropped_top > 0       # too crowded for all of them, at either scale
        notes = [t.get_text() for t in renderer.ax_top.texts
                 if isinstance(t, Text) and "hidden" in t.get_text()]
        assert notes == [f"{renderer.n_dropped_top} labels hidden (no free spot)"]
    renderer.close()

    # The placement alone: ten boxes on one spot get the free positions around it, or none.
    offsets = place_labels(np.zeros((10, 2)), np.tile([40.0, 12.0], (10, 1)))
    placed = ~np.isnan(offsets[:, 0])
    boxes = np.concatenate([offsets[placed], offsets[placed] + [40.0, 12.0]], axis=1)
    a, b = boxes[:, None], boxes[None, :]
    share = ((a[..., 0] < b[..., 2]) & (b[..., 0] < a[..., 2]) & (a[..., 1] < b[..., 3])
             & (b[..., 1] < a[..., 3]))
    np.fill_diagonal(share, False)
    assert 2 <= placed.sum() < 10 and not share.any()


def test_action_tags_show_in_labels_and_no_change_stays_quiet():
    import marl_atc
    from marl_atc.env.render import ACTION_TAGS, AirspaceRenderer, frame_from_sim
    from marl_atc.evaluation.encounters import HEAD_ON
    from marl_atc.sim import ACTION_NAMES

    assert len(ACTION_TAGS) == len(ACTION_NAMES) and ACTION_TAGS[0] == ""
    assert all(ACTION_TAGS[1:]) and len(set(ACTION_TAGS)) == len(ACTION_TAGS)
    env = marl_atc.parallel_env(scenario=[dict(a) for a in HEAD_ON], render_mode="rgb_array")
    env.reset(seed=0)
    env.step({"aircraft_0": ACTION_NAMES.index("climb"), "aircraft_1": 0})
    frame = frame_from_sim(env.sim)
    assert frame.action.tolist() == [ACTION_NAMES.index("climb"), 0]
    renderer = AirspaceRenderer(env.config.airspace, "rgb_array")
    renderer.draw(frame)
    heads = sorted(t.get_text().split("\n")[0] for t in renderer.labels_top)
    assert heads == ["0 ↑alt", "1"]
    env.step({"aircraft_0": ACTION_NAMES.index("turn_right"), "aircraft_1": 0})
    renderer.draw(frame_from_sim(env.sim))
    assert sorted(t.get_text().split("\n")[0] for t in renderer.labels_top) == ["0 →hdg", "1"]
    renderer.close()


def test_zoom_centres_on_the_first_loss_of_separation(tmp_path):
    """head_on under noop: the first LoS at 110 s (9.4 km apart), centred midway between the
    two; the zoomed axes span its centre ± Z (top view east and north, side view east); the CLI
    keeps the frames within ± --zoom-s of it."""
    from marl_atc.env.render import AirspaceRenderer

    cli = load_cli()
    env = replay_env(encounter="head_on", end_s=200.0)
    frames = list(replay_frames(env, make_policy("noop"), 0, ReplayWindow(0.0, 200.0)))
    enc = cli.find_encounter(frames)
    assert enc.kind == "loss of separation" and enc.names == ("aircraft_0", "aircraft_1")
    first = next(f for f in frames if len(f.los_pairs))
    assert enc.time_s == first.time_s == 110.0
    assert np.allclose(enc.centre_km, [first.x_m.mean() / 1000.0, first.y_m.mean() / 1000.0])
    renderer = AirspaceRenderer(env.config.airspace, "rgb_array")
    renderer.set_view(enc.centre_km, 25.0)
    renderer.draw(first)
    cx, cy = enc.centre_km
    assert np.allclose(renderer.ax_top.get_xlim(), (cx - 25.0, cx + 25.0))
    assert np.allclose(renderer.ax_top.get_ylim(), (cy - 25.0, cy + 25.0))
    assert np.allclose(renderer.ax_side.get_xlim(), (cx - 25.0, cx + 25.0))
    renderer.set_view()
    assert renderer.ax_top.get_xlim()[1] > 150.0        # the whole sector again
    renderer.close()
    assert cli.find_encounter(frames, agent=7) is None
    assert [f.time_s for f in cli.around(frames, enc.time_s, 10.0)] == \
        [100.0, 105.0, 110.0, 115.0, 120.0]

    # No LoS, only a predicted conflict: centred at the pair's closest approach flown.
    pairs = {"los_pairs": np.zeros((0, 2), int), "conflict_pairs": np.array([[0, 1]])}
    track = [synthetic_frame([-20, 20, 60], [0, 0, 50], **pairs),
             synthetic_frame([-6, 6, 60], [2, 2, 50], **pairs),
             synthetic_frame([10, -10, 60], [4, 4, 50], **pairs)]
    for k, f in enumerate(track):
        f.time_s = 5.0 * k
    enc = cli.find_encounter(track)
    assert enc.kind == "predicted conflict" and enc.time_s == 0.0
    assert np.allclose(enc.centre_km, (0.0, 2.0))

    out = tmp_path / "zoom.gif"
    proc = run_cli("noop", "--encounter", "head_on", "--duration-s", "200", "--zoom-km", "25",
                   "--zoom-s", "10", "--out", str(out))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert len(decode(out.read_bytes())) == 5 and "zoom ±25 km" in proc.stdout


def test_the_replay_ends_on_a_frame_with_aircraft():
    """At the step limit the last frame shows the aircraft still there (drawn off the --every
    grid too); after the last exit the last frame is the one before the sector emptied; a
    crash that empties it ends on the crash marks."""
    import marl_atc

    noop = make_policy("noop")
    env = replay_env(encounter="head_on", end_s=100.0)          # step limit at 100 s
    frames = list(replay_frames(env, noop, 0, ReplayWindow(0.0, 100.0, every=7)))
    assert not env.agents                                         # the episode is over ...
    assert [f.time_s for f in frames] == [0.0, 35.0, 70.0, 100.0]
    assert frames[-1].names == ["aircraft_0", "aircraft_1"]      # ... and its aircraft shown

    # one leaves early, the other at ≈ 217 s: nothing after the last step with aircraft
    env = marl_atc.parallel_env(scenario=[aircraft(140, 0, 90), aircraft(-100, 0, 270)],
                                render_mode="rgb_array")
    frames = list(replay_frames(env, noop, 0, ReplayWindow(0.0, 1000.0, every=4)))
    assert not env.agents and env.sim.done[0]
    assert all(f.names for f in frames)
    assert frames[-1].time_s == env.time_s - 5.0 and frames[-1].names == ["aircraft_1"]

    env = replay_env(encounter="crossing", end_s=400.0)          # they collide at 175 s
    frames = list(replay_frames(env, noop, 0, ReplayWindow(0.0, 400.0, every=10)))
    assert frames[-1].time_s == 175.0 and not frames[-1].names
    assert len(frames[-1].crashes) == 2 and len(frames[-2].names) == 2
