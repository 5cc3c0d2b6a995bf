"""Encounter-family suite: controllers flown on multi-aircraft encounters unlike the training
traffic (issue 27, "off the training distribution").

Training spawns aircraft only in pairs on collision courses (:mod:`marl_atc.sim.traffic.draws`).
The families here put 2–6 aircraft into one encounter.  Every encounter is a list of aircraft
dicts in the scenario format of :mod:`marl_atc.sim.traffic.scenario` (keys ``t_s, x_m, y_m,
z_m, heading_deg, speed_mps, desired_alt_m, desired_speed_mps, desired_heading_deg, pair``;
each aircraft its own ``pair``), flown alone in an otherwise empty sector.

**Grids** (those of :class:`~marl_atc.sim.config.AirspaceConfig`): levels 6000–10000 m in steps
of 100 m, speeds 215–250 m/s in steps of 5 m/s, headings in steps of 5°.  Every entry lies
inside the 150 km circle (at least ``ENTRY_MARGIN_M`` inside).  Entry times are multiples of the
5 s decision step, so an aircraft enters exactly where and when it is placed.

**Desired states**, as the training pairs draw them unless a family says otherwise: desired
heading = heading + a grid offset in [−30°, +30°] (``TrafficConfig``'s
``desired_heading_offset_max_deg``), desired speed uniform on the speed grid, desired altitude
uniform on the level grid.

**Separation at entry.**  When an aircraft enters, every aircraft already there (flown straight
from its own entry) is at least ``ENTRY_SEP_H_M`` (20 km, twice the C2 radius) away
horizontally or ``ENTRY_SEP_Z_M`` (700 m, above the C2 half-height) vertically: no encounter
starts inside a loss of separation.  A draw that breaks a condition is thrown away whole and
drawn again (rejection sampling).

The families (:data:`FAMILIES`, in a fixed order that gives each its index):

* ``converge_2`` … ``converge_5``: n aircraft converging on one point P at one time T.  P is
  uniform in the disc of radius ``MEET_RADIUS_M`` (100 km), T uniform in [150, 450] s.  Headings
  are distinct grid headings, pairwise at least ``MIN_HEADING_SEP_DEG`` (20°) apart; speeds on
  the grid; all enter at t = 0 at ``P − v·T·(sin h, cos h)``, so straight flight at their speeds
  reaches P at T.  Levels: one level L (uniform on [6200, 9800] m), and with probability ½ every
  aircraft at L, otherwise each at L + a grid offset in [−200, +200] m (all within the C2
  height band of each other).  *Desired altitude = the aircraft's own entry level* (cruising
  traffic, unlike training's uniform draw, which would take most aircraft out of each other's
  level within a minute and leave no convergence to resolve); desired heading and speed as in
  training.
* ``level_change``: 2–4 aircraft converging on P at T as above; 1 … n−1 of them (the *changers*)
  climb or descend through the others' common level L.  The others enter at t = 0 at L and want
  to stay there.  Each changer enters at a decision instant ``t_s = T − τ`` with τ in
  [120, 195] s (τ ≤ T), at ``P − v·τ·(sin h, cos h)``, at ``L ∓ d`` and wants ``L ± d'`` (the
  other side of L), with d, d' ≥ 700 m.  d is set so that a climb or descent at the flight-plan
  pace (one 100 m step per 5 s decision step, after turning to its desired heading at one 5°
  step per decision step, as the nominal controller flies) passes L about at T:
  ``d ≈ 20 m/s · (τ − turn time)`` ± up to 300 m, within [700, 3300] m; d' is uniform on the
  grid between 700 m and the envelope's edge.
* ``random``: 3–6 aircraft at uniform positions in the sector (radius ``150 km − margin``), with
  uniform grid headings, speeds and levels, all entering at t = 0, desired states exactly as in
  training.  Each flies at least ``MIN_TIME_INSIDE_S`` (300 s) inside the circle flying
  straight, so that none leaves before it could reach its desired state.  At least one pair's
  straight-line closest point of approach within 300 s (``cpa_lookahead_s``, clipped to
  [0, 300] s as the core's predicted conflicts are) lies inside C2 (horizontal miss < 10 km,
  vertical < 600 m), with both aircraft still inside the circle then.

**Seeding.** Encounter k of the family with index f at suite seed s comes from its own
``SeedSequence([s, f, k])``: its first child gives the encounter's *flight seed* (the
simulator's seed for the uncontrollable rule's draws, ``fly(..., seeds=[flight_seed])``), its
second the generator ``default_rng`` of the draws.  An encounter never depends on how many
others are drawn, in which families, on how many draws were rejected before it, or on any
global seed.

**Flying.** :func:`fly_encounters` flies a controller on a list of encounters with
:func:`marl_atc.evaluation.protocol.fly`, many at once as airspaces of one simulator: its
config holds one scenario per airspace (``TrafficConfig.scenario``, see
:mod:`marl_atc.sim.traffic.scenario`), so airspace b replays encounter b, seeded with its
flight seed; ``batch_size=1`` flies each encounter alone in its own single-scenario config
(the reference the tests compare the batched path against).  An encounter ends when the
last aircraft has left the sector (> 150 km from its centre) or after ``step_limit`` decision
steps (default 600 = 3000 s, ample for the longest crossing).  :func:`summarise` pools the
records per controller × family.  ``eval/encounter_suite.py`` is the command line.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from marl_atc.sim.config import CPA_LOOKAHEAD_S, AirspaceConfig, SimConfig, TrafficConfig
from marl_atc.sim.core import OUTCOME_CRASH, OUTCOME_EXIT, OUTCOME_TRUNCATED

from .metrics import RunRecord, correct_exit_pct, crashes
from .protocol import fly
from .solvable import unavoidable_events

__all__ = ["ALL_FAMILIES", "DEFAULT_STEP_LIMIT", "ENCOUNTER_COLUMNS", "ENTRY_MARGIN_M",
           "ENTRY_SEP_H_M", "ENTRY_SEP_Z_M", "FAMILIES", "MEET_RADIUS_M", "MIN_HEADING_SEP_DEG",
           "MIN_TIME_INSIDE_S", "SUMMARY_COLUMNS", "Encounter", "EncounterRecord",
           "batch_config", "encounter_config", "encounter_record", "encounter_rows",
           "entry_separated", "fly_encounters", "generate_family", "generate_suite",
           "heading_unit", "inside_sector", "scenario_aircraft", "summarise", "summary_markdown"]

#: Entries lie at least this far inside the sector's circle (m).
ENTRY_MARGIN_M = 1000.0
#: Separation at entry: horizontally at least this (m) ...
ENTRY_SEP_H_M = 20_000.0
#: ... or vertically at least this (m) from every aircraft already present.
ENTRY_SEP_Z_M = 700.0
#: The meeting point P of the converging families lies within this radius (m).
MEET_RADIUS_M = 100_000.0
#: Meeting time T (s after t = 0) of the converging families: uniform in this range.
MEET_TIME_RANGE_S = (150.0, 450.0)
#: Headings of one converging encounter are pairwise at least this far apart (deg).
MIN_HEADING_SEP_DEG = 20.0
#: Warning time τ (s) of a level changer: it enters τ before reaching P.
CHANGER_LEAD_RANGE_S = (120.0, 195.0)
#: A level changer starts and ends at least this far (m) from the others' level.
CHANGER_MIN_OFFSET_M = 700.0
#: Every aircraft of ``random`` flies at least this long (s) inside the circle flying straight.
MIN_TIME_INSIDE_S = 300.0
#: Default step limit of one encounter (decision steps; 600 × 5 s = 3000 s).
DEFAULT_STEP_LIMIT = 600
#: Rejected draws of one encounter before giving up (a family whose conditions cannot be met).
MAX_TRIES = 100_000


@dataclass(frozen=True)
class Encounter:
    """One encounter of the suite.

    Attributes:
        family: its family name (:data:`FAMILIES`).
        index: k, its number within the family at this seed.
        seed: the suite seed it was drawn at.
        flight_seed: the simulator's seed when it is flown (``fly(..., [flight_seed])``).
        aircraft: the scenario, one dict per aircraft (scenario format, see module docstring).
        meet_x_m, meet_y_m, meet_t_s: P and T of a converging family (NaN for ``random``).
        changers: indices of the level changers (``level_change``; empty otherwise).
        conflict_pair: for ``random``, a pair whose straight-line CPA within 300 s is inside C2.
    """

    family: str
    index: int
    seed: int
    flight_seed: int
    aircraft: tuple[dict[str, float], ...]
    meet_x_m: float = math.nan
    meet_y_m: float = math.nan
    meet_t_s: float = math.nan
    changers: tuple[int, ...] = ()
    conflict_pair: tuple[int, int] | None = None

    def items(self) -> list[dict[str, float]]:
        """A fresh copy of the aircraft list (safe to edit or hand to ``traffic.scenario``)."""
        return [dict(a) for a in self.aircraft]


# ------------------------------------------------------------------ drawing helpers
def _grid(rng: np.random.Generator, low: float, high: float, step: float,
          size: int | None = None) -> np.ndarray:
    """Values uniform on the grid ``low, low + step, …, high`` (shape ``size``)."""
    count = int(round((high - low) / step)) + 1
    return low + step * rng.integers(0, count, size=size)


def heading_unit(heading_deg: np.ndarray) -> np.ndarray:
    """``[..., 2]`` (east, north) unit vectors of headings (0 = north, clockwise)."""
    h = np.deg2rad(heading_deg)
    return np.stack([np.sin(h), np.cos(h)], axis=-1)


def _desired(rng: np.random.Generator, heading_deg: np.ndarray, air: AirspaceConfig,
             traffic: TrafficConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Training's desired-state draws for headings ``[n]``: ``(alt_m, speed_mps, heading_deg)``
    each ``[n]`` (see :func:`marl_atc.sim.traffic.draws.draw_pairs`)."""
    n = heading_deg.shape[0]
    off = traffic.desired_heading_offset_max_deg
    d_h = np.mod(heading_deg + _grid(rng, -off, off, air.heading_step_deg, n), 360.0)
    d_s = _grid(rng, air.speed_min_mps, air.speed_max_mps, air.speed_step_mps, n)
    d_z = _grid(rng, air.alt_min_m, air.alt_max_m, air.alt_step_m, n)
    return d_z, d_s, d_h


def _headings_apart(rng: np.random.Generator, n: int, air: AirspaceConfig) -> np.ndarray | None:
    """``[n]`` distinct grid headings pairwise ≥ ``MIN_HEADING_SEP_DEG`` apart, or None."""
    h = _grid(rng, 0.0, 360.0 - air.heading_step_deg, air.heading_step_deg, n)
    diff = np.abs(np.mod(h[:, None] - h[None, :] + 180.0, 360.0) - 180.0)
    np.fill_diagonal(diff, 360.0)
    return h if diff.min() >= MIN_HEADING_SEP_DEG else None


def entry_separated(t_s: np.ndarray, pos_m: np.ndarray, heading_deg: np.ndarray,
                     speed_mps: np.ndarray) -> bool:
    """Whether every pair is ≥ ``ENTRY_SEP_H_M`` apart horizontally or ≥ ``ENTRY_SEP_Z_M``
    vertically at the later one's entry (straight flight).  ``pos_m`` ``[n, 3]``, others
    ``[n]``."""
    n = t_s.shape[0]
    u = heading_unit(heading_deg)
    for i in range(n):
        for j in range(i + 1, n):
            t = max(t_s[i], t_s[j])
            pi = pos_m[i, :2] + speed_mps[i] * (t - t_s[i]) * u[i]
            pj = pos_m[j, :2] + speed_mps[j] * (t - t_s[j]) * u[j]
            if (math.hypot(*(pi - pj)) < ENTRY_SEP_H_M
                    and abs(pos_m[i, 2] - pos_m[j, 2]) < ENTRY_SEP_Z_M):
                return False
    return True


def inside_sector(pos_xy_m: np.ndarray, air: AirspaceConfig) -> bool:
    """Whether every ``[n, 2]`` point lies ``ENTRY_MARGIN_M`` inside the circle."""
    return bool((np.hypot(pos_xy_m[:, 0], pos_xy_m[:, 1]) <= air.radius_m - ENTRY_MARGIN_M).all())


def scenario_aircraft(t_s, pos_m, heading_deg, speed_mps, d_z, d_s, d_h
                      ) -> tuple[dict[str, float], ...]:
    """The scenario dicts of ``[n]`` arrays (``pos_m`` ``[n, 3]``), ``pair`` = own index."""
    return tuple(dict(t_s=float(t_s[k]), x_m=float(pos_m[k, 0]), y_m=float(pos_m[k, 1]),
                      z_m=float(pos_m[k, 2]), heading_deg=float(heading_deg[k]),
                      speed_mps=float(speed_mps[k]), desired_alt_m=float(d_z[k]),
                      desired_speed_mps=float(d_s[k]), desired_heading_deg=float(d_h[k]),
                      pair=float(k))
                 for k in range(len(t_s)))


def _meeting(rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """P ``[2]`` uniform in the disc of radius ``MEET_RADIUS_M`` and T uniform in
    ``MEET_TIME_RANGE_S``."""
    r = MEET_RADIUS_M * math.sqrt(rng.uniform())
    a = rng.uniform(0.0, 2.0 * math.pi)
    return np.array([r * math.sin(a), r * math.cos(a)]), float(rng.uniform(*MEET_TIME_RANGE_S))


# ------------------------------------------------------------------ the families
def _converge(n: int) -> Callable[..., dict[str, Any] | None]:
    def draw(rng: np.random.Generator, air: AirspaceConfig,
             traffic: TrafficConfig) -> dict[str, Any] | None:
        p, t_meet = _meeting(rng)
        h = _headings_apart(rng, n, air)
        if h is None:
            return None
        v = _grid(rng, air.speed_min_mps, air.speed_max_mps, air.speed_step_mps, n)
        start = p - (v * t_meet)[:, None] * heading_unit(h)
        if not inside_sector(start, air):
            return None
        level = float(_grid(rng, air.alt_min_m + 2 * air.alt_step_m,
                            air.alt_max_m - 2 * air.alt_step_m, air.alt_step_m))
        z = np.full(n, level)
        if rng.uniform() >= 0.5:
            z = z + _grid(rng, -2 * air.alt_step_m, 2 * air.alt_step_m, air.alt_step_m, n)
        t_s = np.zeros(n)
        pos = np.column_stack([start, z])
        if not entry_separated(t_s, pos, h, v):
            return None
        _, d_s, d_h = _desired(rng, h, air, traffic)
        return dict(aircraft=scenario_aircraft(t_s, pos, h, v, z, d_s, d_h), meet_x_m=float(p[0]),
                    meet_y_m=float(p[1]), meet_t_s=t_meet)

    return draw


def _level_change(rng: np.random.Generator, air: AirspaceConfig,
                  traffic: TrafficConfig) -> dict[str, Any] | None:
    n = int(rng.integers(2, 5))
    n_change = int(rng.integers(1, n))
    p, t_meet = _meeting(rng)
    h = _headings_apart(rng, n, air)
    if h is None:
        return None
    v = _grid(rng, air.speed_min_mps, air.speed_max_mps, air.speed_step_mps, n)
    d_z, d_s, d_h = _desired(rng, h, air, traffic)
    dt = air.decision_dt_s
    changer = np.zeros(n, bool)
    changer[rng.permutation(n)[:n_change]] = True
    # Changers enter at a decision instant τ ≥ 120 s before P (training's minimum warning time).
    lead = rng.uniform(CHANGER_LEAD_RANGE_S[0], min(CHANGER_LEAD_RANGE_S[1], t_meet), n)
    t_s = np.where(changer, np.floor((t_meet - lead) / dt) * dt, 0.0)
    t_s = np.maximum(t_s, 0.0)
    fly_s = t_meet - t_s
    start = p - (v * fly_s)[:, None] * heading_unit(h)
    if not inside_sector(start, air):
        return None
    # The flight-plan pace: turn first (one heading step per decision step), then one level
    # step per decision step; d puts the crossing of L at about T.
    turn_s = np.abs(np.mod(d_h - h + 180.0, 360.0) - 180.0) / air.heading_step_deg * dt
    rate_mps = air.alt_step_m / dt
    span = air.alt_max_m - air.alt_min_m - CHANGER_MIN_OFFSET_M
    d = np.round(rate_mps * (fly_s - turn_s) / air.alt_step_m) * air.alt_step_m
    d = d + _grid(rng, -3 * air.alt_step_m, 3 * air.alt_step_m, air.alt_step_m, n)
    d = np.clip(d, CHANGER_MIN_OFFSET_M, span)
    climb = rng.uniform(size=n) < 0.5
    # L must leave room below climbers' entries (L − d) and descenders' targets (≥ 700 m
    # below L), and above descenders' entries (L + d) and climbers' targets.
    up, down = changer & climb, changer & ~climb
    lo = air.alt_min_m + max(float(d[up].max(initial=0.0)),
                             CHANGER_MIN_OFFSET_M if down.any() else 0.0)
    hi = air.alt_max_m - max(float(d[down].max(initial=0.0)),
                             CHANGER_MIN_OFFSET_M if up.any() else 0.0)
    if lo > hi:
        return None
    level = float(_grid(rng, lo, hi, air.alt_step_m))
    z = np.where(changer, np.where(climb, level - d, level + d), level)
    # each changer wants the other side of L, d' ≥ 700 m beyond it
    far = np.where(climb, air.alt_max_m - level, level - air.alt_min_m)
    d_far = np.array([float(_grid(rng, CHANGER_MIN_OFFSET_M, max(CHANGER_MIN_OFFSET_M, f),
                                  air.alt_step_m)) for f in far])
    d_z = np.where(changer, np.where(climb, level + d_far, level - d_far), level)
    pos = np.column_stack([start, z])
    if not entry_separated(t_s, pos, h, v):
        return None
    return dict(aircraft=scenario_aircraft(t_s, pos, h, v, d_z, d_s, d_h), meet_x_m=float(p[0]),
                meet_y_m=float(p[1]), meet_t_s=t_meet,
                changers=tuple(int(k) for k in np.flatnonzero(changer)))


def _random(rng: np.random.Generator, air: AirspaceConfig,
            traffic: TrafficConfig) -> dict[str, Any] | None:
    n = int(rng.integers(3, 7))
    r = (air.radius_m - ENTRY_MARGIN_M) * np.sqrt(rng.uniform(size=n))
    a = rng.uniform(0.0, 2.0 * math.pi, n)
    xy = np.column_stack([r * np.sin(a), r * np.cos(a)])
    h = _grid(rng, 0.0, 360.0 - air.heading_step_deg, air.heading_step_deg, n)
    v = _grid(rng, air.speed_min_mps, air.speed_max_mps, air.speed_step_mps, n)
    z = _grid(rng, air.alt_min_m, air.alt_max_m, air.alt_step_m, n)
    vel = v[:, None] * heading_unit(h)
    # time until each leaves the circle flying straight: |xy + vel·t| = R
    pv = np.einsum("nk,nk->n", xy, vel)
    inside_s = (-pv + np.sqrt(pv ** 2 - v ** 2 * (np.einsum("nk,nk->n", xy, xy)
                                                  - air.radius_m ** 2))) / v ** 2
    if inside_s.min() < MIN_TIME_INSIDE_S:
        return None
    t_s = np.zeros(n)
    pos = np.column_stack([xy, z])
    if not entry_separated(t_s, pos, h, v):
        return None
    # Straight-line CPA of every pair within the core's look-ahead, clipped to [0, 300] s.
    i, j = np.triu_indices(n, 1)
    rel_p, rel_v = xy[i] - xy[j], vel[i] - vel[j]
    vv = np.einsum("pk,pk->p", rel_v, rel_v)
    t_cpa = np.clip(-np.einsum("pk,pk->p", rel_p, rel_v) / np.where(vv > 0, vv, 1.0), 0.0,
                    CPA_LOOKAHEAD_S)
    miss = rel_p + t_cpa[:, None] * rel_v
    at_i, at_j = xy[i] + t_cpa[:, None] * vel[i], xy[j] + t_cpa[:, None] * vel[j]
    hit = ((np.hypot(miss[:, 0], miss[:, 1]) < air.c2_radius_m)
           & (np.abs(z[i] - z[j]) < air.c2_half_height_m)
           & (np.hypot(at_i[:, 0], at_i[:, 1]) < air.radius_m)
           & (np.hypot(at_j[:, 0], at_j[:, 1]) < air.radius_m))
    if not hit.any():
        return None
    first = int(np.flatnonzero(hit)[0])
    d_z, d_s, d_h = _desired(rng, h, air, traffic)
    return dict(aircraft=scenario_aircraft(t_s, pos, h, v, d_z, d_s, d_h),
                conflict_pair=(int(i[first]), int(j[first])))


#: Family name → draw ``(rng, air, traffic) -> fields or None`` (None: rejected, draw again).
#: The order is fixed: a family's index (its seed stream) is its position here.
FAMILIES: dict[str, Callable[..., dict[str, Any] | None]] = {
    **{f"converge_{n}": _converge(n) for n in range(2, 6)},
    "level_change": _level_change,
    "random": _random,
}


def _family_index(family: str) -> int:
    if family not in FAMILIES:
        raise ValueError(f"unknown encounter family {family!r}; valid: {list(FAMILIES)}")
    return list(FAMILIES).index(family)


def generate_family(family: str, n: int, seed: int = 0, air: AirspaceConfig | None = None,
                    traffic: TrafficConfig | None = None) -> list[Encounter]:
    """Encounters 0 … n−1 of ``family`` at suite ``seed`` (module docstring), each drawn from
    ``default_rng(SeedSequence([seed, family_index, k]))``.

    Raises ``ValueError`` for an unknown family or a negative ``n``.
    """
    index = _family_index(family)
    if n < 0:
        raise ValueError(f"the number of encounters must be >= 0, got {n}")
    air = air if air is not None else AirspaceConfig()
    traffic = traffic if traffic is not None else TrafficConfig()
    draw = FAMILIES[family]
    out = []
    for k in range(n):
        seq = np.random.SeedSequence([int(seed), index, k])
        # the flight seed first, from its own child, so it does not move with the rejections
        flight_seq, draw_seq = seq.spawn(2)
        rng = np.random.default_rng(draw_seq)
        for _ in range(MAX_TRIES):
            fields = draw(rng, air, traffic)
            if fields is not None:
                break
        else:
            raise RuntimeError(f"{family}: no encounter met the conditions in {MAX_TRIES} draws")
        out.append(Encounter(family=family, index=k, seed=int(seed),
                             flight_seed=int(flight_seq.generate_state(1)[0]), **fields))
    return out


def generate_suite(families: Sequence[str], n: int, seed: int = 0,
                   air: AirspaceConfig | None = None) -> list[Encounter]:
    """``n`` encounters of each of ``families`` (in that order) at ``seed``."""
    for family in families:
        _family_index(family)
    return [e for family in families for e in generate_family(family, n, seed, air)]


# ------------------------------------------------------------------ flying
def encounter_config(aircraft: Sequence[dict[str, float]],
                     step_limit: int = DEFAULT_STEP_LIMIT) -> SimConfig:
    """The ``SimConfig`` that replays ``aircraft`` (scenario traffic, ``step_limit`` decision
    steps, slots growing as needed); validated."""
    return _scenario_config([dict(a) for a in aircraft], step_limit)


def batch_config(encounters: Sequence[Encounter], step_limit: int) -> SimConfig:
    """The ``SimConfig`` whose airspace b replays ``encounters[b]`` (one scenario per airspace,
    :mod:`marl_atc.sim.traffic.scenario`), otherwise :func:`encounter_config`'s."""
    return _scenario_config([e.items() for e in encounters], step_limit)


def _scenario_config(scenario: list, step_limit: int) -> SimConfig:
    cfg = SimConfig()
    cfg.traffic.mode = "scenario"
    cfg.traffic.scenario = scenario
    cfg.traffic.step_limit = int(step_limit)
    cfg.grow_slots = True
    cfg.validate()
    return cfg


@dataclass
class EncounterRecord:
    """What one controller did in one encounter.

    ``run`` is the :class:`RunRecord` of the flight (its records, counters and LoS log); the
    other fields are its per-encounter figures (``correct_exit_pct``: the metric of that name,
    over the encounter's exited or crashed aircraft).
    """

    controller: str
    family: str
    index: int
    flight_seed: int
    n_aircraft: int
    los_events: int
    los_pairs: int
    unavoidable_los_events: int
    crash_events: int
    n_exited: int
    n_crashed: int
    n_truncated: int
    n_correct_exit: int
    correct_exit_pct: float
    duration_s: float
    run: RunRecord = field(repr=False)


def encounter_record(controller: str, enc: Encounter, run: RunRecord) -> EncounterRecord:
    """One controller's :class:`EncounterRecord` of encounter ``enc``, from its run."""
    out = run.records["outcome"]
    exited = out == OUTCOME_EXIT
    return EncounterRecord(
        controller=controller, family=enc.family, index=enc.index, flight_seed=enc.flight_seed,
        n_aircraft=len(enc.aircraft), los_events=int(run.los_events),
        los_pairs=int(run.los_pairs),
        unavoidable_los_events=int(unavoidable_events(run.los_log).sum())
        if run.los_log is not None else 0,
        crash_events=int(crashes(run)), n_exited=int(exited.sum()),
        n_crashed=int((out == OUTCOME_CRASH).sum()),
        n_truncated=int((out == OUTCOME_TRUNCATED).sum()),
        n_correct_exit=int((run.records["correct_exit"] & exited).sum()),
        correct_exit_pct=float(correct_exit_pct(run)), duration_s=float(run.duration_s), run=run)


def fly_encounters(policy, encounters: Sequence[Encounter], controller: str | None = None,
                   step_limit: int = DEFAULT_STEP_LIMIT, batch_size: int = 64,
                   progress: Callable[[int], object] | None = None) -> list[EncounterRecord]:
    """Fly ``policy`` (the :class:`~marl_atc.baselines.base.Policy` protocol) on every
    encounter; one :class:`EncounterRecord` per encounter, in order.

    ``batch_size`` encounters share one simulator (one airspace each, a per-airspace scenario);
    ``batch_size=1`` flies each alone (:func:`encounter_config`).  Deterministic policies give
    the same records either way (tested); a policy whose choices depend on the airspace's
    position in the batch (the planner's forks are seeded by fork index) may differ slightly.
    ``controller``: the name in the records (default ``policy.name``).  ``progress``: called
    with the number of encounters finished after each batch.
    """
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    if step_limit < 1:
        raise ValueError(f"step_limit must be >= 1, got {step_limit}")
    name = controller if controller is not None else str(getattr(policy, "name", policy))
    out: list[EncounterRecord] = []
    for lo in range(0, len(encounters), batch_size):
        chunk = list(encounters[lo:lo + batch_size])
        cfg = (encounter_config(chunk[0].aircraft, step_limit) if batch_size == 1
               else batch_config(chunk, step_limit))
        runs = fly(policy, cfg, [e.flight_seed for e in chunk], compute_nominal=False)
        out.extend(encounter_record(name, e, r) for e, r in zip(chunk, runs, strict=True))
        if progress is not None:
            progress(len(chunk))
    return out


# ------------------------------------------------------------------ tables
#: Columns of encounters.csv (one row per controller × encounter).
ENCOUNTER_COLUMNS = ("controller", "family", "index", "flight_seed", "n_aircraft", "los_events",
                     "los_pairs", "unavoidable_los_events", "crash_events", "n_exited",
                     "n_crashed", "n_truncated", "n_correct_exit", "correct_exit_pct",
                     "duration_s")

#: Columns of summary.csv (one row per controller × family, and per controller over all).
SUMMARY_COLUMNS = ("controller", "family", "encounters", "encounters_with_los",
                   "encounters_with_los_pct", "los_events", "unavoidable_los_events",
                   "crash_events", "encounters_with_crash", "aircraft", "n_truncated",
                   "correct_exit_pct")

#: The ``family`` value of the row pooling every family of a controller.
ALL_FAMILIES = "all"


def encounter_rows(records: Sequence[EncounterRecord]) -> list[dict[str, Any]]:
    """encounters.csv rows (``ENCOUNTER_COLUMNS``) of ``records``."""
    return [{c: getattr(r, c) for c in ENCOUNTER_COLUMNS} for r in records]


def _pooled(records: Sequence[EncounterRecord]) -> RunRecord:
    """One :class:`RunRecord` holding every aircraft of ``records`` (for the pooled metrics)."""
    return RunRecord(records=np.concatenate([r.run.records for r in records]),
                     duration_s=float(sum(r.duration_s for r in records)),
                     crash_events=sum(r.crash_events for r in records),
                     los_events=sum(r.los_events for r in records),
                     air=records[0].run.air)


def summarise(records: Sequence[EncounterRecord]) -> list[dict[str, Any]]:
    """summary.csv rows (``SUMMARY_COLUMNS``): per controller (in first-seen order) × family
    (first-seen order, then ``"all"``).

    ``encounters_with_los``: encounters with at least one loss of separation (C2 entry);
    ``los_events``, ``crash_events``: summed over the encounters; ``aircraft``: exited or
    crashed aircraft; ``correct_exit_pct``: the ``correct_exit_pct`` metric over all of them
    pooled (truncated aircraft excluded, as there).
    """
    controllers = list(dict.fromkeys(r.controller for r in records))
    families = list(dict.fromkeys(r.family for r in records))
    rows = []
    for c in controllers:
        for f in families + [ALL_FAMILIES]:
            sel = [r for r in records if r.controller == c and (f == ALL_FAMILIES or r.family == f)]
            if not sel:
                continue
            with_los = sum(r.los_events > 0 for r in sel)
            pooled = _pooled(sel)
            rows.append(dict(
                controller=c, family=f, encounters=len(sel), encounters_with_los=with_los,
                encounters_with_los_pct=100.0 * with_los / len(sel),
                los_events=sum(r.los_events for r in sel),
                unavoidable_los_events=sum(r.unavoidable_los_events for r in sel),
                crash_events=int(crashes(pooled)),
                encounters_with_crash=sum(r.crash_events > 0 for r in sel),
                aircraft=sum(r.n_exited + r.n_crashed for r in sel),
                n_truncated=sum(r.n_truncated for r in sel),
                correct_exit_pct=float(correct_exit_pct(pooled))))
    return rows


def summary_markdown(rows: Sequence[dict[str, Any]], meta: dict[str, Any]) -> str:
    """summary.md: ``meta`` as a list, then one table row per summary row."""
    lines = ["# Encounter-family suite", ""]
    lines += [f"- {k}: {v}" for k, v in meta.items()]
    lines += ["", "Families: see `marl_atc/evaluation/encounter_suite.py`.  Encounters with LoS: "
              "at least one loss of separation (C2 entry); LoS events and crashes summed over the "
              "encounters; % correct exit over the exited or crashed aircraft, pooled.", "",
              "| Controller | Family | Encounters | Encounters with LoS | % with LoS | LoS events "
              "| Unavoidable LoS | Crashes | Aircraft | % correct exit |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['controller']} | {r['family']} | {r['encounters']} | "
                     f"{r['encounters_with_los']} | {r['encounters_with_los_pct']:.1f} | "
                     f"{r['los_events']} | {r['unavoidable_los_events']} | {r['crash_events']} | "
                     f"{r['aircraft']} | {r['correct_exit_pct']:.1f} |")
    return "\n".join(lines) + "\n"
