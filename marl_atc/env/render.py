"""Radar-style rendering of one airspace with matplotlib (imported lazily, on first draw).

Left: top view (east/north, km) with the sector circle, each aircraft as a marker with a heading
vector (one minute of flight), a trail of where it was over the last ``TRAIL_S`` (fading with
age), a thinner green desired-heading hint, its C1 (dotted) and C2 (solid) rings, a label
(aircraft number, the tag of the action it was given in the step, :data:`ACTION_TAGS`; flight
level and speed) and crash marks.  Right: side view (east vs altitude) with each aircraft's C2
half-height and a hint toward its desired altitude.  Controllable aircraft are blue circles,
uncontrollable ones orange squares (rings, vectors and trails keep these colours); an aircraft
in loss of separation (inside another's C2) has a red marker and label and a thick red C2
circle, one in predicted conflict (the straight-line CPA within the lookahead intrudes on C2)
an amber marker and label.  The legend sits below the axes, outside the sector.

Labels are decluttered (:func:`place_labels`): each goes to the first of a few positions around
its aircraft (a near ring, then a farther one with a leader line) that overlaps no label placed
before it (aircraft in loss of separation first, then in conflict), inside its axes; a label
with no free position is dropped, and the number dropped is shown.
:meth:`AirspaceRenderer.set_view` zooms on a window of the sector.

Frames come from the env (``render()``: the live agents; loss of separation and conflicts
worked out here from the positions, :func:`alert_pairs`) or from the simulator itself
(:func:`frame_from_sim`: every present aircraft, with ``sim.in_c2``, ``sim.present_cpa()`` and
``sim.last_action``), which is what ``eval/replay.py`` draws.

``rgb_array`` draws on a pyplot-free Agg canvas (no global backend change, nothing to leak);
``human`` opens a pyplot figure and, under a non-interactive backend, just draws it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..sim.config import CPA_LOOKAHEAD_S, AirspaceConfig
from ..sim.dynamics import ACTION_NAMES
from ..sim.kinematics import horizontal_cpa, horizontal_velocity

_CONTROLLABLE = "tab:blue"
_UNCONTROLLABLE = "tab:orange"
_DESIRED = "tab:green"
_CRASH = "red"
_LOS = "red"
# Yellower than the uncontrollable orange (255, 127, 14), so that the two stay apart.
_CONFLICT = "#f5b800"
#: Every colour the renderer draws in (matplotlib names; text, axes and grid are black or grey),
#: for a replay's GIF palette (:mod:`marl_atc.evaluation.replay`).
COLOURS = ("black", _CONTROLLABLE, _UNCONTROLLABLE, _DESIRED, _CRASH, _CONFLICT)
# The env's AGENT_PREFIX (marl_atc.env.airspace), not imported: that module pulls in PettingZoo.
_AGENT_PREFIX = "aircraft_"
_TAG_OF_ACTION = {"no_action": "", "climb": "↑alt", "descend": "↓alt",
                  "speed_up": "+spd", "slow_down": "−spd", "turn_left": "←hdg",
                  "turn_right": "→hdg"}
#: Label tag of each action, by index (``marl_atc.sim.ACTION_NAMES``); empty for "no change",
#: so that a quiet sector reads quiet.  A renamed action fails here, at import.
ACTION_TAGS = tuple(_TAG_OF_ACTION[name] for name in ACTION_NAMES)
# Label font size (points) and the gaps between an aircraft and its label (pixels): the near
# ring first, then a farther one, whose labels get a leader line to their aircraft.
_LABEL_PT = 6.5
_LABEL_GAPS_PX = (5.0, 18.0)
# Half-size (pixels) of the box around each aircraft marker that labels avoid when they can.
_MARKER_HALF_PX = 6.0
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
    #: ``[N]`` int, the action each aircraft was given in the step that led to this instant
    #: (``sim.last_action``); None where unknown (no tags drawn).
    action: np.ndarray | None = None
    #: ``[K, 2]`` int, pairs ``i < j`` (indices into this frame's aircraft) inside each other's
    #: C2 now; None: :func:`alert_pairs` works them out from the positions.
    los_pairs: np.ndarray | None = None
    #: ``[K, 2]`` int, pairs ``i < j`` whose straight-line CPA within the lookahead predicts a
    #: C2 intrusion (LoS pairs may be among them); None: :func:`alert_pairs` computes them.
    conflict_pairs: np.ndarray | None = None


def _upper_pairs(pair: np.ndarray) -> np.ndarray:
    """``[K, 2]`` int ``(i, j)``, ``i < j``, of the True entries of ``pair [N, N]`` or its
    transpose (a pair counts once, whichever way round the input has it)."""
    i, j = np.nonzero(np.triu(pair | pair.T, k=1))
    return np.stack([i, j], axis=1).astype(np.int64)


def alert_pairs(frame: RenderFrame, air: AirspaceConfig,
                lookahead_s: float = CPA_LOOKAHEAD_S) -> tuple[np.ndarray, np.ndarray]:
    """``(los_pairs, conflict_pairs)``, each ``[K, 2]`` int (``i < j``) of ``frame``: its own
    where it has them (:func:`frame_from_sim`), else from its positions: inside C2 now
    (``|d_h| < R_C2`` and ``|dz| < H_C2``, the core's ``in_c2``), and a C2 intrusion at the
    horizontal straight-line CPA within ``lookahead_s`` (the core's ``kinematics.horizontal_cpa``,
    but with altitudes held: a frame has no vertical speeds)."""
    if frame.los_pairs is not None and frame.conflict_pairs is not None:
        return frame.los_pairs, frame.conflict_pairs
    dx = frame.x_m[None, :] - frame.x_m[:, None]          # [N, N]: j − i
    dy = frame.y_m[None, :] - frame.y_m[:, None]
    dz = np.abs(frame.z_m[None, :] - frame.z_m[:, None])
    vx, vy = horizontal_velocity(frame.speed_mps, frame.heading_deg)
    _, miss_h = horizontal_cpa(dx, dy, vx[None, :] - vx[:, None], vy[None, :] - vy[:, None],
                               lookahead_s)
    level = dz < air.c2_half_height_m
    los = (np.hypot(dx, dy) < air.c2_radius_m) & level
    pred = (miss_h < air.c2_radius_m) & level
    los_pairs = frame.los_pairs if frame.los_pairs is not None else _upper_pairs(los)
    conflict_pairs = (frame.conflict_pairs if frame.conflict_pairs is not None
                      else _upper_pairs(pred))
    return los_pairs, conflict_pairs


def alert_flags(n: int, los_pairs: np.ndarray, conflict_pairs: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """``(in_los, in_conflict)``, each ``[n]`` bool, of ``n`` aircraft: in some LoS pair; in
    some predicted-conflict pair and not in LoS (LoS is the stronger alert)."""
    in_los = np.zeros(n, bool)
    in_los[los_pairs.reshape(-1)] = True
    in_conflict = np.zeros(n, bool)
    in_conflict[conflict_pairs.reshape(-1)] = True
    return in_los, in_conflict & ~in_los


def frame_from_sim(sim, b: int = 0) -> RenderFrame:
    """The :class:`RenderFrame` of airspace ``b`` of a ``BatchedAirspace`` ``sim``, read from
    the simulator rather than from the env's live agents: every *present* aircraft (so the
    aircraft truncated at the step limit, which stay present, are drawn at the last step), in
    agent-id order, with

    * ``los_pairs`` from ``sim.in_c2 [B, M, M]`` (a pair counts if either side is inside the
      other's C2),
    * ``conflict_pairs`` from ``sim.present_cpa()`` (``PresentCPA.predicted [B_g, P, P]`` on
      ``view.slots``' present pairs: the core's straight-line CPA within
      ``config.cpa_lookahead_s``, the same prediction the reward and observations use),
    * ``action`` from ``sim.last_action [B, M]``, and the episode's crashes from its finished
      records (outcome crash, at their end position)."""
    from ..sim.records import OUTCOME_CRASH

    present = sim.present[b]
    slots = np.flatnonzero(present)
    slots = slots[np.argsort(sim.agent_id[b, slots], kind="stable")]
    index_of = np.full(sim.n_slots, -1, np.int64)      # slot -> index in this frame
    index_of[slots] = np.arange(slots.size)

    los = sim.in_c2[b][np.ix_(slots, slots)]
    pred = np.zeros((slots.size, slots.size), bool)
    for cpa in sim.present_cpa():
        group = cpa.view.slots
        rows = np.flatnonzero(group.airspaces == b)
        if rows.size == 0:
            continue
        g = rows[0]
        # pair_valid drops the padding entries and the self-pairs (a CPA of 0 m with itself).
        i, j = np.nonzero(cpa.predicted[g] & group.pair_valid()[g])
        pred[index_of[group.slots[g, i]], index_of[group.slots[g, j]]] = True

    def col(name: str) -> np.ndarray:
        return getattr(sim, name)[b, slots].astype(float)

    records = sim.finished_records(b)
    crashed = records[records["outcome"] == OUTCOME_CRASH]
    dt_s = sim.config.airspace.decision_dt_s
    return RenderFrame(
        names=[f"{_AGENT_PREFIX}{int(a)}" for a in sim.agent_id[b, slots]],
        x_m=col("x_m"), y_m=col("y_m"), z_m=col("z_m"), heading_deg=col("heading_deg"),
        speed_mps=col("speed_mps"), desired_alt_m=col("desired_alt_m"),
        desired_speed_mps=col("desired_speed_mps"), desired_heading_deg=col("desired_heading_deg"),
        controllable=sim.controllable[b, slots].astype(bool),
        crashes=[(f"{_AGENT_PREFIX}{int(r['agent_id'])}", float(r["end_x_m"]),
                  float(r["end_y_m"]), float(r["end_z_m"])) for r in crashed],
        time_s=int(sim.step_count[b]) * dt_s, step=int(sim.step_count[b]),
        n_spawned=int(sim.n_spawned[b]), n_exited=int(sim.n_exited[b]),
        n_crashed=int(sim.n_crashed[b]), n_conflicts=int(sim.los_events[b]),
        action=sim.last_action[b, slots].astype(np.int64),
        los_pairs=_upper_pairs(los), conflict_pairs=_upper_pairs(pred))


def _label_candidates(w: float, h: float, gaps: tuple[float, ...]) -> np.ndarray:
    """``[8·G, 2]`` lower-left corners, relative to the aircraft, of a ``w × h`` label box at
    each of the ``gaps`` from it, nearest first: the four diagonals (they leave the aircraft's
    own marker and the start of its vector clear), then right, left, above, below."""
    return np.concatenate([
        np.array([(g, g), (g, -g - h), (-g - w, g), (-g - w, -g - h), (g, -h / 2),
                  (-g - w, -h / 2), (-w / 2, g + 2), (-w / 2, -g - h - 2)]) for g in gaps])


def leader_end(offset_px: np.ndarray, size_px: np.ndarray) -> np.ndarray:
    """``[2]`` the point of a label box (lower-left ``offset_px``, ``size_px``, relative to its
    aircraft) nearest to the aircraft: where a leader line from the aircraft ends."""
    return np.clip(np.zeros(2), offset_px, offset_px + size_px)


def place_labels(anchors_px: np.ndarray, sizes_px: np.ndarray, order: np.ndarray | None = None,
                 bounds_px: tuple[float, float, float, float] | None = None,
                 gaps_px: tuple[float, ...] = _LABEL_GAPS_PX,
                 marker_half_px: float = _MARKER_HALF_PX
                 ) -> np.ndarray:
    """Greedy label declutter, in pixels (data coordinates through the axis transform, so that
    boxes and distances are those drawn).

    Args:
        anchors_px: ``[N, 2]`` the aircraft positions.
        sizes_px: ``[N, 2]`` each label's width and height.
        order: ``[N]`` int, the order to place them in (the first get the best spots; default
            index order).
        bounds_px: ``(x0, y0, x1, y1)`` a label must lie inside (its axes), or None.
        gaps_px: distances of a label box from its aircraft to try, nearest first (a label
            far from its aircraft wants a leader line: :func:`leader_end`).
        marker_half_px: half-size of the box around each aircraft that a label avoids if some
            position allows (else a label may cover another aircraft, never another label).

    Returns:
        ``[N, 2]`` the lower-left corner of each label box relative to its aircraft, NaN for a
        label that could not be placed without overlapping one placed before it (to drop).
    """
    anchors_px = np.asarray(anchors_px, float).reshape(-1, 2)
    sizes_px = np.asarray(sizes_px, float).reshape(-1, 2)
    n = anchors_px.shape[0]
    out = np.full((n, 2), np.nan)
    placed = np.zeros((0, 4))                          # [x0, y0, x1, y1] of the labels placed
    markers = np.concatenate([anchors_px - marker_half_px, anchors_px + marker_half_px], axis=1)
    for k in (np.arange(n) if order is None else np.asarray(order)):
        w, h = sizes_px[k]
        corners = anchors_px[k] + _label_candidates(w, h, gaps_px)
        boxes = np.concatenate([corners, corners + (w, h)], axis=1)      # [C, 4]
        ok = np.ones(len(boxes), bool)
        if bounds_px is not None:
            x0, y0, x1, y1 = bounds_px
            ok &= (boxes[:, 0] >= x0) & (boxes[:, 1] >= y0) & (boxes[:, 2] <= x1) \
                & (boxes[:, 3] <= y1)
        ok &= ~_overlaps(boxes, placed).any(axis=1)
        if not ok.any():
            continue
        others = np.delete(markers, k, axis=0)
        clear = ok & ~_overlaps(boxes, others).any(axis=1)
        c = int(np.argmax(clear)) if clear.any() else int(np.argmax(ok))
        out[k] = corners[c] - anchors_px[k]
        placed = np.concatenate([placed, boxes[c:c + 1]])
    return out


def _overlaps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``[A, B]`` bool: box ``a[i]`` and box ``b[j]`` (``[x0, y0, x1, y1]``) share area
    (boxes that only touch do not)."""
    return ((a[:, None, 0] < b[None, :, 2]) & (b[None, :, 0] < a[:, None, 2])
            & (a[:, None, 1] < b[None, :, 3]) & (b[None, :, 1] < a[:, None, 3]))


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
    """Draws :class:`RenderFrame` s; one figure per renderer, reused between frames.

    ``lookahead_s``: the CPA horizon of the conflicts worked out for frames that do not carry
    their own (:func:`alert_pairs`; the legend names it)."""

    def __init__(self, air: AirspaceConfig, mode: str, width_px: int = 1280,
                 height_px: int = 640, dpi: int = 100, fps: float = 10.0,
                 lookahead_s: float = CPA_LOOKAHEAD_S):
        if mode not in ("human", "rgb_array"):
            raise ValueError(f"render mode must be 'human' or 'rgb_array', got {mode!r}")
        self.air = air
        self.mode = mode
        self.fps = fps
        self.lookahead_s = float(lookahead_s)
        figsize = (width_px / dpi, height_px / dpi)
        if mode == "rgb_array":
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.fig = Figure(figsize=figsize, dpi=dpi)
            FigureCanvasAgg(self.fig)
        else:
            import matplotlib.pyplot as plt

            self.fig = plt.figure(figsize=figsize, dpi=dpi)
        # The bottom margin holds the axis labels and, below them, the legend: outside the
        # sector, so that it hides no traffic.
        grid = self.fig.add_gridspec(1, 2, width_ratios=(1.0, 1.25), wspace=0.15, left=0.06,
                                     right=0.98, bottom=0.15, top=0.9)
        self.ax_top = self.fig.add_subplot(grid[0])
        self.ax_side = self.fig.add_subplot(grid[1])
        #: ``(centre_km, half_width_km)`` of the zoomed window, or None (the whole sector).
        self.view: tuple[tuple[float, float], float] | None = None
        self._setup_axes()
        self._dynamic: list = []
        self._background = None
        # name -> [(time_s, x_km, y_km), ...] of the frames drawn within TRAIL_S
        self._trails: dict[str, list[tuple[float, float, float]]] = {}
        #: the label texts placed in the last frame (top view, side view), for checks
        self.labels_top: list = []
        self.labels_side: list = []
        #: labels dropped in the last frame for want of a free position (top view, side view)
        self.n_dropped_top = 0
        self.n_dropped_side = 0

    # ------------------------------------------------------------------ drawing
    def _setup_axes(self) -> None:
        """Static parts, drawn once: redrawing axes and ticks every frame costs more than the
        aircraft themselves."""
        from matplotlib.legend_handler import HandlerTuple
        from matplotlib.lines import Line2D
        from matplotlib.patches import Circle

        air = self.air
        r_km = air.radius_m / 1000.0
        ax = self.ax_top
        ax.add_patch(Circle((0, 0), r_km, fill=False, color="black", lw=1.5))
        ax.set_aspect("equal")
        ax.set_xlabel("east (km)")
        ax.set_ylabel("north (km)")
        ax.grid(True, alpha=0.25)

        ax = self.ax_side
        margin = 0.15 * (air.alt_max_m - air.alt_min_m)
        ax.set_ylim(air.alt_min_m - margin, air.alt_max_m + margin)
        for alt in (air.alt_min_m, air.alt_max_m):
            ax.axhline(alt, color="black", lw=0.8, ls="--", alpha=0.6)
        ax.set_xlabel("east (km)")
        ax.set_ylabel("altitude (m)")
        ax.grid(True, alpha=0.25)
        self._set_limits()

        # The LoS entry overlays the red marker and its C2 circle, as drawn.
        los = (Line2D([], [], color=_LOS, marker="o", ls="", ms=13, mfc="none", mew=1.8),
               Line2D([], [], color=_LOS, marker="o", ls="", mec="black", mew=0.4))
        handles = [
            Line2D([], [], color=_CONTROLLABLE, marker="o", ls="", mec="black", mew=0.4),
            Line2D([], [], color=_UNCONTROLLABLE, marker="s", ls="", mec="black", mew=0.4),
            los,
            Line2D([], [], color=_CONFLICT, marker="o", ls="", mec="black", mew=0.4),
            Line2D([], [], color=_DESIRED),
            Line2D([], [], color=_CONTROLLABLE, alpha=0.5),
            Line2D([], [], color=_CRASH, marker="x", ls="", mew=2),
        ]
        labels = ["controllable", "uncontrollable",
                  "loss of separation (red, C2 circle)",
                  f"predicted conflict (CPA < C2 within {self.lookahead_s:g} s)",
                  "desired heading / altitude", f"trail (last {TRAIL_S / 60:g} min)", "crash"]
        self.fig.legend(handles=handles, labels=labels, loc="lower center", ncol=len(labels),
                        fontsize=7.5, frameon=False, bbox_to_anchor=(0.5, 0.0),
                        handler_map={tuple: HandlerTuple(ndivide=1)}, columnspacing=1.2)

    def _set_limits(self) -> None:
        """Axis limits and titles of the current :attr:`view`."""
        r_km = self.air.radius_m / 1000.0
        if self.view is None:
            (cx, cy), half_x, half_y, half_side = (0.0, 0.0), 1.08 * r_km, 1.08 * r_km, \
                1.05 * r_km
            where = "top view"
        else:
            (cx, cy), half = self.view
            half_x = half_y = half_side = half
            where = f"top view, zoom ±{half:g} km on ({round(cx)}, {round(cy)}) km"
        self.ax_top.set_xlim(cx - half_x, cx + half_x)
        self.ax_top.set_ylim(cy - half_y, cy + half_y)
        self.ax_top.set_title(f"{where}\nrings: C2 solid, C1 dotted; labels: aircraft action, "
                              "FL speed", fontsize=8.5)
        self.ax_side.set_xlim(cx - half_side, cx + half_side)
        side = "side view" if self.view is None else "side view of the zoomed window"
        self.ax_side.set_title(f"{side}\ndashes: envelope; bars: C2 half-height",
                               fontsize=8.5)

    def set_view(self, centre_km: tuple[float, float] | None = None,
                 half_width_km: float | None = None) -> None:
        """Zoom the top view on ``centre_km ± half_width_km`` in east and north, and the side
        view on the same east range, with only the aircraft inside the window; no arguments:
        the whole sector again.  The static background is redrawn on the next frame."""
        if centre_km is None:
            self.view = None
        else:
            if half_width_km is None or not (np.isfinite(half_width_km) and half_width_km > 0):
                raise ValueError(f"half_width_km must be a positive number, got "
                                 f"{half_width_km!r}")
            self.view = ((float(centre_km[0]), float(centre_km[1])), float(half_width_km))
        self._set_limits()
        self._background = None

    def _in_view(self, x_km: np.ndarray, y_km: np.ndarray) -> np.ndarray:
        """``[N]`` bool: inside the zoomed window (all True without a zoom)."""
        if self.view is None:
            return np.ones(x_km.shape, bool)
        (cx, cy), half = self.view
        return (np.abs(x_km - cx) <= half) & (np.abs(y_km - cy) <= half)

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

    def _markers(self, ax, x: np.ndarray, y: np.ndarray, controllable: np.ndarray,
                 state_colours: np.ndarray, zorder: float) -> list:
        """Aircraft markers: circles (controllable), squares (uncontrollable), filled with the
        alert colour (:meth:`_alert_colours`), so that control and alert both read."""
        artists = []
        for shape, which in (("o", controllable), ("s", ~controllable)):
            if which.any():
                artists.append(ax.scatter(x[which], y[which], c=state_colours[which],
                                          marker=shape, s=28 if shape == "o" else 22,
                                          zorder=zorder, edgecolors="black", linewidths=0.4))
        return artists

    def _labels(self, ax, x: np.ndarray, y: np.ndarray, texts: list[str],
                colours: np.ndarray, bold: np.ndarray, priority: np.ndarray,
                shown: np.ndarray, fontsize: float) -> tuple[list, list, int]:
        """Decluttered labels (:func:`place_labels`) of the aircraft ``shown`` at data
        ``(x, y)``, placed in ``priority`` order (lower first); returns the texts placed, the
        leader lines of those placed on the far ring (a list of one collection, or empty) and
        the number dropped."""
        from matplotlib.collections import LineCollection

        idx = np.flatnonzero(shown)
        if idx.size == 0:
            return [], [], 0
        # Aspect-adjust the axes now: before the first draw its box (and so the data-to-pixel
        # transform) is not yet the one drawn.
        ax.apply_aspect()
        anchors = ax.transData.transform(np.stack([x[idx], y[idx]], axis=1))
        texts_drawn = [ax.annotate(texts[k], (x[k], y[k]), xytext=(0, 0),
                                   textcoords="offset pixels", ha="left", va="bottom",
                                   fontsize=fontsize, color=colours[k],
                                   fontweight="bold" if bold[k] else "normal", zorder=6)
                       for k in idx]
        sizes = np.array([t.get_window_extent().size for t in texts_drawn])
        bbox = ax.get_window_extent()
        order = np.lexsort((idx, priority[idx]))
        offsets = place_labels(anchors, sizes, order=order,
                               bounds_px=(bbox.x0, bbox.y0, bbox.x1, bbox.y1))
        placed, leaders, leader_colours = [], [], []
        to_data = ax.transData.inverted()
        for t, off, anchor, size, k in zip(texts_drawn, offsets, anchors, sizes, idx,
                                           strict=True):
            if np.isnan(off[0]):
                t.remove()
                continue
            t.xyann = (float(off[0]), float(off[1]))
            placed.append(t)
            end = leader_end(off, size)
            # Only labels of the far ring: a near one sits next to its aircraft already.
            if np.hypot(*end) > 2.0 * _LABEL_GAPS_PX[0]:
                leaders.append(to_data.transform(np.stack([anchor, anchor + end])))
                leader_colours.append(colours[k])
        lines = [ax.add_collection(LineCollection(leaders, colors=leader_colours, lw=0.6,
                                                  alpha=0.8, zorder=5))] if leaders else []
        return placed, lines, idx.size - len(placed)

    @staticmethod
    def _hidden_note(ax, n: int):
        """The count of dropped labels, in the axes' lower-left corner (outside the sector
        circle in the whole-sector view)."""
        return ax.text(0.01, 0.01, f"{n} label{'s' if n > 1 else ''} hidden (no free spot)",
                       transform=ax.transAxes, ha="left", va="bottom", fontsize=7,
                       color="black", zorder=7)

    def _alert_colours(self, f: RenderFrame, base: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(in_los, in_conflict, colours)``, each ``[N]``: the alert of each aircraft and the
        colour its marker and label take (red, amber, else its ``base`` colour)."""
        los_pairs, conflict_pairs = alert_pairs(f, self.air, self.lookahead_s)
        in_los, in_conflict = alert_flags(len(f.names), los_pairs, conflict_pairs)
        colours = np.where(in_los, _LOS, np.where(in_conflict, _CONFLICT, base))
        return in_los, in_conflict, colours

    def _draw_top(self, f: RenderFrame, in_los: np.ndarray, in_conflict: np.ndarray,
                  state_colours: np.ndarray) -> list:
        from matplotlib.collections import PatchCollection
        from matplotlib.patches import Circle

        ax, air = self.ax_top, self.air
        x, y = f.x_m / 1000.0, f.y_m / 1000.0
        colours = np.where(f.controllable, _CONTROLLABLE, _UNCONTROLLABLE)
        self._update_trails(f)
        artists: list = self._draw_trails(f, colours)
        self.labels_top, self.n_dropped_top = [], 0
        if f.names:
            for radius_m, style in ((air.c2_radius_m, {"lw": 0.9, "alpha": 0.8}),
                                    (air.c1_radius_m, {"lw": 0.6, "ls": ":", "alpha": 0.6})):
                rings = PatchCollection([Circle((xk, yk), radius_m / 1000.0)
                                         for xk, yk in zip(x, y, strict=True)],
                                        facecolors="none", edgecolors=colours, **style)
                artists.append(ax.add_collection(rings))
            if in_los.any():
                # The C2 circle of each aircraft in LoS, thick and red over its normal ring:
                # the other aircraft is inside it.
                artists.append(ax.add_collection(PatchCollection(
                    [Circle((x[k], y[k]), air.c2_radius_m / 1000.0)
                     for k in np.flatnonzero(in_los)],
                    facecolors="none", edgecolors=_LOS, lw=1.8, zorder=3.2)))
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
            artists += self._markers(ax, x, y, f.controllable, state_colours, zorder=4)
            texts = []
            for k, name in enumerate(f.names):
                fl = f.z_m[k] * _FEET_PER_M / 100.0
                tag = ACTION_TAGS[int(f.action[k])] if f.action is not None else ""
                head = f"{name.removeprefix(_AGENT_PREFIX)} {tag}".rstrip()
                texts.append(f"{head}\nFL{fl:03.0f} {f.speed_mps[k]:.0f} m/s")
            priority = np.where(in_los, 0, np.where(in_conflict, 1, 2))
            self.labels_top, leaders, self.n_dropped_top = self._labels(
                ax, x, y, texts, state_colours, in_los | in_conflict, priority,
                self._in_view(x, y), _LABEL_PT)
            artists += self.labels_top + leaders
            if self.n_dropped_top:
                artists.append(self._hidden_note(ax, self.n_dropped_top))
        if f.crashes:
            artists.append(ax.scatter([c[1] / 1000.0 for c in f.crashes],
                                      [c[2] / 1000.0 for c in f.crashes], marker="x", s=90,
                                      c=_CRASH, linewidths=2.0, zorder=5))
        return artists

    def _draw_side(self, f: RenderFrame, in_los: np.ndarray, in_conflict: np.ndarray,
                   state_colours: np.ndarray) -> list:
        ax, air = self.ax_side, self.air
        artists: list = []
        self.labels_side, self.n_dropped_side = [], 0
        x_all, y_all = f.x_m / 1000.0, f.y_m / 1000.0
        # Zoomed, the side view shows only the window's aircraft: one far north or south at the
        # same east would otherwise sit among them.
        keep = self._in_view(x_all, y_all)
        if keep.any():
            x, z = x_all[keep], f.z_m[keep]
            controllable = f.controllable[keep]
            colours = np.where(controllable, _CONTROLLABLE, _UNCONTROLLABLE)
            h_c2 = air.c2_half_height_m
            artists.append(ax.vlines(x, z - h_c2, z + h_c2, colors=colours, lw=0.8,
                                     alpha=0.6))
            artists.append(ax.vlines(x, z, f.desired_alt_m[keep], colors=_DESIRED,
                                     linestyles=":", lw=1.0))
            artists.append(ax.scatter(x, f.desired_alt_m[keep], marker="_", s=60, c=_DESIRED,
                                      zorder=2))
            artists += self._markers(ax, x, z, controllable, state_colours[keep], zorder=3)
            priority = np.where(in_los, 0, np.where(in_conflict, 1, 2))
            self.labels_side, leaders, self.n_dropped_side = self._labels(
                ax, x_all, f.z_m, [n.removeprefix(_AGENT_PREFIX) for n in f.names],
                state_colours, in_los | in_conflict, priority, keep, 7.0)
            artists += self.labels_side + leaders
            if self.n_dropped_side:
                artists.append(self._hidden_note(ax, self.n_dropped_side))
        # Crash marks too: only those inside the zoomed window.
        crashes = [c for c in f.crashes
                   if self._in_view(np.array(c[1] / 1000.0), np.array(c[2] / 1000.0))]
        if crashes:
            artists.append(ax.scatter([c[1] / 1000.0 for c in crashes],
                                      [c[3] for c in crashes], marker="x", s=90, c=_CRASH,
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
        self._dynamic = []
        hours, rem = divmod(int(round(frame.time_s)), 3600)
        minutes, seconds = divmod(rem, 60)
        n_unc = int(np.count_nonzero(~frame.controllable))
        base = np.where(frame.controllable, _CONTROLLABLE, _UNCONTROLLABLE)
        in_los, in_conflict, state_colours = self._alert_colours(frame, base)
        title = self.fig.text(
            0.5, 0.975,
            f"t = {hours:02d}:{minutes:02d}:{seconds:02d} (step {frame.step})   aircraft "
            f"{len(frame.names)} ({n_unc} uncontrollable)   entered {frame.n_spawned}   "
            f"exited {frame.n_exited}   crashed {frame.n_crashed}   C2 conflicts "
            f"{frame.n_conflicts}   now: {int(in_los.sum())} in LoS, "
            f"{int(in_conflict.sum())} in predicted conflict", ha="center", va="top",
            fontsize=10)
        self._dynamic = [title, *self._draw_top(frame, in_los, in_conflict, state_colours),
                         *self._draw_side(frame, in_los, in_conflict, state_colours)]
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
