"""Radar-style rendering of one airspace with matplotlib (imported lazily, on first draw).

Left: top view (east/north, km) with the sector circle, each aircraft as a marker with a heading
vector (one minute of flight), a trail of where it was over the last ``TRAIL_S`` (fading with
age), a thinner green desired-heading hint, its C1 (dotted) and C2 (solid)
rings, a label ``aircraft_<k>`` + flight level and speed, and crash marks.  Right: side view
(east vs altitude) with each aircraft's C2 half-height and a hint toward its desired altitude.
Uncontrollable aircraft are drawn in orange, controllable ones in blue.

``rgb_array`` draws on a pyplot-free Agg canvas (no global backend change, nothing to leak);
``human`` opens a pyplot figure and, under a non-interactive backend, just draws it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..sim.config import AirspaceConfig

_CONTROLLABLE = "tab:blue"
_UNCONTROLLABLE = "tab:orange"
_DESIRED = "tab:green"
_CRASH = "red"
#: Every colour the renderer draws in (matplotlib names; text, axes and grid are black or grey),
#: for a replay's GIF palette (:mod:`marl_atc.evaluation.replay`).
COLOURS = ("black", _CONTROLLABLE, _UNCONTROLLABLE, _DESIRED, _CRASH)
_FEET_PER_M = 1.0 / 0.3048
# Heading vectors show where the aircraft will be in this many seconds.
_LEAD_TIME_S = 60.0
# Trails show where each aircraft was over this many seconds, fading with age (frames drawn
# within it; an aircraft's trail starts at its first drawn frame).
TRAIL_S = 120.0


@dataclass
class RenderFrame:
    """What the renderer needs of one instant, per live aircraft (SI units)."""

    names: list[str]
    x_m: np.ndarray
    y_m: np.ndarray
    z_m: np.ndarray
    heading_deg: np.ndarray
    speed_mps: np.ndarray
    desired_alt_m: np.ndarray
    desired_speed_mps: np.ndarray
    desired_heading_deg: np.ndarray
    controllable: np.ndarray
    #: ``(name, x_m, y_m, z_m)`` of every crash so far in the episode.
    crashes: list[tuple[str, float, float, float]] = field(default_factory=list)
    time_s: float = 0.0
    step: int = 0
    n_spawned: int = 0
    n_exited: int = 0
    n_crashed: int = 0
    n_conflicts: int = 0


def _is_interactive_backend() -> bool:
    import matplotlib

    backend = matplotlib.get_backend().lower()
    try:
        from matplotlib.backends import BackendFilter, backend_registry

        non_interactive = backend_registry.list_builtin(BackendFilter.NON_INTERACTIVE)
    except ImportError:  # matplotlib < 3.9
        from matplotlib import rcsetup

        non_interactive = [b.lower() for b in rcsetup.non_interactive_bk]
    return backend not in non_interactive and not backend.startswith("module://matplotlib_inline")


class AirspaceRenderer:
    """Draws :class:`RenderFrame` s; one figure per renderer, reused between frames."""

    def __init__(self, air: AirspaceConfig, mode: str, width_px: int = 1280,
                 height_px: int = 640, dpi: int = 100, fps: float = 10.0):
        if mode not in ("human", "rgb_array"):
            raise ValueError(f"render mode must be 'human' or 'rgb_array', got {mode!r}")
        self.air = air
        self.mode = mode
        self.fps = fps
        figsize = (width_px / dpi, height_px / dpi)
        if mode == "rgb_array":
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.fig = Figure(figsize=figsize, dpi=dpi)
            FigureCanvasAgg(self.fig)
        else:
            import matplotlib.pyplot as plt

            self.fig = plt.figure(figsize=figsize, dpi=dpi)
        grid = self.fig.add_gridspec(1, 2, width_ratios=(1.0, 1.25), wspace=0.15, left=0.06,
                                     right=0.98, bottom=0.09, top=0.88)
        self.ax_top = self.fig.add_subplot(grid[0])
        self.ax_side = self.fig.add_subplot(grid[1])
        self._setup_axes()
        self._dynamic: list = []
        self._background = None
        # name -> [(time_s, x_km, y_km), ...] of the frames drawn within TRAIL_S
        self._trails: dict[str, list[tuple[float, float, float]]] = {}

    # ------------------------------------------------------------------ drawing
    def _setup_axes(self) -> None:
        """Static parts, drawn once: redrawing axes and ticks every frame costs more than the
        aircraft themselves."""
        from matplotlib.lines import Line2D
        from matplotlib.patches import Circle

        air = self.air
        r_km = air.radius_m / 1000.0
        ax = self.ax_top
        ax.add_patch(Circle((0, 0), r_km, fill=False, color="black", lw=1.5))
        ax.set_xlim(-1.08 * r_km, 1.08 * r_km)
        ax.set_ylim(-1.08 * r_km, 1.08 * r_km)
        ax.set_aspect("equal")
        ax.set_xlabel("east (km)")
        ax.set_ylabel("north (km)")
        ax.set_title("top view (rings: C2 solid, C1 dotted)", fontsize=10)
        ax.grid(True, alpha=0.25)
        handles = [
            Line2D([], [], color=_CONTROLLABLE, marker="o", ls="", label="controllable"),
            Line2D([], [], color=_UNCONTROLLABLE, marker="o", ls="", label="uncontrollable"),
            Line2D([], [], color=_DESIRED, label="desired heading / altitude"),
            Line2D([], [], color=_CONTROLLABLE, alpha=0.5,
                   label=f"trail (last {TRAIL_S / 60:g} min)"),
            Line2D([], [], color=_CRASH, marker="x", ls="", mew=2, label="crash"),
        ]
        ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.8)

        ax = self.ax_side
        ax.set_xlim(-1.05 * r_km, 1.05 * r_km)
        margin = 0.15 * (air.alt_max_m - air.alt_min_m)
        ax.set_ylim(air.alt_min_m - margin, air.alt_max_m + margin)
        for alt in (air.alt_min_m, air.alt_max_m):
            ax.axhline(alt, color="black", lw=0.8, ls="--", alpha=0.6)
        ax.set_xlabel("east (km)")
        ax.set_ylabel("altitude (m)")
        ax.set_title("side view (dashes: envelope; bars: C2 half-height)", fontsize=10)
        ax.grid(True, alpha=0.25)

    def _update_trails(self, f: RenderFrame) -> None:
        """Add this frame's positions to the trails and drop what is older than ``TRAIL_S``,
        aircraft no longer drawn, and everything when time went back (a new episode)."""
        newest = max((pts[-1][0] for pts in self._trails.values()), default=-np.inf)
        if f.time_s < newest:
            self._trails = {}
        live = set(f.names)
        self._trails = {n: [p for p in pts if p[0] > f.time_s - TRAIL_S]
                        for n, pts in self._trails.items() if n in live}
        for k, name in enumerate(f.names):
            self._trails.setdefault(name, []).append(
                (f.time_s, float(f.x_m[k]) / 1000.0, float(f.y_m[k]) / 1000.0))

    def _draw_trails(self, f: RenderFrame, colours: np.ndarray) -> list:
        """Each aircraft's trail as line pieces in its colour, more transparent the older."""
        from matplotlib.collections import LineCollection
        from matplotlib.colors import to_rgba

        segments, rgba = [], []
        for k, name in enumerate(f.names):
            pts = self._trails.get(name, [])
            colour = to_rgba(colours[k])
            for (t0, x0, y0), (_, x1, y1) in zip(pts[:-1], pts[1:], strict=True):
                segments.append(((x0, y0), (x1, y1)))
                rgba.append((*colour[:3], 0.9 * (1.0 - (f.time_s - t0) / TRAIL_S)))
        if not segments:
            return []
        return [self.ax_top.add_collection(LineCollection(segments, colors=rgba, lw=1.2,
                                                          zorder=2))]

    def _draw_top(self, f: RenderFrame) -> list:
        from matplotlib.collections import PatchCollection
        from matplotlib.patches import Circle

        ax, air = self.ax_top, self.air
        x, y = f.x_m / 1000.0, f.y_m / 1000.0
        colours = np.where(f.controllable, _CONTROLLABLE, _UNCONTROLLABLE)
        self._update_trails(f)
        artists: list = self._draw_trails(f, colours)
        if f.names:
            for radius_m, style in ((air.c2_radius_m, {"lw": 0.9, "alpha": 0.8}),
                                    (air.c1_radius_m, {"lw": 0.6, "ls": ":", "alpha": 0.6})):
                rings = PatchCollection([Circle((xk, yk), radius_m / 1000.0)
                                         for xk, yk in zip(x, y, strict=True)],
                                        facecolors="none", edgecolors=colours, **style)
                artists.append(ax.add_collection(rings))
            h = np.deg2rad(f.heading_deg)
            lead_km = f.speed_mps * _LEAD_TIME_S / 1000.0
            artists.append(ax.quiver(x, y, lead_km * np.sin(h), lead_km * np.cos(h),
                                     color=colours, angles="xy", scale_units="xy", scale=1.0,
                                     width=0.004, zorder=3))
            hd = np.deg2rad(f.desired_heading_deg)
            # Longer and thinner than the heading vector, on top, so it shows even when the
            # two directions nearly agree.
            hint_km = 1.5 * lead_km
            artists.append(ax.quiver(x, y, hint_km * np.sin(hd), hint_km * np.cos(hd),
                                     color=_DESIRED, angles="xy", scale_units="xy", scale=1.0,
                                     width=0.002, alpha=0.9, zorder=3.5))
            artists.append(ax.scatter(x, y, c=colours, s=28, zorder=4, edgecolors="black",
                                      linewidths=0.4))
            for k, name in enumerate(f.names):
                fl = f.z_m[k] * _FEET_PER_M / 100.0
                # Alternate sides so that the two labels of a close pair do not overprint.
                dy = 6 if k % 2 == 0 else -18
                artists.append(ax.annotate(
                    f"{name}\nFL{fl:03.0f} {f.speed_mps[k]:.0f} m/s", (x[k], y[k]),
                    xytext=(6, dy), textcoords="offset points", fontsize=6.5,
                    color=colours[k]))
        if f.crashes:
            artists.append(ax.scatter([c[1] / 1000.0 for c in f.crashes],
                                      [c[2] / 1000.0 for c in f.crashes], marker="x", s=90,
                                      c=_CRASH, linewidths=2.0, zorder=5))
        return artists

    def _draw_side(self, f: RenderFrame) -> list:
        ax, air = self.ax_side, self.air
        artists: list = []
        if f.names:
            x = f.x_m / 1000.0
            colours = np.where(f.controllable, _CONTROLLABLE, _UNCONTROLLABLE)
            h_c2 = air.c2_half_height_m
            artists.append(ax.vlines(x, f.z_m - h_c2, f.z_m + h_c2, colors=colours, lw=0.8,
                                     alpha=0.6))
            artists.append(ax.vlines(x, f.z_m, f.desired_alt_m, colors=_DESIRED,
                                     linestyles=":", lw=1.0))
            artists.append(ax.scatter(x, f.desired_alt_m, marker="_", s=60, c=_DESIRED,
                                      zorder=2))
            artists.append(ax.scatter(x, f.z_m, c=colours, s=28, zorder=3, edgecolors="black",
                                      linewidths=0.4))
            for k, name in enumerate(f.names):
                artists.append(ax.annotate(
                    name.removeprefix("aircraft_"), (x[k], f.z_m[k]),
                    xytext=(4, 4 if k % 2 == 0 else -10), textcoords="offset points",
                    fontsize=7, color=colours[k]))
        if f.crashes:
            artists.append(ax.scatter([c[1] / 1000.0 for c in f.crashes],
                                      [c[3] for c in f.crashes], marker="x", s=90, c=_CRASH,
                                      linewidths=2.0, zorder=4))
        return artists

    def _blit(self) -> None:
        """Render the static background once, then only the dynamic artists on top of it:
        re-rendering ticks and labels would otherwise dominate the cost of a frame."""
        canvas = self.fig.canvas
        if self._background is None:
            for artist in self._dynamic:
                artist.set_visible(False)
            canvas.draw()
            self._background = canvas.copy_from_bbox(self.fig.bbox)
            for artist in self._dynamic:
                artist.set_visible(True)
        else:
            canvas.restore_region(self._background)
        renderer = canvas.get_renderer()
        for artist in self._dynamic:
            artist.draw(renderer)

    def draw(self, frame: RenderFrame) -> np.ndarray | None:
        """Draw one frame; ``rgb_array`` returns it as ``[H, W, 3]`` uint8, ``human`` None."""
        for artist in self._dynamic:
            artist.remove()
        hours, rem = divmod(int(round(frame.time_s)), 3600)
        minutes, seconds = divmod(rem, 60)
        n_unc = int(np.count_nonzero(~frame.controllable))
        title = self.fig.text(
            0.5, 0.965,
            f"t = {hours:02d}:{minutes:02d}:{seconds:02d} (step {frame.step})   aircraft "
            f"{len(frame.names)} ({n_unc} uncontrollable)   entered {frame.n_spawned}   "
            f"exited {frame.n_exited}   crashed {frame.n_crashed}   C2 conflicts "
            f"{frame.n_conflicts}", ha="center", va="top", fontsize=10)
        self._dynamic = [title, *self._draw_top(frame), *self._draw_side(frame)]
        if self.mode == "rgb_array":
            self._blit()
            return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()
        if _is_interactive_backend():
            import matplotlib.pyplot as plt

            # A window may be resized at any time, so no cached background here; pause()
            # refreshes the *active* figure, which need not be ours.
            plt.figure(self.fig.number)
            self.fig.canvas.draw_idle()
            plt.pause(1.0 / self.fps)
        else:
            self._blit()
        return None

    def close(self) -> None:
        """Release the figure (and its window in human mode)."""
        if self.mode == "human":
            import matplotlib.pyplot as plt

            plt.close(self.fig)
        self.fig = None
