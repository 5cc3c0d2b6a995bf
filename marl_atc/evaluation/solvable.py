"""The solvable limit: losses of separation that no controller could have avoided.

Each spawned pair is one potential conflict; it is *solved* when neither member ever enters
another aircraft's C2 (``metrics.conflicts_solved_pct``).  Some losses of separation cannot be
prevented by any controller: an aircraft that enters the airspace inside, or a few seconds from,
another aircraft's C2.  This module decides which, from the action limits of
:class:`~marl_atc.sim.config.AirspaceConfig` alone.

**The rule ("trapped at entry").**  Look at a pair of aircraft (i, j) at ``t0``, the first
decision instant at which both are in the airspace (the later one's entry: no controller can see
the pair, let alone act on it, earlier).  Fly both straight from their ``t0`` states (every
action finishes inside its step, so at decision instants the aircraft fly straight and level).
Whatever actions the two aircraft take from ``t0`` on, after ``s`` decision steps

* each is at most :func:`max_vertical_gain_m` ``V(s)`` above or below its altitude at ``t0``:
  ``s`` climb/descend actions of ``alt_step_m`` each, flown at most at
  ``speed_max_mps·sin(max_flight_path_angle_deg)``, so ``V(s) = s·min(alt_step_m,
  v_max·sin(fpa)·dt)`` (the bound is attained: 100 m per step with the docs/model.md values);
* each is at most :func:`max_horizontal_deviation_m` ``D(s)`` from its straight-line position:
  in step n its heading is at most ``min(n·heading_step_deg, n·max_turn_rate_dps·dt)`` off, its
  speed at most ``n·speed_step_mps`` off, and climbing costs at most ``v_max·(1 − cos fpa)`` of
  horizontal speed, so ``D(s) = dt·Σ_{n≤s} [2·v_max·sin(θ_n/2) + n·speed_step_mps +
  v_max·(1 − cos fpa)]`` (all three at once: an over-estimate, since one action per step
  changes one of them).

So if at some decision instant ``t0 + s·dt`` the straight-line horizontal distance is below
``R_C2 − 2·D(s)`` and the entry altitude difference below ``H_C2 − 2·V(s)``, the pair is inside
C2 at that instant under every action sequence: it is **trapped**, at the first such ``s``.  A
loss of separation (an entry of the pair into C2, as the core counts them) is **unavoidable**
when the pair was trapped and the loss began no later than the trapped instant.  A spawned pair
is **unsolvable** when one of its members had an unavoidable loss of separation (with anyone);
every other pair is solvable.

The vertical condition limits ``s`` to fewer than :func:`escape_steps` steps — the fewest steps
any action sequence needs to open a co-altitude pair to ``H_C2`` (3 with the model.md values: both
aircraft climbing/descending apart 100 m per step; a horizontal escape by turning 5° per step
needs :func:`horizontal_escape_steps` = 9 steps to move 10 km): a pair is only trapped when the
loss of separation is due within 10 s of the later entry, horizontally deep enough that turning
or speed changes within those 10 s cannot keep it out either (2·D(1) = 289 m, 2·D(2) = 847 m).

The bounds ignore the envelope (altitude and speed limits), assume both aircraft controllable
(an uncontrollable one could not move at all) and neglect exits, so they can only under-count
unavoidable losses: everything called unsolvable is, and a few unsolvable pairs may be counted
solvable.  ``solved ⊆ solvable`` holds by construction (an unsolvable pair had a loss of
separation).

Why not measure from the first state-based prediction of the conflict (the IPR prediction)?
For aircraft flying straight, the prediction is made at the later entry (or earlier than 300 s
before the closest approach, which leaves ample time); a first prediction later than that only
arises from a maneuver, i.e. from the controller itself, and a conflict a controller creates at
close range is not one that *no* controller could avoid.

:class:`ConflictLog` records, while a run is flown (:func:`marl_atc.evaluation.protocol.fly`),
every loss of separation with its onset, the pair's ``t0`` and its trapped instant; the metrics
``solvable_conflicts_pct`` and ``solved_of_solvable_pct`` read it.  It works on events only
(spawns, new losses of separation), never loops over aircraft in Python, and does not change the
simulation.
"""

from __future__ import annotations

import math

import numpy as np

from marl_atc.sim.config import AirspaceConfig
from marl_atc.sim.core import BatchedAirspace
from marl_atc.sim.kinematics import extrapolate, horizontal_velocity, pair_delta

__all__ = ["LOS_EVENT_DTYPE", "ConflictLog", "escape_steps", "horizontal_escape_steps",
           "max_horizontal_deviation_m", "max_vertical_gain_m", "trapped_step",
           "unavoidable_events"]

#: One loss of separation: the two aircraft (``agent_id``, i's slot below j's), the decision
#: instant it began, ``t0`` of the pair (both present) and the pair's trapped instant (NaN if
#: not trapped).
LOS_EVENT_DTYPE = np.dtype([("agent_i", np.int64), ("agent_j", np.int64), ("onset_s", np.float64),
                            ("pair_start_s", np.float64), ("trapped_s", np.float64)])

_EPS = 1e-9


def _vertical_rate_step_m(air: AirspaceConfig) -> float:
    """Most altitude one aircraft can change in one decision step."""
    fpa = math.radians(air.max_flight_path_angle_deg)
    return min(air.alt_step_m, air.speed_max_mps * math.sin(fpa) * air.decision_dt_s)


def max_vertical_gain_m(air: AirspaceConfig, steps: int) -> float:
    """Largest altitude change of one aircraft from its altitude at ``t0`` after ``steps``
    decision steps, over all action sequences: ``steps·min(alt_step_m, v_max·sin(fpa)·dt)``."""
    return steps * _vertical_rate_step_m(air)


def max_horizontal_deviation_m(air: AirspaceConfig, steps: int) -> float:
    """Upper bound on the distance of one aircraft from its straight-line position after
    ``steps`` decision steps, over all action sequences (module docstring)."""
    dt = air.decision_dt_s
    v = air.speed_max_mps
    climb_loss = v * (1.0 - math.cos(math.radians(air.max_flight_path_angle_deg)))
    per_turn = min(air.heading_step_deg, air.max_turn_rate_dps * dt)
    total = 0.0
    for n in range(1, steps + 1):
        theta = math.radians(min(n * per_turn, 180.0))
        total += dt * (2.0 * v * math.sin(theta / 2.0) + n * air.speed_step_mps + climb_loss)
    return total


def escape_steps(air: AirspaceConfig, dz0_m: float = 0.0) -> int:
    """Fewest decision steps any action sequence of two aircraft needs to open their vertical
    separation from ``|dz0_m|`` to ``c2_half_height_m`` (both climbing/descending apart at the
    limits); 0 when already separated.  3 with the model.md values (600 m at 2 × 100 m per step)."""
    need = air.c2_half_height_m - abs(dz0_m)
    if need <= 0:
        return 0
    return max(0, math.ceil(need / (2.0 * _vertical_rate_step_m(air)) - _EPS))


def horizontal_escape_steps(air: AirspaceConfig, max_steps: int = 10_000) -> int:
    """Fewest decision steps after which two aircraft can have moved ``c2_radius_m`` apart from
    their straight-line tracks (2·D(s) ≥ R_C2, the horizontal escape from a dead-centre
    encounter); 9 with the docs/model.md values.  ``max_steps`` if never."""
    for s in range(max_steps + 1):
        if 2.0 * max_horizontal_deviation_m(air, s) >= air.c2_radius_m:
            return s
    return max_steps


def _trap_limits(air: AirspaceConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(R_C2 − 2·D(s), H_C2 − 2·V(s))`` for ``s = 0 … escape_steps(air) − 1``."""
    steps = range(escape_steps(air))
    return (np.array([air.c2_radius_m - 2.0 * max_horizontal_deviation_m(air, s) for s in steps]),
            np.array([air.c2_half_height_m - 2.0 * max_vertical_gain_m(air, s) for s in steps]))


def _first_trapped(limits: tuple[np.ndarray, np.ndarray], dt: float, rel_xy: np.ndarray,
                   rel_vxy: np.ndarray, dz: np.ndarray) -> np.ndarray:
    h_lim, v_lim = limits
    out = np.full(dz.shape, -1, np.int64)
    for s in range(h_lim.size - 1, -1, -1):       # the last write is the first trapped step
        pos = extrapolate(rel_xy, rel_vxy, s * dt)
        trapped = (np.hypot(pos[..., 0], pos[..., 1]) < h_lim[s]) & (dz < v_lim[s])
        out[trapped] = s
    return out


def trapped_step(air: AirspaceConfig, rel_xy: np.ndarray, rel_vxy: np.ndarray,
                 dz0: np.ndarray) -> np.ndarray:
    """First decision step ``s ≥ 0`` (counted from ``t0``) at which a pair is inside C2 under
    every action sequence, or −1 if never (module docstring).

    ``rel_xy``, ``rel_vxy``: ``[..., 2]`` horizontal relative position (m) and velocity (m/s)
    of the pair at ``t0``; ``dz0``: ``[...]`` altitude difference at ``t0``.  Vectorised over
    pairs; only ``s < escape_steps(air)`` can qualify.
    """
    return _first_trapped(_trap_limits(air), air.decision_dt_s, np.asarray(rel_xy, float),
                          np.asarray(rel_vxy, float), np.abs(np.asarray(dz0, float)))


def unavoidable_events(log: np.ndarray) -> np.ndarray:
    """Bool per ``LOS_EVENT_DTYPE`` event: the pair was trapped and the loss of separation
    began no later than the trapped instant."""
    trapped = log["trapped_s"]
    return ~np.isnan(trapped) & (log["onset_s"] <= trapped + 1e-6)


class ConflictLog:
    """Every loss of separation of a batch of airspaces, as it happens (module docstring).

    Call :meth:`update` after ``reset`` and after every ``step``; :meth:`events` gives airspace
    b's ``LOS_EVENT_DTYPE`` array.  Work is done only at decision steps with newcomers (their
    pairs' ``t0`` and trapped instant) or new losses of separation (the core's ``los_events``
    counter moved): a diff of ``in_c2`` there.
    """

    def __init__(self, sim: BatchedAirspace) -> None:
        b, m = sim.n_airspaces, sim.n_slots
        self._ids = np.full((b, m), -1, np.int64)
        self._start = np.full((b, m, m), np.nan)    # t0 per slot pair (present pairs)
        self._trap = np.full((b, m, m), np.nan)     # trapped instant per slot pair
        self._c2 = np.zeros((b, m, m), bool)        # in_c2 at the previous update
        self._los = np.zeros(b, np.int64)
        self._spawned = np.zeros(b, np.int64)
        self._limits = _trap_limits(sim.config.airspace)
        self._events: list[list[np.ndarray]] = [[] for _ in range(b)]

    def _grow(self, m: int) -> None:
        old = self._ids.shape[1]
        pad2 = ((0, 0), (0, m - old))
        pad3 = ((0, 0), (0, m - old), (0, m - old))
        self._ids = np.pad(self._ids, pad2, constant_values=-1)
        self._start = np.pad(self._start, pad3, constant_values=np.nan)
        self._trap = np.pad(self._trap, pad3, constant_values=np.nan)

    def update(self, sim: BatchedAirspace) -> None:
        """Take note of the sim's current decision instant."""
        m = sim.n_slots
        if m != self._ids.shape[1]:
            self._grow(m)
        dt = sim.config.airspace.decision_dt_s
        if np.count_nonzero(sim.n_spawned != self._spawned):
            ids = sim.agent_id
            self._newcomers(sim, (ids != self._ids) & sim.present, sim.step_count * dt)
            self._ids = ids.copy()
            self._spawned = sim.n_spawned.copy()
        c2 = sim.in_c2
        if np.count_nonzero(sim.los_events != self._los):
            prev = self._c2
            if prev.shape != c2.shape:
                k = c2.shape[1] - prev.shape[1]
                prev = np.pad(prev, ((0, 0), (0, k), (0, k)))
            moved = np.flatnonzero(sim.los_events != self._los)
            self._new_losses(sim, moved, c2, prev, sim.step_count * dt)
            self._los = sim.los_events.copy()
        # in_c2 is a fresh array after every step: keeping a reference is a snapshot.
        self._c2 = c2

    def _newcomers(self, sim: BatchedAirspace, new: np.ndarray, now: np.ndarray) -> None:
        """``t0`` and trapped instant of every pair of a newcomer (both orientations)."""
        dt = sim.config.airspace.decision_dt_s
        bn, sn = np.nonzero(new)
        others = sim.present[bn]
        others[np.arange(bn.size), sn] = False
        k, j = np.nonzero(others)
        b, i = bn[k], sn[k]
        own, other = (b, i), (b, j)
        vx, vy = horizontal_velocity(sim.speed_mps, sim.heading_deg)
        rel = np.stack([pair_delta(sim.x_m, own, other), pair_delta(sim.y_m, own, other)],
                       axis=-1)
        rel_v = np.stack([pair_delta(vx, own, other), pair_delta(vy, own, other)], axis=-1)
        s = _first_trapped(self._limits, dt, rel, rel_v,
                           np.abs(pair_delta(sim.z_m, own, other)))
        t0 = now[b]
        trap = np.where(s >= 0, t0 + s * dt, np.nan)
        for a, c in ((i, j), (j, i)):
            self._start[b, a, c] = t0
            self._trap[b, a, c] = trap

    def _new_losses(self, sim: BatchedAirspace, moved: np.ndarray, c2: np.ndarray,
                    prev: np.ndarray, now: np.ndarray) -> None:
        k, i, j = np.nonzero(c2[moved] & ~prev[moved])
        up = i < j
        k, i, j = k[up], i[up], j[up]
        b = moved[k]
        ev = np.zeros(b.size, LOS_EVENT_DTYPE)
        ev["agent_i"] = sim.agent_id[b, i]
        ev["agent_j"] = sim.agent_id[b, j]
        ev["onset_s"] = now[b]
        ev["pair_start_s"] = self._start[b, i, j]
        ev["trapped_s"] = self._trap[b, i, j]
        cuts = np.flatnonzero(b[1:] != b[:-1]) + 1
        for lo, hi in zip([0, *cuts], [*cuts, b.size], strict=True):
            if hi > lo:
                self._events[int(b[lo])].append(ev[lo:hi])

    def events(self, b: int) -> np.ndarray:
        """``LOS_EVENT_DTYPE`` array of airspace ``b``'s losses of separation, in order."""
        parts = self._events[b]
        return np.concatenate(parts) if parts else np.zeros(0, LOS_EVENT_DTYPE)
