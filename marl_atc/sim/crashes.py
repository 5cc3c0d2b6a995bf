"""Crash detection along one decision step (step 3 of
:meth:`~marl_atc.sim.core.BatchedAirspace.step`): segment CPA on every tick interval.

A pair crashes when its 3-D distance drops below ``crash_distance_m`` at the closest approach
of some ``tick_s`` interval of the flown step.  Only pairs close enough at the step's start to
meet within it are candidates (taken from the neighbour list of :mod:`marl_atc.sim.pairs`);
of those, pairs whose start and end distances prove that the sampled track cannot come within
``crash_distance_m`` are skipped before the track is sampled.

Wind (``WorldConfig``): the motion is the *air* track (:func:`~.dynamics.position_at`) and the
end positions ``x1, y1`` the ground track (air track + ``w·dt``).  The wind is uniform over an
airspace (its uniform field plus the airspace's one gust) and pairs never span airspaces, so both
aircraft of a pair drift by the same ``w·t`` at every instant of the step: their relative
position, the only thing the test reads, is the same on the air and on the ground track.  So
the sampled relative track is taken from the air track as it is (adding ``w·t`` to both ends
would cancel, up to rounding), and the skip test's ``r1`` from the ground end positions equals
the air-relative one; the bound ``(v_i + v_j)·dt`` on the relative travel holds unchanged.

Response (``WorldConfig.response_*``): the motion is a :class:`~.dynamics.ResponseMotion`,
sampled the same way (:func:`~.dynamics.position_at` evaluates either kind), and the travel
bound takes each aircraft's highest speed of the step (``max_speed_mps``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .constants import NEIGHBOUR_SKIN_M, StepConstants
from .dynamics import StepMotion, position_at
from .kinematics import segment_min_distance
from .pairs import Neighbours

if TYPE_CHECKING:
    from .config import AirspaceConfig
    from .state import SimState


class Crashes(NamedTuple):
    """The crashes of one step: ``crashed`` ``[B, M]`` bool, and the crashed pairs ``[K]`` as
    airspace ``b`` and slots ``i < j``, in ``(b, i, j)`` order."""

    crashed: np.ndarray
    b: np.ndarray
    i: np.ndarray
    j: np.ndarray


def crashes(sim: SimState, air: AirspaceConfig, c: StepConstants, nl: Neighbours | None,
            motion: StepMotion, acting: np.ndarray, x1: np.ndarray, y1: np.ndarray, z1: np.ndarray
            ) -> Crashes | None:
    """The aircraft of ``acting`` ``[B, M]`` whose 3-D distance to another drops below
    ``crash_distance_m`` during the step flown as ``motion`` from the current state of
    ``sim`` to the end positions ``x1, y1, z1`` ``[B, M]`` (m); None when there are none.
    Candidates come from the neighbour list ``nl`` of the step's start (the pair module's;
    with its geometry of that instant) when it covers the crash reach of the constants ``c``,
    else from the dense distances.

    A pair's relative position moves at most ``(v_i + v_j)`` m/s, so no point of the sampled
    polyline is closer than ``(|r0| + |r1| − (v_i + v_j)·dt)/2`` minus half a sample chord;
    pairs where that bound is at least ``crash_distance_m`` are not sampled."""
    m = sim.n_slots
    cand = _candidate_pairs(sim, c, nl)
    if cand is None:
        return None
    fi, fj, r0 = cand
    af = acting.reshape(-1)
    keep = af[fi] & af[fj]
    n_sub = max(1, int(np.ceil(air.decision_dt_s / air.tick_s - 1e-9)))
    if np.count_nonzero(keep):
        keep &= _may_touch(air, motion, x1, y1, z1, fi, fj, r0, n_sub)
    if not np.count_nonzero(keep):
        return None
    fi, fj = fi[keep], fj[keep]
    hit = _sampled_hits(air, motion, fi, fj, n_sub)
    if not np.count_nonzero(hit):
        return None
    crashed = np.zeros(acting.shape, bool)
    bs = fi[hit] // m
    is_, js = fi[hit] - bs * m, fj[hit] - bs * m
    crashed[bs, is_] = True
    crashed[bs, js] = True
    return Crashes(crashed, bs, is_, js)


def _candidate_pairs(sim: SimState, c: StepConstants, nl: Neighbours | None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The pairs ``i < j`` close enough at the step's start to meet within it: their flat
    slot indices ``fi, fj`` (``b·M + slot``) and start distances ``r0`` (m), each ``[K]``, in
    ``(b, i, j)`` order; None when the neighbour list proves there are none."""
    m = sim.n_slots
    # The list only holds the pairs within its build reach less the skin the aircraft may have
    # flown since, so it answers for a crash reach no larger than that.
    if (nl is not None and nl.hd is not None and nl.key[0] == m
            and c.reach_h <= nl.key[1] - NEIGHBOUR_SKIN_M):
        near = nl.hd < c.reach_h0
        if not np.count_nonzero(near):
            return None
        near &= nl.dz < c.reach_v0
        near &= nl.upper
        e = near.nonzero()[0]
        e = e[np.argsort(nl.f[e], kind="stable")]    # (b, i, j) order, as np.nonzero
        fi, fj = nl.row[e], nl.col[e]
        r0 = np.sqrt(nl.hd[e] ** 2 + nl.dz[e] ** 2)
        return fi, fj, r0
    # no list yet, or a reconfigured reach: the dense original
    hd, dz = sim.hdist_m, sim.dz_abs_m
    bs, is_, js = np.nonzero((hd < c.reach_h) & (dz < c.reach_v))
    up = is_ < js
    bs, is_, js = bs[up], is_[up], js[up]
    fi, fj = bs * m + is_, bs * m + js
    r0 = np.sqrt(hd[bs, is_, js] ** 2 + dz[bs, is_, js] ** 2)
    return fi, fj, r0


def _may_touch(air: AirspaceConfig, motion: StepMotion, x1: np.ndarray, y1: np.ndarray,
               z1: np.ndarray, fi: np.ndarray, fj: np.ndarray, r0: np.ndarray, n_sub: int
               ) -> np.ndarray:
    """``[K]`` bool: the candidate pairs ``fi, fj`` (start distance ``r0`` ``[K]``, end
    positions ``x1, y1, z1`` ``[B, M]``) whose sampled track may come within
    ``crash_distance_m`` (the bound of :func:`crashes`; sampling only these is the cost
    saved)."""
    dt = air.decision_dt_s
    x1f, y1f, z1f = x1.reshape(-1), y1.reshape(-1), z1.reshape(-1)
    r1 = np.sqrt((x1f[fj] - x1f[fi]) ** 2 + (y1f[fj] - y1f[fi]) ** 2
                 + (z1f[fj] - z1f[fi]) ** 2)
    vf = motion.max_speed_mps.reshape(-1)
    # airspeeds bound the *relative* travel under wind too (both drift by the same w·dt)
    travel = (vf[fi] + vf[fj]) * dt
    # a metre of slack: the bound only decides what to skip, so erring low is always safe
    bound = 0.5 * (r0 + r1 - travel) - 0.5 * travel / n_sub - 1.0
    return bound < air.crash_distance_m


def _sampled_hits(air: AirspaceConfig, motion: StepMotion, fi: np.ndarray, fj: np.ndarray,
                  n_sub: int) -> np.ndarray:
    """``[K]`` bool: the pairs ``fi, fj`` ``[K]`` whose tracks, sampled at the ``n_sub + 1``
    tick instants of the step and joined by straight segments, come within
    ``crash_distance_m`` (segment CPA, so a fast pass between two ticks is not missed)."""
    n_pairs = fi.size
    t = np.linspace(0.0, air.decision_dt_s, n_sub + 1)
    # both aircraft of every pair in one position_at call: the i ends first, then the j ends
    both = np.concatenate([fi, fj])
    sub = type(motion)(**{k: getattr(motion, k).reshape(-1)[both][:, None]
                          for k in motion.__dataclass_fields__})
    x, y, z, _ = position_at(sub, t[None, :], air)
    track = np.stack([x, y, z], axis=-1)       # [2·n_pairs, n_sub + 1, 3] (m)
    # the relative track: the same on the ground as in the air (a uniform wind displaces both
    # aircraft of a pair by the same w·t; module docstring)
    rel = track[n_pairs:] - track[:n_pairs]
    d_min = segment_min_distance(rel[:, :-1], rel[:, 1:]).min(axis=1)
    return d_min < air.crash_distance_m


def note_crashes(sim: SimState, hits: Crashes) -> SimState:
    """Write each crashed aircraft's partner into ``crash_with`` and count the crashes per
    airspace in ``crash_events``; returns ``sim``."""
    bs, is_, js = hits.b, hits.i, hits.j
    sim.crash_with[bs, is_] = sim.agent_id[bs, js]
    sim.crash_with[bs, js] = sim.agent_id[bs, is_]
    np.add.at(sim.crash_events, bs, 1)
    return sim
