"""The evaluation's opt-in separation observer: LoS severity (:mod:`.severity`) and NMAC events
(:mod:`.nmac`) of a batch of airspaces while it is flown.

:func:`marl_atc.evaluation.protocol.fly` runs one when asked (``track_separation=True``; the
evaluation CLI does, nothing else does by default).  It reads the simulator and never changes
it, so the simulation, training and every other caller of the core fly bit for bit as without
it.  Per step it looks at the pairs in C2 at the step's start or end only (every pair that can
touch the NMAC volume within a step is inside C2 at its start, :func:`~.nmac.nmac_reach_inside_c2`;
for an airspace where that does not hold, the pairs within reach are found from the distances),
rebuilds their flown track (:mod:`.flown_track`) and hands it to both logs — except for pairs
whose distances at the step's ends prove that the step can neither lower their event's minima nor
touch the NMAC volume (:func:`_may_matter`), most of the C2 pairs at any time.  Python loops run
over airspaces with events only, never over aircraft or pairs.

Order of calls: :meth:`SeparationLog.start` after ``reset``, then :meth:`~SeparationLog.before_step`
and :meth:`~SeparationLog.after_step` around every ``step``.  One episode per airspace (the
evaluation day); a step flown elsewhere (``ExternalFlight``) cannot be rebuilt and is refused by
``fly``.
"""

from __future__ import annotations

import numpy as np

from marl_atc.sim.core import BatchedAirspace, StepResult
from marl_atc.sim.pairs import triu

from .flown_track import FlownTrack
from .nmac import NMAC_HALF_HEIGHT_M, NMAC_RADIUS_M, NmacLog, nmac_reach_inside_c2
from .severity import SeverityLog

__all__ = ["SeparationLog"]


def _pair_geometry(sim: BatchedAirspace, b: np.ndarray, i: np.ndarray, j: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(rel [K, 3], hd_m [K], dz_abs_m [K])`` of the slot pairs ``(b, i, j)`` now, with the
    core's arithmetic (position of j minus i; ``sqrt(dx² + dy²)``)."""
    rel = np.stack([getattr(sim, c)[b, j] - getattr(sim, c)[b, i] for c in ("x_m", "y_m", "z_m")],
                   axis=-1)
    sq = rel[:, :2] * rel[:, :2]
    return rel, np.sqrt(sq[:, 0] + sq[:, 1]), np.abs(rel[:, 2])


def _c2_pairs(sim: BatchedAirspace) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(b, i, j)`` of the core's C2 pairs now, i < j (one scan of the sparse matrix)."""
    m = sim.n_slots
    f = np.flatnonzero(sim.in_c2)
    i, j = (f // m) % m, f % m
    up = i < j
    return f[up] // (m * m), i[up], j[up]


def _may_matter(air, ends: tuple[np.ndarray, ...], best: tuple[np.ndarray, np.ndarray]
                ) -> np.ndarray:
    """``[K]`` bool: pairs whose flown step may come closer than ``best`` = (their event's
    ``min_sep_m``, ``min_sep_norm`` so far, ``[K]``) or touch the NMAC volume, from
    ``ends`` = (hd0, dz0, hd1, dz1) ``[K]``: horizontal distance and |dz| (m) at the step's
    start and end.

    Along the step the relative position moves at most ``2·v_max·dt`` horizontally and
    ``2·v_max·sin(fpa)·dt`` vertically, so no instant is closer than ``(d0 + d1 − travel)/2``
    in either (the triangle inequality from both ends); the bound errs low, so a pair is only
    skipped when nothing in its step can count."""
    dt, v = air.decision_dt_s, air.speed_max_mps
    travel_h = 2.0 * v * dt + 1.0                         # a metre of slack for rounding
    travel_v = 2.0 * v * np.sin(np.radians(air.max_flight_path_angle_deg)) * dt + 1.0
    hd0, dz0, hd1, dz1 = ends
    hb = 0.5 * (hd0 + hd1 - travel_h)
    vb = 0.5 * (dz0 + dz1 - travel_v)
    nmac = (hb < NMAC_RADIUS_M) & (vb < NMAC_HALF_HEIGHT_M)
    closer = (hb < best[0]) | (np.maximum(hb / air.c2_radius_m, vb / air.c2_half_height_m)
                               < best[1])
    return nmac | closer


def _keys(b: np.ndarray, i: np.ndarray, j: np.ndarray, m: int) -> np.ndarray:
    """One integer per slot pair (for set operations between pair lists)."""
    return (b * m + i) * m + j


class SeparationLog:
    """LoS severity and NMAC events of the airspaces of ``sim`` (module docstring)."""

    def __init__(self, sim: BatchedAirspace) -> None:
        self.air = sim.config.airspace
        self.track = FlownTrack(self.air)
        self.severity = SeverityLog(sim.n_airspaces, self.air)
        self.nmac = NmacLog(sim.n_airspaces)
        self._c2_only = nmac_reach_inside_c2(self.air)

    def _now(self, sim: BatchedAirspace) -> np.ndarray:
        return sim.step_count * self.air.decision_dt_s

    def start(self, sim: BatchedAirspace) -> None:
        """Take note of the instant after ``reset``: every aircraft present has just entered,
        so every C2 pair is a new event."""
        b, i, j = _c2_pairs(sim)
        self._begin(sim, b, i, j, sim.present, self._now(sim))
        self.nmac.commit()

    def before_step(self, sim: BatchedAirspace) -> None:
        """Copy what the next step starts from."""
        self.track.before_step(sim)

    def _begin(self, sim: BatchedAirspace, b: np.ndarray, i: np.ndarray, j: np.ndarray,
               spawned: np.ndarray, now: np.ndarray) -> None:
        """Open the events of the C2 pairs ``(b, i, j)`` ``[K]`` that begin now; those with an
        aircraft that just entered the airspace (``spawned`` ``[B, M]``) may enter the NMAC
        volume by arriving inside it."""
        if b.size == 0:
            return
        rel, hd, dz = _pair_geometry(sim, b, i, j)
        ids_i, ids_j = sim.agent_id[b, i], sim.agent_id[b, j]
        self.severity.open(b, i, j, ids_i, ids_j, now[b], hd, dz)
        new = spawned[b, i] | spawned[b, j]
        self.nmac.arrived(b[new], i[new], j[new], ids_i[new], ids_j[new], rel[new], now[b[new]])

    def _reach_pairs(self, flew1: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(b, i, j)``, i < j: the pairs that flew the step (``flew1`` ``[B, M]``: the
        aircraft that did) and were within reach of the NMAC volume at its start, from the
        distances (for an airspace whose C2 does not contain that reach)."""
        air, dt = self.air, self.air.decision_dt_s
        pre = self.track.pre
        m = pre("x_m").shape[1]
        d = [pre(c)[:, None, :] - pre(c)[:, :, None] for c in ("x_m", "y_m", "z_m")]
        v = air.speed_max_mps
        vz = v * np.sin(np.radians(air.max_flight_path_angle_deg))
        near = (np.hypot(d[0], d[1]) < NMAC_RADIUS_M + 2 * v * dt) & \
            (np.abs(d[2]) < NMAC_HALF_HEIGHT_M + 2 * vz * dt)
        f1 = flew1[:, :m]
        return np.nonzero(near & f1[:, :, None] & f1[:, None, :] & triu(m))

    def after_step(self, sim: BatchedAirspace, res: StepResult) -> None:
        """Take note of the step just flown (``res``: its result) and of the instant it ends."""
        m = sim.n_slots
        now = self._now(sim)
        dt = self.air.decision_dt_s
        flew1 = res.was_present
        cb, ci, cj = _c2_pairs(sim)
        ob, oi, oj = self.severity.pairs()               # the C2 pairs of the step's start
        ckey, okey = _keys(cb, ci, cj, m), _keys(ob, oi, oj, m)
        begins = ~np.isin(ckey, okey)
        self._begin(sim, cb[begins], ci[begins], cj[begins], res.spawned, now)
        # the flown tracks of the events' pairs (going on, ending or beginning now), and of
        # any other pair that may touch the NMAC volume (none where C2 contains its reach)
        eb, ei, ej = self.severity.pairs()
        rows = np.flatnonzero(flew1[eb, ei] & flew1[eb, ej])
        b, i, j = eb[rows], ei[rows], ej[rows]
        if rows.size:
            # a pair whose aircraft left at the step's end has no core end state: rebuilt
            both = sim.present[b, i] & sim.present[b, j]
            pre = [self.track.pre(c) for c in ("x_m", "y_m", "z_m")]
            d0 = [p[b, j] - p[b, i] for p in pre]
            _, hd1, dz1 = _pair_geometry(sim, b, i, j)
            best = self.severity.minima(rows)
            keep = ~both | _may_matter(self.air, (np.hypot(d0[0], d0[1]), np.abs(d0[2]), hd1,
                                                  dz1), best)
            rows, b, i, j = rows[keep], b[keep], i[keep], j[keep]
        if not self._c2_only:
            rb, ri, rj = self._reach_pairs(flew1)
            other = ~np.isin(_keys(rb, ri, rj, m), _keys(b, i, j, m))
            b, i, j = (np.concatenate([a, r[other]]) for a, r in ((b, rb), (i, ri), (j, rj)))
        if b.size:
            rel = self.track.relative(sim, res, b, i, j)
            hd = np.hypot(rel[:rows.size, :, 0], rel[:rows.size, :, 1])
            self.severity.fold(rows, hd, np.abs(rel[:rows.size, :, 2]))
            ids = self.track.pre("agent_id")
            stay = sim.present[b, i] & sim.present[b, j]
            self.nmac.flown(b, i, j, ids[b, i], ids[b, j], rel, now[b] - dt,
                            self.track.times_s, stay)
        self.nmac.commit()
        # the events of the step's start whose pair is out of C2 now (or has left) end now
        ends = np.flatnonzero(~np.isin(okey, ckey))
        self.severity.close(ends, now[ob[ends]])
