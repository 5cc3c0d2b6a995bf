"""Stress suite: the CD&R literature's synthetic stress geometries and a differential
cross-entropy search for failure cases (issue 28, item 4).

**Geometries** (:data:`FAMILIES`, in a fixed order that gives each its index).  Every case is a
list of aircraft dicts in the scenario format of :mod:`marl_atc.sim.traffic.scenario` (as in
:mod:`.encounter_suite`, whose helpers build and check them), flown alone in an otherwise empty
sector of radius 150 km.  ``size`` N is the total number of aircraft.  Speeds and levels lie on
the action grids; the *desired state is the entry state* (cruising traffic: any manoeuvre is a
resolution, and a correct exit means the aircraft got back to its entry heading, level and
speed), except the level changers of ``circle_level``.  Every entry lies at least
``ENTRY_MARGIN_M`` inside the circle, and no case starts inside a loss of separation (the
encounter suite's entry-separation rule: ≥ 20 km horizontally or ≥ 700 m vertically from every
aircraft already present, straight flight).  A size that cannot meet those raises
``ValueError``: every variant fits for N ≤ 33 (``circle``), N ≤ 26 (``wall``), every N tried
up to 60 (``trail_crossing``), and for ``circle_level`` N = 2–13, 15–17, 19–21, 24, 25 (at the
other sizes, the circle's wrap-around puts two changers going the same way next to each
other, entering at one level closer than 20 km).

* ``circle`` — the "super conflict" of the CD&R literature: N aircraft evenly spaced on a
  circle of radius r = v·T around the conflict point P, all at level L and speed v, all
  flying through P, where they arrive together at T.
  Bearings ``b_k = rot + 360°·k/N``, heading ``b_k + 180°`` (not rounded to the 5° grid, so
  that the spacing stays even for every N; the desired heading is the entry heading, which the
  ±5° heading actions can always return to).
* ``wall`` — two opposing fronts: ceil(N/2) aircraft abreast on a line D = v·T before P
  heading ``rot``, floor(N/2) on the line D beyond P heading ``rot + 180°``; abreast spacing
  ``WALL_SPACING_M`` (21 km: just above the entry separation, so a 10 km dodge sideways meets
  the neighbour).  The fronts are aligned: every aircraft of front B meets one of A head-on at
  T (with an odd N, B flies on the tracks of A's first floor(N/2) and A's last has no
  opposite).
* ``trail_crossing`` — two in-trail streams of ceil(N/2) and floor(N/2) aircraft crossing at
  P at ``crossing_deg`` (90° for the canonical case); within a stream the aircraft enter one
  after another at the same entry point, ``trail_s`` apart (the 5 s multiple at or above
  ``TRAIL_SPACING_M`` / v), so that aircraft k of each stream reaches P at ``T + k·trail_s``,
  together with aircraft k of the other stream.
* ``circle_level`` — the circle with half of it changing level through L: the even-indexed
  aircraft are the circle's, level at L; the odd-indexed ones (the changers, alternately
  climbing and descending) enter later, at ``t = T − CHANGER_LEAD_S`` (100 s) on their radial
  (``v·CHANGER_LEAD_S`` from P), at ``L ∓ CHANGER_OFFSET_M`` (2000 m), and want
  ``L ± CHANGER_OFFSET_M``: at the flight-plan pace (one 100 m step per 5 s decision step)
  they cross L at P at T (about half a second late: a climb's path angle costs ground speed).
  L is 8000 m (the envelope's middle, which the ±2000 m needs).

**Cases and variants.**  Variant 0 of a (family, size) is the canonical case: P at the centre,
rotation 0, v = 230 m/s, L = 8000 m, the family's T (:data:`CANONICAL_T_S`).  Variant k ≥ 1 is
drawn from ``default_rng`` of the second child of ``SeedSequence([seed, family_index, size,
k])`` (the first child gives the flight seed, as in the encounter suite): rotation uniform, v
uniform on the speed grid, L uniform on the level grid in [6500, 9500] m (8000 m for
``circle_level``), P uniform in the disc of radius ``VARIANT_OFFSET_M`` (25 km), and for
``trail_crossing`` a crossing angle uniform on the 5° grid in [45°, 135°].  T is then the
family's T or, where the entries would not fit inside the circle, the largest multiple of 5 s
that fits.

**Flying.**  :func:`fly_cases` flies each controller on all cases as one batch (one airspace
per case, a per-airspace scenario, the encounter suite's configs and records), and returns per
case × controller: crashes, LoS events, LoS pairs, exits, % correct exits, extra manoeuvres
and the closest approach (:class:`StressRecord`).  Batching does not change a deterministic
controller's flights (``tests/test_stress.py``).

**Differential search.**  :func:`cross_entropy_search` is a plain cross-entropy method over
the unit cube (Gaussian per coordinate, clipped to [0, 1]; elites = the best
``ceil(elite_frac · population)``; mean and standard deviation smoothed toward the elites').
:func:`differential_search` runs it over converging encounters decoded by
:func:`decode_search_case` from :data:`SEARCH_DIM` coordinates (3–6 aircraft, their approach
bearings, arrival-time offsets, level offsets and speeds around a conflict point P and time T)
and maximises ``score = LoS_events(A) − LoS_events(B)`` (plus a closest-approach tie-breaker
under ±0.3, :func:`differential_score`): positive where A loses separation more often than
B.  ``differential_search(A, B)`` finds cases bad for A; swap the arguments
for the reverse.  Deterministic for a seed (the sampling uses only its own generator; each
candidate's flight seed comes from ``SeedSequence([seed, stream, iteration, index])``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from marl_atc.sim.config import AirspaceConfig

from .encounter_suite import (
    DEFAULT_STEP_LIMIT,
    ENTRY_MARGIN_M,
    Encounter,
    batch_config,
    encounter_config,
    encounter_record,
    entry_separated,
    heading_unit,
    inside_sector,
    scenario_aircraft,
)
from .metrics import RunRecord, avg_extra_maneuvers
from .protocol import fly

__all__ = ["CANONICAL_T_S", "CASE_COLUMNS", "CHANGER_LEAD_S", "CHANGER_OFFSET_M", "FAMILIES",
           "SEARCH_DIM", "SEARCH_FAMILY", "SUMMARY_COLUMNS", "TIE_CLIP", "TIE_WEIGHT",
           "TRAIL_SPACING_M", "VARIANT_OFFSET_M", "WALL_SPACING_M", "CEMResult", "SearchCase",
           "SearchResult", "StressCase", "StressRecord", "case_rows", "cross_entropy_search",
           "decode_search_case", "differential_score", "differential_search", "fly_cases",
           "compact_markdown", "generate_case", "generate_cases", "summarise",
           "summary_markdown"]

#: Family → T (s): when the canonical case's aircraft reach the conflict point P.
CANONICAL_T_S = {"circle": 480.0, "wall": 400.0, "trail_crossing": 300.0, "circle_level": 480.0}
#: Canonical speed (m/s) and level (m).
CANONICAL_SPEED_MPS = 230.0
CANONICAL_LEVEL_M = 8000.0
#: Abreast spacing of a wall's front (m).
WALL_SPACING_M = 21_000.0
#: Minimum along-track spacing of an in-trail stream (m).
TRAIL_SPACING_M = 25_000.0
#: A ``circle_level`` changer enters this long (s) before reaching P ...
CHANGER_LEAD_S = 100.0
#: ... this far (m) below or above L, and wants to end this far on the other side.
CHANGER_OFFSET_M = 2000.0
#: Variants k ≥ 1: P uniform in the disc of this radius (m).
VARIANT_OFFSET_M = 25_000.0
#: Variants k ≥ 1: level range (m) of L.
VARIANT_LEVEL_RANGE_M = (6500.0, 9500.0)
#: Variants k ≥ 1 of ``trail_crossing``: crossing-angle range (deg).
VARIANT_CROSSING_RANGE_DEG = (45.0, 135.0)


@dataclass(frozen=True)
class StressCase:
    """One case of the suite (a stress geometry or a search candidate).

    Attributes:
        family: its family (:data:`FAMILIES`, or :data:`SEARCH_FAMILY`).
        size: N, its number of aircraft.
        variant: 0 canonical, k ≥ 1 drawn (module docstring); for a search case its rank.
        seed: the suite (or search) seed it was made at.
        flight_seed: the simulator's seed when it is flown.
        aircraft: the scenario, one dict per aircraft.
        meet_x_m, meet_y_m, meet_t_s: the conflict point P and its first arrival time T.
        params: the geometry's parameters (rotation_deg, speed_mps, level_m, t_meet_s, ...).
        name: the case id, when not ``"<family>_n<size>_v<variant>"`` (the search's cases).
    """

    family: str
    size: int
    variant: int
    seed: int
    flight_seed: int
    aircraft: tuple[dict[str, float], ...]
    meet_x_m: float
    meet_y_m: float
    meet_t_s: float
    params: dict[str, Any] = field(default_factory=dict)
    name: str = ""

    @property
    def case_id(self) -> str:
        """``name``, or ``"<family>_n<size>_v<variant>"`` (unique within a suite)."""
        return self.name or f"{self.family}_n{self.size}_v{self.variant}"

    def items(self) -> list[dict[str, float]]:
        """A fresh copy of the aircraft list."""
        return [dict(a) for a in self.aircraft]

    def encounter(self) -> Encounter:
        """The case as an :class:`~.encounter_suite.Encounter` (to fly it with that module)."""
        return Encounter(family=self.family, index=self.variant, seed=self.seed,
                         flight_seed=self.flight_seed, aircraft=self.aircraft,
                         meet_x_m=self.meet_x_m, meet_y_m=self.meet_y_m,
                         meet_t_s=self.meet_t_s)


# ------------------------------------------------------------------ the geometries
def _cruise(t_s, pos_m, heading_deg, speed_mps) -> tuple[dict[str, float], ...]:
    """Scenario dicts whose desired state is the entry state (``[n]`` arrays, pos ``[n, 3]``)."""
    return scenario_aircraft(t_s, pos_m, heading_deg, speed_mps, pos_m[:, 2], speed_mps,
                             heading_deg)


def _fit_t_s(t_s: float, reach_m: Callable[[float], float], limit_m: float, dt_s: float) -> float:
    """``t_s``, or the largest multiple of ``dt_s`` below it for which ``reach_m(T)`` (the
    farthest entry's distance from the sector centre, m) is at most ``limit_m``."""
    if reach_m(t_s) <= limit_m:
        return t_s
    t = math.floor(t_s / dt_s) * dt_s
    while t > dt_s and reach_m(t) > limit_m:
        t -= dt_s
    return t


def _circle(n: int, p: np.ndarray, rot_deg: float, v: float, level: float, t_meet: float,
            air: AirspaceConfig) -> dict[str, Any]:
    bearing = rot_deg + 360.0 * np.arange(n) / n
    h = np.mod(bearing + 180.0, 360.0)
    limit = air.radius_m - ENTRY_MARGIN_M
    t_meet = _fit_t_s(t_meet, lambda t: float(np.hypot(*p)) + v * t, limit, air.decision_dt_s)
    start = p - v * t_meet * heading_unit(h)
    pos = np.column_stack([start, np.full(n, level)])
    return dict(t_s=np.zeros(n), pos=pos, h=h, v=np.full(n, v), t_meet=t_meet,
                desired_z=pos[:, 2])


def _circle_level(n: int, p: np.ndarray, rot_deg: float, v: float, level: float,
                  t_meet: float, air: AirspaceConfig) -> dict[str, Any]:
    g = _circle(n, p, rot_deg, v, level, t_meet, air)
    t_meet = g["t_meet"]
    k = np.arange(n)
    changer = k % 2 == 1
    # alternately climbing (k = 1, 5, ...) and descending (k = 3, 7, ...)
    climb = changer & (k % 4 == 1)
    descend = changer & ~climb
    lead = min(CHANGER_LEAD_S, t_meet)
    t_s = np.where(changer, t_meet - lead, 0.0)
    start = p - (v * (t_meet - t_s))[:, None] * heading_unit(g["h"])
    z = np.where(climb, level - CHANGER_OFFSET_M, np.where(descend, level + CHANGER_OFFSET_M,
                                                           level))
    d_z = np.where(climb, level + CHANGER_OFFSET_M, np.where(descend, level - CHANGER_OFFSET_M,
                                                             level))
    g.update(t_s=t_s, pos=np.column_stack([start, z]), desired_z=d_z,
             changers=tuple(int(i) for i in np.flatnonzero(changer)))
    return g


def _front_offsets(count: int) -> np.ndarray:
    """Abreast offsets (m) of a front of ``count`` aircraft, ``WALL_SPACING_M`` apart, centred
    on 0."""
    return (np.arange(count) - (count - 1) / 2.0) * WALL_SPACING_M


def _wall(n: int, p: np.ndarray, rot_deg: float, v: float, level: float, t_meet: float,
          air: AirspaceConfig) -> dict[str, Any]:
    n_a, n_b = (n + 1) // 2, n // 2
    # front B flies on front A's tracks (its first n_b): every B aircraft meets one A head-on
    # (with an odd N, A's last aircraft has no opposite)
    off_a = _front_offsets(n_a)
    off = np.concatenate([off_a, off_a[:n_b]])
    front_b = np.arange(n) >= n_a
    h = np.mod(rot_deg + np.where(front_b, 180.0, 0.0), 360.0)
    along = heading_unit(np.full(n, rot_deg))            # front A's direction of flight
    across = heading_unit(np.full(n, rot_deg + 90.0))    # abreast, to front A's right
    limit = air.radius_m - ENTRY_MARGIN_M

    def reach(t: float) -> float:
        start = p - (v * t) * along * np.where(front_b, -1.0, 1.0)[:, None] + off[:, None] * across
        return float(np.hypot(start[:, 0], start[:, 1]).max())

    t_meet = _fit_t_s(t_meet, reach, limit, air.decision_dt_s)
    start = p - (v * t_meet) * along * np.where(front_b, -1.0, 1.0)[:, None] + off[:, None] * across
    pos = np.column_stack([start, np.full(n, level)])
    return dict(t_s=np.zeros(n), pos=pos, h=h, v=np.full(n, v), t_meet=t_meet,
                desired_z=pos[:, 2], fronts=(n_a, n_b))


def _trail_crossing(n: int, p: np.ndarray, rot_deg: float, v: float, level: float,
                    t_meet: float, air: AirspaceConfig, crossing_deg: float = 90.0
                    ) -> dict[str, Any]:
    n_a, n_b = (n + 1) // 2, n // 2
    dt = air.decision_dt_s
    trail_s = math.ceil(TRAIL_SPACING_M / v / dt - 1e-9) * dt
    stream_b = np.arange(n) >= n_a
    rank = np.where(stream_b, np.arange(n) - n_a, np.arange(n))
    h = np.mod(rot_deg + np.where(stream_b, crossing_deg, 0.0), 360.0)
    limit = air.radius_m - ENTRY_MARGIN_M
    u = heading_unit(h)
    t_meet = _fit_t_s(t_meet, lambda t: float(np.hypot(*(p - v * t * u).T).max()), limit, dt)
    # aircraft k of each stream enters k·trail_s after the first at the stream's entry point
    t_s = rank * trail_s
    start = p - (v * t_meet) * u
    pos = np.column_stack([start, np.full(n, level)])
    return dict(t_s=t_s.astype(float), pos=pos, h=h, v=np.full(n, v), t_meet=t_meet,
                desired_z=pos[:, 2], trail_s=trail_s, crossing_deg=crossing_deg,
                streams=(n_a, n_b))


#: Family name → builder ``(n, P, rotation_deg, speed_mps, level_m, t_meet_s, air, **extra)``.
#: The order is fixed: a family's index (its seed stream) is its position here.
FAMILIES: dict[str, Callable[..., dict[str, Any]]] = {
    "circle": _circle,
    "wall": _wall,
    "trail_crossing": _trail_crossing,
    "circle_level": _circle_level,
}

#: The ``family`` of the search's cases.
SEARCH_FAMILY = "search"


def _family_index(family: str) -> int:
    if family not in FAMILIES:
        raise ValueError(f"unknown stress family {family!r}; valid: {list(FAMILIES)}")
    return list(FAMILIES).index(family)


def generate_case(family: str, size: int, variant: int = 0, seed: int = 0,
                  air: AirspaceConfig | None = None) -> StressCase:
    """Variant ``variant`` of ``family`` with ``size`` aircraft at suite ``seed`` (module
    docstring).  Raises ``ValueError`` for an unknown family, a size below 2, or a size whose
    entries do not fit inside the circle separated."""
    index = _family_index(family)
    if size < 2:
        raise ValueError(f"a stress case needs at least 2 aircraft, got size={size}")
    if variant < 0:
        raise ValueError(f"variant must be >= 0, got {variant}")
    air = air if air is not None else AirspaceConfig()
    flight_seq, draw_seq = np.random.SeedSequence([int(seed), index, int(size),
                                                   int(variant)]).spawn(2)
    p, rot, v = np.zeros(2), 0.0, CANONICAL_SPEED_MPS
    level, extra = CANONICAL_LEVEL_M, {}
    if variant > 0:
        rng = np.random.default_rng(draw_seq)
        r = VARIANT_OFFSET_M * math.sqrt(rng.uniform())
        a = rng.uniform(0.0, 2.0 * math.pi)
        p = np.array([r * math.sin(a), r * math.cos(a)])
        rot = float(rng.uniform(0.0, 360.0))
        n_speed = int(round((air.speed_max_mps - air.speed_min_mps) / air.speed_step_mps)) + 1
        v = air.speed_min_mps + air.speed_step_mps * int(rng.integers(0, n_speed))
        lo, hi = VARIANT_LEVEL_RANGE_M
        n_level = int(round((hi - lo) / air.alt_step_m)) + 1
        drawn_level = lo + air.alt_step_m * int(rng.integers(0, n_level))
        # circle_level needs L ± 2000 m inside the envelope: L stays 8000 m
        level = CANONICAL_LEVEL_M if family == "circle_level" else drawn_level
        if family == "trail_crossing":
            c_lo, c_hi = VARIANT_CROSSING_RANGE_DEG
            n_c = int(round((c_hi - c_lo) / air.heading_step_deg)) + 1
            extra["crossing_deg"] = c_lo + air.heading_step_deg * int(rng.integers(0, n_c))
    g = FAMILIES[family](int(size), p, rot, float(v), float(level), CANONICAL_T_S[family], air,
                         **extra)
    pos = g["pos"]
    if not inside_sector(pos[:, :2], air):
        raise ValueError(f"{family} with {size} aircraft does not fit inside the sector")
    if not entry_separated(g["t_s"], pos, g["h"], g["v"]):
        raise ValueError(f"{family} with {size} aircraft: entries closer than the entry "
                         "separation (too many aircraft for this geometry)")
    aircraft = scenario_aircraft(g["t_s"], pos, g["h"], g["v"], g["desired_z"], g["v"], g["h"])
    params = dict(rotation_deg=rot, speed_mps=float(v), level_m=float(level),
                  t_meet_s=float(g["t_meet"]), meet_x_m=float(p[0]), meet_y_m=float(p[1]))
    for key in ("changers", "fronts", "streams", "trail_s", "crossing_deg"):
        if key in g:
            params[key] = g[key]
    return StressCase(family=family, size=int(size), variant=int(variant), seed=int(seed),
                      flight_seed=int(flight_seq.generate_state(1)[0]), aircraft=aircraft,
                      meet_x_m=float(p[0]), meet_y_m=float(p[1]), meet_t_s=float(g["t_meet"]),
                      params=params)


def generate_cases(families: Sequence[str], sizes: Sequence[int], variants: int = 1,
                   seed: int = 0, air: AirspaceConfig | None = None) -> list[StressCase]:
    """Variants 0 … ``variants``−1 of every family × size (family-major, then size)."""
    if variants < 1:
        raise ValueError(f"variants must be >= 1, got {variants}")
    for family in families:
        _family_index(family)
    return [generate_case(f, n, k, seed, air) for f in families for n in sizes
            for k in range(variants)]


# ------------------------------------------------------------------ flying
@dataclass
class StressRecord:
    """What one controller did in one case: counts over the case's flight.

    ``correct_exit_pct``: % of the exited or crashed aircraft that left at their desired state
    (:func:`~.metrics.correct_exit_pct`); ``extra_maneuvers``: mean manoeuvres beyond the
    minimum per exited or crashed aircraft (:func:`~.metrics.avg_extra_maneuvers`);
    ``closest_c2_ratio``: the closest approach, min over decision instants and pairs of
    ``max(horizontal distance / 10 km, vertical distance / 600 m)`` (below 1: inside C2; 0
    when the case had a crash; inf when no two aircraft were ever present together).
    """

    controller: str
    case_id: str
    family: str
    size: int
    variant: int
    flight_seed: int
    n_aircraft: int
    crash_events: int
    los_events: int
    los_pairs: int
    n_exited: int
    n_crashed: int
    n_truncated: int
    n_correct_exit: int
    correct_exit_pct: float
    extra_maneuvers: float
    closest_c2_ratio: float
    duration_s: float
    run: RunRecord = field(repr=False)

    def figures(self) -> dict[str, Any]:
        """The numbers of :data:`CASE_COLUMNS` past the case's identity (for JSON: NaN and inf
        → None)."""
        out = {c: getattr(self, c) for c in CASE_COLUMNS[6:]}
        return {k: None if isinstance(v, float) and not math.isfinite(v) else v
                for k, v in out.items()}


def _fly_batch(label: str, policy, cases: Sequence[StressCase], step_limit: int,
               air: AirspaceConfig) -> list[StressRecord]:
    """One simulator, airspace b replaying ``cases[b]`` (a single case: its own
    single-scenario config, the encounter suite's reference path)."""
    encounters = [c.encounter() for c in cases]
    cfg = (encounter_config(encounters[0].aircraft, step_limit) if len(encounters) == 1
           else batch_config(encounters, step_limit))
    closest = np.full(len(cases), np.inf)

    def on_step(sim, _result, _reward) -> None:
        # the normalised C2 distance of every pair (inf for absent slots and the diagonal)
        norm = np.maximum(sim.hdist_m / air.c2_radius_m, sim.dz_abs_m / air.c2_half_height_m)
        np.minimum(closest, norm.min(axis=(1, 2)), out=closest)

    runs = fly(policy, cfg, [c.flight_seed for c in cases], compute_nominal=False,
               on_step=on_step)
    out = []
    for k, (case, enc, run) in enumerate(zip(cases, encounters, runs, strict=True)):
        r = encounter_record(label, enc, run)
        out.append(StressRecord(
            controller=label, case_id=case.case_id, family=case.family, size=case.size,
            variant=case.variant, flight_seed=case.flight_seed, n_aircraft=r.n_aircraft,
            crash_events=r.crash_events, los_events=r.los_events, los_pairs=r.los_pairs,
            n_exited=r.n_exited, n_crashed=r.n_crashed, n_truncated=r.n_truncated,
            n_correct_exit=r.n_correct_exit, correct_exit_pct=r.correct_exit_pct,
            extra_maneuvers=float(avg_extra_maneuvers(run)),
            closest_c2_ratio=0.0 if r.crash_events > 0 else float(closest[k]),
            duration_s=r.duration_s, run=run))
    return out


def fly_cases(controllers: Sequence[tuple[str, Any]], cases: Sequence[StressCase],
              step_limit: int = DEFAULT_STEP_LIMIT, batch_size: int | None = None,
              progress: Callable[[int], object] | None = None,
              air: AirspaceConfig | None = None) -> list[StressRecord]:
    """Fly every ``(label, policy)`` of ``controllers`` on every case; records controller-major
    (all cases of the first controller, in order, then the next's).

    ``batch_size``: cases per simulator (default: all of them, one batch per controller; 1:
    each alone in its own single-scenario simulator, :func:`.encounter_suite.encounter_config`).
    ``progress``: called with the number of cases finished after each batch.  ``air``: the
    airspace the cases are flown in (for the C2 sizes of ``closest_c2_ratio``; default
    :class:`AirspaceConfig`, the simulator's).
    """
    cases = list(cases)
    air = air if air is not None else AirspaceConfig()
    if batch_size is not None and batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    if step_limit < 1:
        raise ValueError(f"step_limit must be >= 1, got {step_limit}")
    size = batch_size if batch_size is not None else max(len(cases), 1)
    out: list[StressRecord] = []
    for label, policy in controllers:
        for lo in range(0, len(cases), size):
            chunk = cases[lo:lo + size]
            out.extend(_fly_batch(label, policy, chunk, step_limit, air))
            if progress is not None:
                progress(len(chunk))
    return out


# ------------------------------------------------------------------ cross-entropy method
@dataclass
class CEMResult:
    """A cross-entropy search's history.

    Attributes:
        samples: ``[I, P, D]`` every candidate, in the unit cube.
        scores: ``[I, P]`` their scores (−inf: infeasible).
        mean: ``[I + 1, D]`` the sampling mean before each iteration and after the last.
        std: ``[I + 1, D]`` the sampling standard deviation likewise.
        best_history: ``[I]`` the best score found up to and including each iteration.
    """

    samples: np.ndarray
    scores: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    best_history: np.ndarray

    def top(self, k: int) -> list[tuple[int, int, float]]:
        """The ``k`` best ``(iteration, index, score)``, best first (ties: earlier first);
        infeasible candidates are never returned."""
        flat = self.scores.reshape(-1)
        order = np.argsort(-flat, kind="stable")
        out = []
        for f in order[:k]:
            if not np.isfinite(flat[f]):
                break
            it, i = divmod(int(f), self.scores.shape[1])
            out.append((it, i, float(flat[f])))
        return out


def cross_entropy_search(objective: Callable[[np.ndarray, int], np.ndarray], dim: int, *,
                         seed: int = 0, iterations: int = 4, population: int = 16,
                         elite_frac: float = 0.25, smoothing: float = 0.7,
                         std_min: float = 0.02) -> CEMResult:
    """Maximise ``objective`` over the unit cube ``[0, 1]^dim`` by the cross-entropy method.

    Iteration 0 samples uniformly (mean ½, std √(1/12), the uniform's); each next one samples
    ``clip(N(mean, std²), 0, 1)`` per coordinate.  After each, the elites (the best
    ``ceil(elite_frac · population)`` finite scores, ties broken by candidate order) move
    ``mean ← s·mean(elites) + (1 − s)·mean`` and likewise ``std`` (floored at ``std_min``),
    ``s = smoothing``.  ``objective(u, iteration)`` gets ``u`` ``[population, dim]`` and returns
    ``[population]`` scores (−inf or NaN: infeasible, never an elite).  The sampling draws only
    from ``default_rng(seed)``: deterministic for a seed and a deterministic objective.
    """
    if iterations < 1 or population < 1:
        raise ValueError(f"iterations and population must be >= 1, got {iterations}, "
                         f"{population}")
    if not 0.0 < elite_frac <= 1.0:
        raise ValueError(f"elite_frac must be in (0, 1], got {elite_frac}")
    rng = np.random.default_rng(seed)
    n_elite = max(1, math.ceil(elite_frac * population))
    mean = np.full(dim, 0.5)
    std = np.full(dim, math.sqrt(1.0 / 12.0))
    samples = np.zeros((iterations, population, dim))
    scores = np.full((iterations, population), -np.inf)
    means, stds, best = [mean.copy()], [std.copy()], []
    for it in range(iterations):
        if it == 0:
            u = rng.uniform(size=(population, dim))
        else:
            u = np.clip(mean + std * rng.standard_normal((population, dim)), 0.0, 1.0)
        s = np.asarray(objective(u, it), float).reshape(population)
        s = np.where(np.isfinite(s), s, -np.inf)
        samples[it], scores[it] = u, s
        order = np.argsort(-s, kind="stable")[:n_elite]
        elite = u[order[np.isfinite(s[order])]]
        if elite.shape[0] > 0:
            mean = smoothing * elite.mean(axis=0) + (1.0 - smoothing) * mean
            std = np.maximum(smoothing * elite.std(axis=0) + (1.0 - smoothing) * std, std_min)
        means.append(mean.copy())
        stds.append(std.copy())
        best.append(float(max(scores[:it + 1].max(), -np.inf)))
    return CEMResult(samples=samples, scores=scores, mean=np.array(means), std=np.array(stds),
                     best_history=np.array(best))


# ------------------------------------------------------------------ the search's encounters
#: Global coordinates of a search vector: n, P radius, P angle, T, L, rotation.
_SEARCH_GLOBALS = 6
#: Per-aircraft coordinates: bearing gap weight, arrival-time offset, level offset, speed.
_SEARCH_PER_AIRCRAFT = 4
#: Most aircraft of a search case.
SEARCH_MAX_AIRCRAFT = 6
SEARCH_MIN_AIRCRAFT = 3
#: Dimension of a search vector.
SEARCH_DIM = _SEARCH_GLOBALS + _SEARCH_PER_AIRCRAFT * SEARCH_MAX_AIRCRAFT
#: Ranges of the decoded parameters: P within this radius (m), T (s), L (m), arrival-time
#: offsets (s), level offsets (m), and the smallest gap between approach bearings (deg).  They
#: keep every entry inside the circle (250 m/s · 460 s + 30 km < 149 km) and ≥ 20 km from the
#: others (25° apart at ≥ 215 m/s · 220 s).
SEARCH_P_RADIUS_M = 30_000.0
SEARCH_T_RANGE_S = (260.0, 420.0)
SEARCH_LEVEL_RANGE_M = (6700.0, 9300.0)
SEARCH_DT_RANGE_S = (-40.0, 40.0)
SEARCH_DZ_RANGE_M = (-600.0, 600.0)
SEARCH_MIN_GAP_DEG = 30.0


def _on_grid(u: float, low: float, high: float, step: float) -> float:
    """The grid value ``low + step·k`` nearest to ``low + u·(high − low)``."""
    return low + step * round(u * (high - low) / step)


def decode_search_case(u: np.ndarray, air: AirspaceConfig | None = None) -> dict[str, Any]:
    """The converging encounter of a search vector ``u`` ``[SEARCH_DIM]`` in [0, 1].

    Globals: n = 3 + ⌊4·u₀⌋ (3–6) aircraft; P at radius ``30 km·√u₁``, angle 360°·u₂; T in
    ``SEARCH_T_RANGE_S``; L on the level grid in ``SEARCH_LEVEL_RANGE_M``; rotation 360°·u₅.
    Aircraft k (the first n of six blocks of four): approach bearings ``rot + Σ_{j<k} gap_j``
    with ``gap_j = 30° + (360° − n·30°)·w_j / Σw`` (so pairwise ≥ 30° apart before rounding),
    heading = bearing + 180° on the 5° grid; arrival at P at ``T + δt_k``, δt in ±40 s; level
    ``L + δz_k`` on the 100 m grid, δz in ±600 m; speed on the speed grid.  All enter at t = 0
    at ``P − v·(T + δt)·(sin h, cos h)``; desired state = entry state.

    Returns ``dict(aircraft, meet_x_m, meet_y_m, meet_t_s, params, feasible)`` (``feasible``:
    inside the circle and entry-separated).
    """
    air = air if air is not None else AirspaceConfig()
    u = np.clip(np.asarray(u, float), 0.0, 1.0)
    if u.shape != (SEARCH_DIM,):
        raise ValueError(f"a search vector has shape ({SEARCH_DIM},), got {u.shape}")
    n = min(SEARCH_MIN_AIRCRAFT + int(u[0] * 4), SEARCH_MAX_AIRCRAFT)
    r = SEARCH_P_RADIUS_M * math.sqrt(u[1])
    a = 2.0 * math.pi * u[2]
    p = np.array([r * math.sin(a), r * math.cos(a)])
    t_meet = SEARCH_T_RANGE_S[0] + u[3] * (SEARCH_T_RANGE_S[1] - SEARCH_T_RANGE_S[0])
    level = _on_grid(u[4], *SEARCH_LEVEL_RANGE_M, air.alt_step_m)
    rot = 360.0 * u[5]
    blocks = u[_SEARCH_GLOBALS:].reshape(SEARCH_MAX_AIRCRAFT, _SEARCH_PER_AIRCRAFT)[:n]
    w = blocks[:, 0] + 1e-6   # no zero division when all weights are 0
    gaps = SEARCH_MIN_GAP_DEG + (360.0 - n * SEARCH_MIN_GAP_DEG) * w / w.sum()
    bearing = rot + np.concatenate([[0.0], np.cumsum(gaps)[:-1]])
    h = np.mod(np.round((bearing + 180.0) / air.heading_step_deg) * air.heading_step_deg, 360.0)
    dt = SEARCH_DT_RANGE_S[0] + blocks[:, 1] * (SEARCH_DT_RANGE_S[1] - SEARCH_DT_RANGE_S[0])
    dz = np.array([_on_grid(x, *SEARCH_DZ_RANGE_M, air.alt_step_m) for x in blocks[:, 2]])
    z = np.clip(level + dz, air.alt_min_m, air.alt_max_m)
    v = np.array([_on_grid(x, air.speed_min_mps, air.speed_max_mps, air.speed_step_mps)
                  for x in blocks[:, 3]])
    start = p - (v * (t_meet + dt))[:, None] * heading_unit(h)
    pos = np.column_stack([start, z])
    t_s = np.zeros(n)
    feasible = inside_sector(start, air) and entry_separated(t_s, pos, h, v)
    params = dict(n_aircraft=n, meet_x_m=float(p[0]), meet_y_m=float(p[1]),
                  t_meet_s=float(t_meet), level_m=float(level), rotation_deg=float(rot),
                  heading_deg=[float(x) for x in h], arrival_offset_s=[float(x) for x in dt],
                  level_offset_m=[float(x) for x in z - level],
                  speed_mps=[float(x) for x in v])
    return dict(aircraft=_cruise(t_s, pos, h, v), meet_x_m=float(p[0]), meet_y_m=float(p[1]),
                meet_t_s=float(t_meet), params=params, feasible=bool(feasible))


#: Weight of the closest-approach tie-breaker of :func:`differential_score`, and the ratio the
#: closest approaches are clipped to: ``TIE_WEIGHT · TIE_CLIP < 1 / 2``, so the tie-breaker
#: never reorders two different LoS differences.
TIE_WEIGHT = 0.1
TIE_CLIP = 3.0


def differential_score(rec_a: StressRecord, rec_b: StressRecord) -> float:
    """``LoS_events(A) − LoS_events(B)`` plus a tie-breaker in (−0.3, 0.3):
    ``TIE_WEIGHT · (clip(closest_B) − clip(closest_A))`` of the closest approaches
    (``closest_c2_ratio`` clipped to [0, ``TIE_CLIP``]).  Positive where A does worse.

    The LoS difference is an integer, flat almost everywhere; the tie-breaker ranks cases of
    equal difference by how much closer A came than B, which gives the cross-entropy method a
    direction to move in.  The integer part of the score (rounded) is the LoS difference.
    """
    clip_a = min(max(rec_a.closest_c2_ratio, 0.0), TIE_CLIP)
    clip_b = min(max(rec_b.closest_c2_ratio, 0.0), TIE_CLIP)
    return float(rec_a.los_events - rec_b.los_events) + TIE_WEIGHT * (clip_b - clip_a)


@dataclass
class SearchCase:
    """One case the search found: its vector, the case, and both controllers' records."""

    iteration: int
    index: int
    score: float
    u: np.ndarray
    case: StressCase
    record_a: StressRecord
    record_b: StressRecord


@dataclass
class SearchResult:
    """A differential search of A against B (``score = LoS(A) − LoS(B)``, maximised)."""

    controller_a: str
    controller_b: str
    seed: int
    stream: int
    cem: CEMResult
    worst: list[SearchCase]

    @property
    def direction(self) -> str:
        """``"<A> loses, <B> keeps"`` in words for the tables."""
        return f"{self.controller_a} > {self.controller_b}"


def _search_case(u: np.ndarray, seed: int, stream: int, iteration: int, index: int,
                 air: AirspaceConfig) -> tuple[StressCase, bool]:
    d = decode_search_case(u, air)
    flight_seed = int(np.random.SeedSequence([int(seed), int(stream), int(iteration),
                                              int(index)]).generate_state(1)[0])
    case = StressCase(family=SEARCH_FAMILY, size=len(d["aircraft"]), variant=int(index),
                      seed=int(seed), flight_seed=flight_seed, aircraft=d["aircraft"],
                      meet_x_m=d["meet_x_m"], meet_y_m=d["meet_y_m"], meet_t_s=d["meet_t_s"],
                      params=d["params"], name=f"search_s{stream}_i{iteration}_c{index}")
    return case, d["feasible"]


def differential_search(a: tuple[str, Any], b: tuple[str, Any], *, seed: int = 0,
                        stream: int = 0, iterations: int = 4, population: int = 16,
                        elite_frac: float = 0.25, n_worst: int = 3,
                        step_limit: int = DEFAULT_STEP_LIMIT,
                        air: AirspaceConfig | None = None,
                        progress: Callable[[int], object] | None = None) -> SearchResult:
    """Search encounters where controller ``a`` loses separation more than ``b``: maximise
    :func:`differential_score` (``LoS_events(a) − LoS_events(b)`` plus a closest-approach
    tie-breaker) over :func:`decode_search_case`'s encounters by :func:`cross_entropy_search`
    (seeded by ``SeedSequence([seed, stream])``).

    ``a``, ``b``: ``(label, policy)``.  Each iteration flies the population's feasible
    candidates under both controllers, one batch each.  Returns the ``n_worst`` best-scoring
    (for ``a``: worst) distinct cases with both records, best first.  Deterministic for a seed
    with deterministic controllers.
    """
    air = air if air is not None else AirspaceConfig()
    found: dict[tuple[int, int], tuple[StressCase, StressRecord, StressRecord]] = {}

    def objective(u: np.ndarray, it: int) -> np.ndarray:
        scores = np.full(u.shape[0], -np.inf)
        built = [_search_case(x, seed, stream, it, i, air) for i, x in enumerate(u)]
        keep = [i for i, (_, ok) in enumerate(built) if ok]
        cases = [built[i][0] for i in keep]
        if cases:
            recs = fly_cases([a, b], cases, step_limit=step_limit, progress=progress)
            rec_a, rec_b = recs[:len(cases)], recs[len(cases):]
            for i, ra, rb in zip(keep, rec_a, rec_b, strict=True):
                scores[i] = differential_score(ra, rb)
                found[(it, i)] = (built[i][0], ra, rb)
        return scores

    cem_seed = np.random.SeedSequence([int(seed), int(stream)])
    cem = cross_entropy_search(objective, SEARCH_DIM, seed=cem_seed, iterations=iterations,
                               population=population, elite_frac=elite_frac)
    worst, seen = [], set()
    for it, i, score in cem.top(cem.scores.size):
        case, ra, rb = found[(it, i)]
        key = tuple(tuple(sorted(x.items())) for x in case.aircraft)
        if key in seen:   # CEM may resample a clipped corner twice: report distinct cases
            continue
        seen.add(key)
        worst.append(SearchCase(iteration=it, index=i, score=score, u=cem.samples[it, i].copy(),
                                case=case, record_a=ra, record_b=rb))
        if len(worst) >= n_worst:
            break
    return SearchResult(controller_a=a[0], controller_b=b[0], seed=int(seed), stream=int(stream),
                        cem=cem, worst=worst)


# ------------------------------------------------------------------ tables
#: Columns of cases.csv (one row per case × controller).
CASE_COLUMNS = ("controller", "case_id", "family", "size", "variant", "flight_seed",
                "n_aircraft", "crash_events", "los_events", "los_pairs", "n_exited",
                "n_crashed", "n_truncated", "n_correct_exit", "correct_exit_pct",
                "extra_maneuvers", "closest_c2_ratio", "duration_s")

#: Columns of a summary row (per family × size × controller).
SUMMARY_COLUMNS = ("family", "size", "controller", "cases", "aircraft", "cases_with_los",
                   "los_events", "los_pairs", "crash_events", "cases_with_crash",
                   "correct_exit_pct", "extra_maneuvers")


def case_rows(records: Sequence[StressRecord]) -> list[dict[str, Any]]:
    """cases.csv rows (:data:`CASE_COLUMNS`)."""
    return [{c: getattr(r, c) for c in CASE_COLUMNS} for r in records]


def summarise(records: Sequence[StressRecord]) -> list[dict[str, Any]]:
    """Rows of :data:`SUMMARY_COLUMNS` per family × size × controller, in that nesting (each
    in first-seen order), so that a geometry's controllers are adjacent.

    Counts are summed over the variants; ``aircraft``: exited or crashed aircraft;
    ``correct_exit_pct``: % of them that exited at their desired state (pooled);
    ``extra_maneuvers``: mean over them (pooled, weighted by aircraft).
    """
    def order(values) -> dict:
        return {v: k for k, v in enumerate(dict.fromkeys(values))}

    fam, size_, ctl = (order(r.family for r in records), order(r.size for r in records),
                       order(r.controller for r in records))
    keys = sorted(dict.fromkeys((r.family, r.size, r.controller) for r in records),
                  key=lambda k: (fam[k[0]], size_[k[1]], ctl[k[2]]))
    rows = []
    for family, size, controller in keys:
        sel = [r for r in records
               if (r.family, r.size, r.controller) == (family, size, controller)]
        finished = sum(r.n_exited + r.n_crashed for r in sel)
        extra = [r.extra_maneuvers * (r.n_exited + r.n_crashed) for r in sel
                 if r.n_exited + r.n_crashed > 0]
        rows.append(dict(
            family=family, size=size, controller=controller, cases=len(sel), aircraft=finished,
            cases_with_los=sum(r.los_events > 0 for r in sel),
            los_events=sum(r.los_events for r in sel), los_pairs=sum(r.los_pairs for r in sel),
            crash_events=sum(r.crash_events for r in sel),
            cases_with_crash=sum(r.crash_events > 0 for r in sel),
            correct_exit_pct=100.0 * sum(r.n_correct_exit for r in sel) / finished
            if finished else math.nan,
            extra_maneuvers=sum(extra) / finished if finished else math.nan))
    return rows


def compact_markdown(rows: Sequence[dict[str, Any]]) -> list[str]:
    """One line per family × size, one column per controller: ``LoS events / crashes /
    % correct exit`` (markdown table lines)."""
    controllers = list(dict.fromkeys(r["controller"] for r in rows))
    cells: dict[tuple, dict[str, str]] = {}
    for r in rows:
        cells.setdefault((r["family"], r["size"]), {})[r["controller"]] = (
            f"{r['los_events']} / {r['crash_events']} / {_fmt(r['correct_exit_pct'], 0)}")
    lines = ["| Family | N | " + " | ".join(controllers) + " |",
             "|---|---|" + "---|" * len(controllers)]
    for (family, size), by in cells.items():
        lines.append(f"| {family} | {size} | "
                     + " | ".join(by.get(c, "–") for c in controllers) + " |")
    return lines


def _fmt(x: float, digits: int = 1) -> str:
    return "–" if isinstance(x, float) and math.isnan(x) else f"{x:.{digits}f}"


def summary_markdown(rows: Sequence[dict[str, Any]], searches: Sequence[SearchResult],
                     meta: dict[str, Any], worst_records: Sequence[StressRecord] = ()) -> str:
    """summary.md: ``meta``; the family × size × controller table of ``rows``
    (:func:`summarise`); per search direction its best score per iteration and its worst case
    for both controllers; then every controller's figures on the worst cases
    (``worst_records``, from :func:`fly_cases` on each search's worst cases)."""
    lines = ["# Stress suite", ""]
    lines += [f"- {k}: {v}" for k, v in meta.items()]
    lines += ["", "## Stress geometries", "",
              "Families: see `marl_atc/evaluation/stress.py`.  Counts summed over the variants "
              "of a family × size; % correct exit and extra manoeuvres over the exited or "
              "crashed aircraft, pooled.", "",
              "Compact: LoS events / crashes / % correct exit.", ""]
    lines += compact_markdown(rows)
    lines += ["", "In full:", "",
              "| Family | N | Controller | Cases | Cases with LoS | LoS events | LoS pairs "
              "| Crashes | % correct exit | Extra manoeuvres |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['family']} | {r['size']} | {r['controller']} | {r['cases']} | "
                     f"{r['cases_with_los']} | {r['los_events']} | {r['los_pairs']} | "
                     f"{r['crash_events']} | {_fmt(r['correct_exit_pct'])} | "
                     f"{_fmt(r['extra_maneuvers'], 2)} |")
    if searches:
        lines += ["", "## Differential search", "",
                  "Score = LoS events of A − LoS events of B on one encounter, maximised by the "
                  "cross-entropy method (`differential_search`); the worst case is the "
                  "best-scoring one (parameters and aircraft in `worst_cases.json`).", "",
                  "| A | B | Best score per iteration | Worst case | N | Score | LoS (A / B) "
                  "| Crashes (A / B) | % correct exit (A / B) |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for s in searches:
            hist = ", ".join(f"{x:.2f}" for x in s.cem.best_history)
            if not s.worst:
                lines.append(f"| {s.controller_a} | {s.controller_b} | {hist} | – | – | – | – "
                             "| – | – |")
                continue
            w = s.worst[0]
            ra, rb = w.record_a, w.record_b
            lines.append(f"| {s.controller_a} | {s.controller_b} | {hist} | {w.case.case_id} | "
                         f"{w.case.size} | {w.score:.3f} | {ra.los_events} / {rb.los_events} | "
                         f"{ra.crash_events} / {rb.crash_events} | "
                         f"{_fmt(ra.correct_exit_pct)} / {_fmt(rb.correct_exit_pct)} |")
    if worst_records:
        lines += ["", "### Every controller on the worst cases", "",
                  "| Worst case | N | Controller | LoS events | LoS pairs | Crashes "
                  "| % correct exit | Extra manoeuvres |", "|---|---|---|---|---|---|---|---|"]
        for r in sorted(worst_records, key=lambda r: r.case_id):
            lines.append(f"| {r.case_id} | {r.size} | {r.controller} | {r.los_events} | "
                         f"{r.los_pairs} | {r.crash_events} | {_fmt(r.correct_exit_pct)} | "
                         f"{_fmt(r.extra_maneuvers, 2)} |")
    return "\n".join(lines) + "\n"
