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
    for flag in ("--density", "--seed", "--start-s", "--duration-s", "--fps", "--every", "--out"):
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
                 ["noop", "--encounter", "crossing", "--start-s", "600", "--out", gif]):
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
