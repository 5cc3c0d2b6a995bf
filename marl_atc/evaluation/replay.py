"""Replays to watch (``eval/replay.py``): a policy flown through an evaluation window or an
encounter in the PettingZoo env, its ``rgb_array`` frames written as an animated GIF or an MP4.

* **Traffic.**  An evaluation window is a stretch of the evaluation day itself
  (:func:`~.protocol.day_config` at the density and preset, the full 24-hour config, seeded as
  the evaluation seeds it), so the window shows exactly the aircraft the evaluation flies at that
  seed; the policy flies from midnight, unrendered up to ``start_s``.  An encounter is one of
  :data:`~.encounters.ENCOUNTERS`.
* **Flying.**  Each step the policy acts on the env's simulator (``policy.act(env.sim)``, as in
  the evaluation) and its per-slot actions go to the live aircraft through
  ``env.aircraft_slots``.  A frame (:func:`replay_frames`, read from the simulator) is taken at
  ``start_s`` and after every ``every``-th step until ``start_s + duration_s`` or the episode's
  end: the step limit's frame, with the aircraft still present, or the last frame with aircraft
  (:func:`fly_frames` draws them).
* **GIF** (:class:`GifEncoder`, Pillow, which matplotlib already needs): one fixed palette for
  the whole clip (:func:`radar_palette`: the renderer's few flat colours and their anti-aliased
  shades on white; nearest colour, no dithering), and every pixel that did not change since the
  previous frame written as transparent, which LZW packs into almost nothing.  imageio's own GIF
  writer quantises each frame on its own and cannot do the latter, so it is not used here.
* **MP4** (``.mp4``): imageio with its ffmpeg plugin (``pip install -e .[replay]``).

The frames are ``H×W×3`` uint8 at the renderer's 1280×640 px, optionally scaled by ``scale``.
"""

from __future__ import annotations

import io
import math
import tempfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from marl_atc.atomic_io import atomic_write_bytes
from marl_atc.sim.config import SimConfig

from .config import TRAFFIC_PRESETS
from .encounters import ENCOUNTERS
from .protocol import day_config

if TYPE_CHECKING:
    from marl_atc.env.render import RenderFrame

__all__ = ["FORMATS", "MAX_FRAMES", "GifEncoder", "ReplayWindow", "fly_frames", "radar_palette",
           "replay_frames",
           "replay_env", "write_replay"]

#: A guard on memory: the GIF encoder keeps every frame (≈ 0.8 MB each at full size) until it
#: writes.
MAX_FRAMES = 1000
#: Output suffixes and what writes them.
FORMATS = {".gif": "Pillow", ".mp4": "imageio (pip install -e .[replay])"}


@dataclass(frozen=True)
class ReplayWindow:
    """What to film: ``start_s`` and ``duration_s`` of simulated time, a frame every ``every``
    decision steps (the window's first instant included)."""

    start_s: float = 0.0
    duration_s: float = 600.0
    every: int = 1

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start_s) and self.start_s >= 0):
            raise ValueError(f"start_s must be a number of seconds >= 0, got {self.start_s!r}")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"duration_s must be a positive number of seconds, got "
                             f"{self.duration_s!r}")
        if isinstance(self.every, bool) or not isinstance(self.every, int) or self.every < 1:
            raise ValueError(f"every must be an integer >= 1, got {self.every!r}")

    def n_frames(self, decision_dt_s: float) -> int:
        """Frames of a window that the episode does not end early."""
        return int(self.duration_s / decision_dt_s + 1e-9) // self.every + 1


def replay_env(density: float = 1.0, preset: str = "spec", encounter: str | None = None,
               end_s: float | None = None):
    """The ``rgb_array`` env to film: the evaluation day at ``density`` and ``preset``, or the
    ``encounter`` (its step limit at ``end_s``, default the scenario's 1000 steps)."""
    import marl_atc

    if encounter is not None:
        if encounter not in ENCOUNTERS:
            raise ValueError(f"encounter must be one of {sorted(ENCOUNTERS)}, got {encounter!r}")
        limit = {}
        if end_s is not None:   # the scenario flies the default config, so its step length
            limit["step_limit"] = max(1, math.ceil(end_s / SimConfig().airspace.decision_dt_s))
        return marl_atc.parallel_env(scenario=[dict(a) for a in ENCOUNTERS[encounter]],
                                     render_mode="rgb_array", **limit)
    if preset not in TRAFFIC_PRESETS:
        raise ValueError(f"preset must be one of {sorted(TRAFFIC_PRESETS)}, got {preset!r}")
    if not (math.isfinite(density) and density > 0):
        raise ValueError(f"density must be a positive number, got {density!r}")
    cfg = day_config(density, pairs_per_day_at_1x=TRAFFIC_PRESETS[preset])
    return marl_atc.parallel_env(config=cfg, render_mode="rgb_array")


def _step(env, policy) -> None:
    actions = policy.act(env.sim)[0]
    env.step({agent: int(actions[slot]) for agent, slot in env.aircraft_slots.items()})


def replay_frames(env, policy, seed: int, window: ReplayWindow) -> Iterator[RenderFrame]:
    """Reset ``env`` with ``seed``, fly ``policy`` and yield the ``RenderFrame`` s of the
    ``window``: one at ``start_s`` and after every ``every``-th step, read from ``env.sim``
    (``frame_from_sim``), ending on the step limit's frame (its aircraft still present), and
    never on a sector that the last exit emptied (a crash that emptied it is shown)."""
    from marl_atc.env.render import frame_from_sim

    env.reset(seed=seed)
    policy.reset(env.sim, [seed])
    dt = env.config.airspace.decision_dt_s
    end_s = window.start_s + window.duration_s
    while env.agents and env.time_s < window.start_s - 1e-9:
        _step(env, policy)
    if not env.agents:
        raise ValueError(f"the episode ended at {env.time_s:g} s, before start_s "
                         f"{window.start_s:g} s")
    last = frame_from_sim(env.sim)
    yield last
    shown, n = True, 0
    # Skipped empty steps (the env jumps to the next arrival) may overshoot end_s: the clock
    # decides, not a step count.
    while env.agents and env.time_s < end_s - 1e-9:
        _step(env, policy)
        n += 1
        frame = frame_from_sim(env.sim)
        if not frame.names:
            # The last aircraft left: the frame to end on is the last one with aircraft, unless
            # a crash emptied the sector (its marks show where).
            if frame.n_crashed > last.n_crashed:
                yield frame
            elif not shown:
                yield last
            return
        # The env ends the episode at the step limit with its aircraft still present (they stay
        # in env.sim, though env.agents is empty): that frame closes the replay, on the grid
        # or not.
        shown = (n % window.every == 0 and env.time_s <= end_s + dt / 2) or not env.agents
        if shown:
            yield frame
        last = frame


def fly_frames(env, policy, seed: int, window: ReplayWindow) -> Iterator[np.ndarray]:
    """The ``[H, W, 3]`` uint8 pictures of :func:`replay_frames`."""
    from marl_atc.env.render import AirspaceRenderer

    renderer = AirspaceRenderer(env.config.airspace, "rgb_array",
                                lookahead_s=env.config.cpa_lookahead_s)
    try:
        for frame in replay_frames(env, policy, seed, window):
            yield renderer.draw(frame)
    finally:
        renderer.close()


def radar_palette(steps: int = 12) -> np.ndarray:
    """``[P, 3]`` uint8 GIF palette of the radar picture: white and, for each colour the renderer
    draws in (``marl_atc.env.render.COLOURS``), ``steps`` shades from white to it, the colours
    that anti-aliasing and transparency make of it on the white background.  Fixed, so that a
    colour absent from the first frame (a crash mark, an uncontrollable aircraft) still has an
    entry of its own."""
    from matplotlib.colors import to_rgb

    from marl_atc.env.render import COLOURS

    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 2:
        raise ValueError(f"steps must be an integer >= 2, got {steps!r}")
    shade = np.linspace(1.0 / steps, 1.0, steps)[:, None]
    rows = [np.ones((1, 3))]
    rows += [1.0 - shade * (1.0 - np.asarray(to_rgb(c))) for c in COLOURS]
    palette = np.round(np.concatenate(rows) * 255.0).astype(np.uint8)
    _, first = np.unique(palette, axis=0, return_index=True)
    return palette[np.sort(first)]


class GifEncoder:
    """Collects ``[H, W, 3]`` uint8 frames and encodes them as one looping GIF (module
    docstring: one fixed palette, :func:`radar_palette`; unchanged pixels transparent).

    Args:
        fps: frames per second of playback (GIF delays are whole milliseconds).
        scale: resize factor of every frame (Lanczos), ``0 < scale <= 1``.
        shades: shades per renderer colour in the palette (:func:`radar_palette`).
    """

    def __init__(self, fps: float = 10.0, scale: float = 1.0, shades: int = 12):
        if not (math.isfinite(fps) and 0 < fps <= 100):
            raise ValueError(f"fps must be in (0, 100], got {fps!r}")
        if not (math.isfinite(scale) and 0 < scale <= 1):
            raise ValueError(f"scale must be in (0, 1], got {scale!r}")
        self.fps, self.scale = float(fps), float(scale)
        self.palette = radar_palette(shades)
        if self.palette.shape[0] > 255:
            raise ValueError(f"shades={shades} gives {self.palette.shape[0]} colours; a GIF "
                             "holds 255 besides the transparent one")
        self._frames: list[np.ndarray] = []      # palette indices [h, w] uint8
        self._palette_image = None

    def _quantise(self, frame: np.ndarray) -> np.ndarray:
        from PIL import Image

        if self._palette_image is None:
            flat = self.palette.reshape(-1).tolist()
            self._palette_image = Image.new("P", (1, 1))
            # Unused entries repeat the first colour: quantize() maps to the nearest entry,
            # so a spare black must not attract dark pixels.
            self._palette_image.putpalette(flat + flat[:3] * (256 - self.palette.shape[0]))
        image = Image.fromarray(np.ascontiguousarray(frame, np.uint8), mode="RGB")
        if self.scale != 1.0:
            size = (max(1, round(image.width * self.scale)),
                    max(1, round(image.height * self.scale)))
            image = image.resize(size, Image.Resampling.LANCZOS)
        indices = np.asarray(image.quantize(palette=self._palette_image,
                                            dither=Image.Dither.NONE), np.uint8)
        # A pixel matched to one of the padding copies gets the entry they copy.
        return np.where(indices < self.palette.shape[0], indices, np.uint8(0))

    def add(self, frame: np.ndarray) -> None:
        """Quantise one ``[H, W, 3]`` uint8 frame to the palette and keep it."""
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise ValueError(f"a frame must be [H, W, 3] uint8, got {frame.shape} "
                             f"{frame.dtype}")
        if len(self._frames) >= MAX_FRAMES:
            raise ValueError(f"more than {MAX_FRAMES} frames: raise --every or shorten "
                             f"--duration-s")
        indices = self._quantise(frame)
        if self._frames and indices.shape != self._frames[0].shape:
            raise ValueError("all frames must have the same size")
        self._frames.append(indices)

    def __len__(self) -> int:
        return len(self._frames)

    def quantised(self, k: int) -> np.ndarray:
        """Frame ``k`` as it will be shown, ``[h, w, 3]`` uint8 (for checks)."""
        return self.palette[self._frames[k]]

    def to_bytes(self) -> bytes:
        """The GIF file's bytes; ``ValueError`` without frames."""
        from PIL import Image

        if not self._frames:
            raise ValueError("no frames to encode")
        clear = np.uint8(self.palette.shape[0])            # the transparent index
        flat = self.palette.reshape(-1).tolist()
        palette = flat + [255, 255, 255] * (256 - self.palette.shape[0])
        images, prev = [], None
        for indices in self._frames:
            shown = indices if prev is None else np.where(indices == prev, clear, indices)
            prev = indices
            image = Image.fromarray(shown, mode="P")
            image.putpalette(palette)
            images.append(image)
        buf = io.BytesIO()
        # disposal=1 keeps each frame under the next: the transparent pixels show it.
        images[0].save(buf, format="GIF", save_all=True, append_images=images[1:],
                       duration=max(1, round(1000.0 / self.fps)), loop=0,
                       transparency=int(clear), disposal=1, optimize=False)
        return buf.getvalue()


def _mp4_bytes(frames: Iterable[np.ndarray], fps: float) -> tuple[bytes, int]:
    """Encode through imageio's ffmpeg writer into a scratch file (it takes file names only),
    a frame at a time, so that memory stays flat; returns the file's bytes and frame count."""
    try:
        import imageio
        import imageio_ffmpeg  # noqa: F401  (the ffmpeg binary imageio's writer needs)
    except ImportError as err:
        raise ValueError("writing .mp4 needs imageio and imageio-ffmpeg: "
                         "pip install -e '.[replay]'") from err
    n = 0
    with tempfile.TemporaryDirectory() as tmp:
        scratch = Path(tmp) / "replay.mp4"
        with imageio.get_writer(scratch, format="FFMPEG", mode="I", fps=fps) as writer:
            for frame in frames:
                writer.append_data(np.asarray(frame, np.uint8))
                n += 1
        if n == 0:
            raise ValueError("no frames to encode")
        return scratch.read_bytes(), n


def write_replay(path: str | Path, frames: Iterable[np.ndarray], fps: float = 10.0,
                 scale: float = 1.0) -> int:
    """Encode ``frames`` into ``path`` (``.gif`` or ``.mp4``, :data:`FORMATS`), atomically;
    returns the number of frames.  ``scale``: GIF only (:class:`GifEncoder`)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"output must end in one of {sorted(FORMATS)}, got {path.name!r}")
    if suffix == ".mp4":
        data, n = _mp4_bytes(frames, fps)
        atomic_write_bytes(path, data)
        return n
    encoder = GifEncoder(fps=fps, scale=scale)
    for frame in frames:
        encoder.add(frame)
    atomic_write_bytes(path, encoder.to_bytes())
    return len(encoder)
