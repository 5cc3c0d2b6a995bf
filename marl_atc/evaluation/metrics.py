"""Metrics of one evaluation run (docs/model.md §8; paper §IV.B.4, Table I), from its records.

A run is summarised by a :class:`RunRecord`: the core's finished-aircraft records
(``RECORD_DTYPE``: every aircraft that entered, ended by exit, crash or — at the end of the day —
truncation), the core's per-airspace counters, the number of aircraft present after every
decision step, and the nominal crossing time of every record (:mod:`.nominal`).

Every metric is a plain function of a ``RunRecord`` whose docstring states its denominator and
how aircraft still airborne at the end of the day ("truncated") are treated, registered by the
:func:`metric` decorator with its plot title, axis label (unit) and summary.md header: the
registry :data:`METRICS` is the one list of metrics (report order = definition order) from which
the CSV columns, metrics.md, the plots and summary.md are made.  All are vectorised (no Python
loop over aircraft); ``tests/test_metrics.py`` checks each against a slow per-aircraft reference
loop.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from marl_atc.sim.config import AirspaceConfig
from marl_atc.sim.core import OUTCOME_CRASH, OUTCOME_EXIT, OUTCOME_TRUNCATED, RECORD_DTYPE
from marl_atc.sim.geometry import wrap_deg_180
from marl_atc.sim.goal import goal_distance_steps

from .nmac import NMAC_EVENT_DTYPE
from .severity import LOS_SEVERITY_DTYPE
from .solvable import LOS_EVENT_DTYPE, unavoidable_events

__all__ = ["APPENDED_COUNT_COLUMNS", "APPENDED_METRICS", "METRICS", "METRIC_DOCS",
           "METRIC_LABELS", "Metric", "RunRecord", "all_metrics",
           "avg_delay_s", "avg_extra_maneuvers", "avg_extra_maneuvers_exited",
           "conflicts_solved_pair_pct", "conflicts_solved_pct", "correct_exit_pct", "crashes",
           "dep", "dep_los", "ipr", "los_min_sep_median_m", "los_min_sep_min_m",
           "los_min_sep_norm_median", "los_min_sep_norm_min", "los_per_hour", "max_aircraft",
           "mean_aircraft", "metric", "minimum_maneuvers", "nmac_per_h",
           "solvable_conflicts_pct", "solved_of_solvable_pct", "unsolvable_pair_mask"]


@dataclass
class RunRecord:
    """Everything the metrics need from one run (one airspace, one evaluation day).

    Attributes:
        records: ``RECORD_DTYPE`` array of every aircraft that entered.
        duration_s: simulated time flown (decision steps × 5 s).
        crash_events, los_events, los_pairs, predicted_pairs, n_spawned: the core's counters.
        present_counts: aircraft present after each decision step, ``[n_steps]``.
        nominal_time_s: nominal crossing time per record (NaN where not computed).
        air: the airspace config (grid steps for the maneuver count).
        los_log: ``LOS_EVENT_DTYPE`` array of every loss of separation (``solvable``'s
            ``ConflictLog``), or None when not recorded (the solvable-limit metrics are NaN).
        los_severity: ``LOS_SEVERITY_DTYPE`` array, the minimum separation of every loss of
            separation (:mod:`.severity`), or None when not recorded (``fly``'s
            ``track_separation``; the severity metrics are then NaN).
        nmac_log: ``NMAC_EVENT_DTYPE`` array of every NMAC event (:mod:`.nmac`), or None when
            not recorded (``nmac_per_h`` is then NaN).
    """

    records: np.ndarray
    duration_s: float
    crash_events: int = 0
    los_events: int = 0
    los_pairs: int = 0
    predicted_pairs: int = 0
    n_spawned: int = 0
    present_counts: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    nominal_time_s: np.ndarray | None = None
    air: AirspaceConfig = field(default_factory=AirspaceConfig)
    los_log: np.ndarray | None = None
    los_severity: np.ndarray | None = None
    nmac_log: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.records.dtype != RECORD_DTYPE:
            raise ValueError("records must be a RECORD_DTYPE array")
        for name, dtype, label in (("los_log", LOS_EVENT_DTYPE, "LOS_EVENT_DTYPE"),
                                   ("los_severity", LOS_SEVERITY_DTYPE, "LOS_SEVERITY_DTYPE"),
                                   ("nmac_log", NMAC_EVENT_DTYPE, "NMAC_EVENT_DTYPE")):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, np.ndarray) or value.dtype != dtype
                                      or value.ndim != 1):
                raise ValueError(f"{name} must be a one-dimensional {label} array")


@dataclass(frozen=True)
class Metric:
    """One summary metric: its function and how it is presented.

    Attributes:
        name: the column name (runs.csv, summary.csv ``<name>_median`` / ``<name>_iqr``).
        fn: the function, ``fn(run)`` or, when ``twin``, ``fn(run, twin)`` (the no-resolution
            twin flying the same traffic, None when not flown).
        title: plot title.
        axis: plot y-axis label, with the unit.
        header: column header in summary.md.
        digits: decimals of its summary.md cells.
        twin: whether ``fn`` takes the twin.
        doc: its definition in metrics.md (the function's docstring unless given).
    """

    name: str
    fn: Callable[..., float]
    title: str
    axis: str
    header: str
    digits: int = 1
    twin: bool = False
    doc: str = ""

    def __call__(self, run: RunRecord, twin: RunRecord | None = None) -> float:
        return self.fn(run, twin) if self.twin else self.fn(run)


#: The metric registry, filled by :func:`metric` in report order (the definition order below):
#: name → :class:`Metric`, each callable as ``metric(run, twin)``.  The first five are Table I's.
#: runs.csv / summary.csv columns, metrics.md, the plots and summary.md are derived from it.
METRICS: dict[str, Metric] = {}


def metric(*, title: str, axis: str, header: str, digits: int = 1, name: str | None = None,
           doc: str | None = None) -> Callable[[Callable[..., float]], Callable[..., float]]:
    """Register the decorated function as a summary metric (see :class:`Metric`; ``name``
    defaults to the function's, ``doc`` to its docstring, and it takes the twin when it has a
    second parameter).  The function is returned unchanged."""

    def register(fn: Callable[..., float]) -> Callable[..., float]:
        key = name or fn.__name__
        if key in METRICS:
            raise ValueError(f"metric {key!r} registered twice")
        METRICS[key] = Metric(key, fn, title, axis, header, digits,
                              twin=len(inspect.signature(fn).parameters) == 2,
                              doc=inspect.cleandoc(doc if doc is not None else fn.__doc__ or ""))
        return fn

    return register


def _outcome(run: RunRecord, code: int) -> np.ndarray:
    return run.records["outcome"] == code


def _pct(num: float, den: float) -> float:
    return 100.0 * num / den if den > 0 else float("nan")


def _pair_solved(run: RunRecord, bad: np.ndarray) -> float:
    rec = run.records
    if rec.size == 0:
        return float("nan")
    _, inv = np.unique(rec["pair_id"], return_inverse=True)
    bad_pair = np.bincount(inv, weights=bad.astype(float)) > 0
    return _pct(float((~bad_pair).sum()), float(bad_pair.size))


def _solved_pair_mask(run: RunRecord) -> tuple[np.ndarray, np.ndarray]:
    """``(inverse, solved)``: each record's index into the unique pair ids, and per unique pair
    whether it is solved (:func:`conflicts_solved_pct`'s rule)."""
    rec = run.records
    _, inv = np.unique(rec["pair_id"], return_inverse=True)
    bad = rec["ever_in_c2"] | (rec["outcome"] == OUTCOME_CRASH)
    return inv, np.bincount(inv, weights=bad.astype(float)) == 0


def unsolvable_pair_mask(run: RunRecord) -> np.ndarray:
    """Per unique ``pair_id`` of the records (sorted): whether a member had an unavoidable loss
    of separation (:mod:`marl_atc.evaluation.solvable`)."""
    rec = run.records
    pair_ids, inv = np.unique(rec["pair_id"], return_inverse=True)
    out = np.zeros(pair_ids.size, bool)
    log = run.los_log
    if log is None or log.size == 0 or rec.size == 0:
        return out
    bad = log[unavoidable_events(log)]
    agents = np.concatenate([bad["agent_i"], bad["agent_j"]])
    order = np.argsort(rec["agent_id"], kind="stable")
    pos = np.searchsorted(rec["agent_id"], agents, sorter=order)
    pos = np.minimum(pos, max(order.size - 1, 0))
    hit = order[pos]
    known = rec["agent_id"][hit] == agents
    out[inv[hit[known]]] = True
    return out


def minimum_maneuvers(records: np.ndarray, air: AirspaceConfig) -> np.ndarray:
    """Nominal minimum number of maneuvers per aircraft: |Δz|/100 m + |Δs|/5 m/s + |Δh|/5°
    between its entry state and its desired state."""
    return goal_distance_steps(records["desired_alt_m"] - records["entry_z_m"],
                               records["desired_speed_mps"] - records["entry_speed_mps"],
                               wrap_deg_180(records["desired_heading_deg"]
                                            - records["entry_heading_deg"]), air)


def _extra(run: RunRecord, sel: np.ndarray) -> float:
    if not sel.any():
        return float("nan")
    rec = run.records[sel]
    return float((rec["n_actions"] - minimum_maneuvers(rec, run.air)).mean())


@metric(title="Average delay per exited aircraft", axis="delay (s)", header="Avg delay (s)")
def avg_delay_s(run: RunRecord) -> float:
    """Average delay (s): crossing time (exit − entry) minus the nominal crossing time of the
    same aircraft alone under the nominal controller.  Denominator: aircraft that exited.
    Crashed and truncated aircraft are excluded (they have no crossing time)."""
    rec = run.records
    ex = _outcome(run, OUTCOME_EXIT)
    if not ex.any():
        return float("nan")
    if run.nominal_time_s is None:
        raise ValueError("avg_delay_s needs nominal_time_s")
    delay = (rec["end_time_s"] - rec["entry_time_s"]) - run.nominal_time_s
    return float(delay[ex].mean())


@metric(title="Maneuvers more than necessary (exited or crashed aircraft)",
        axis="maneuvers per aircraft", header="Avg # mnvr. more than necessary")
def avg_extra_maneuvers(run: RunRecord) -> float:
    """Average maneuvers more than necessary: non-"no action" actions applied to the aircraft
    while controllable (``n_actions``) minus its nominal minimum (:func:`minimum_maneuvers`).
    Denominator: aircraft that exited or crashed (finished flights).  Truncated aircraft are
    excluded (their flight is incomplete)."""
    return _extra(run, _outcome(run, OUTCOME_EXIT) | _outcome(run, OUTCOME_CRASH))


@metric(title="Crashes over the evaluated day", axis="collision events per run",
        header="# of crashes")
def crashes(run: RunRecord) -> float:
    """Number of collision events in the run (a crash removes both aircraft; one event per
    colliding pair).  No denominator: a count over the simulated day (Table I's "# of
    crashes").  Truncated aircraft: irrelevant (they did not collide)."""
    return float(run.crash_events)


@metric(title="Potential conflicts solved", axis="spawned pairs solved (%)",
        header="% of potential conflicts solved")
def conflicts_solved_pct(run: RunRecord) -> float:
    """% of potential conflicts solved.  Denominator: every spawned pair (the traffic spawns
    aircraft in pairs on a collision course, each pair is one potential conflict).  A pair is
    solved when neither member ever entered any other aircraft's C2 and neither crashed.
    Truncated aircraft: their pair counts, judged on what happened before the day ended."""
    rec = run.records
    return _pair_solved(run, rec["ever_in_c2"] | (rec["outcome"] == OUTCOME_CRASH))


@metric(title="Correct exits (desired altitude, speed, heading)",
        axis="exited or crashed aircraft (%)", header="% correct exit")
def correct_exit_pct(run: RunRecord) -> float:
    """% correct exits: aircraft that left at their desired altitude, speed and heading (model.md §2
    tolerances).  Denominator: aircraft that exited or crashed.  Truncated aircraft are excluded
    from both numerator and denominator."""
    ex, cr = _outcome(run, OUTCOME_EXIT), _outcome(run, OUTCOME_CRASH)
    num = (run.records["correct_exit"] & ex).sum()
    return _pct(float(num), float(ex.sum() + cr.sum()))


@metric(title="Potential conflicts a controller could solve", axis="spawned pairs solvable (%)",
        header="% solvable")
def solvable_conflicts_pct(run: RunRecord) -> float:
    """% of potential conflicts that are solvable.  Denominator: every spawned pair (as
    :func:`conflicts_solved_pct`).  A pair is unsolvable when one of its members had a loss of
    separation no controller could have avoided: at the first decision instant both aircraft of
    that loss were in the airspace (the later one's entry), even the largest vertical and
    horizontal deviations the action limits allow could not keep them out of C2 at some later
    instant — they were *trapped* — and the loss began no later than that instant (see the
    preamble and ``marl_atc.evaluation.solvable``).  Truncated aircraft: their pair counts, with
    the losses before the day ended.  NaN without a conflict log."""
    if run.los_log is None or run.records.size == 0:
        return float("nan")
    bad = unsolvable_pair_mask(run)
    return _pct(float((~bad).sum()), float(bad.size))


@metric(title="Solvable potential conflicts solved", axis="solvable pairs solved (%)",
        header="% solved of solvable")
def solved_of_solvable_pct(run: RunRecord) -> float:
    """% of the solvable potential conflicts that were solved (:func:`conflicts_solved_pct`'s
    rule: neither member ever in another aircraft's C2, neither crashed).  Denominator: the
    solvable pairs (:func:`solvable_conflicts_pct`); an unsolvable pair is never solved, so this
    is ``conflicts_solved_pct / solvable_conflicts_pct``.  Truncated aircraft: as in
    :func:`conflicts_solved_pct`.  NaN without a conflict log or without solvable pairs."""
    if run.los_log is None or run.records.size == 0:
        return float("nan")
    _, solved = _solved_pair_mask(run)
    solvable = ~unsolvable_pair_mask(run)
    return _pct(float((solved & solvable).sum()), float(solvable.sum()))


@metric(title="Potential conflicts solved, pair-internal", axis="spawned pairs solved (%)",
        header="% solved (pair-internal)")
def conflicts_solved_pair_pct(run: RunRecord) -> float:
    """Pair-internal variant: % of spawned pairs whose two members never entered each other's
    C2 (conflicts with third aircraft do not count).  Denominator: every spawned pair.
    Truncated aircraft: as in :func:`conflicts_solved_pct`."""
    return _pair_solved(run, run.records["ever_in_partner_c2"])


@metric(title="Maneuvers more than necessary (exited aircraft)", axis="maneuvers per aircraft",
        header="Avg # mnvr. more than necessary (exited)")
def avg_extra_maneuvers_exited(run: RunRecord) -> float:
    """As :func:`avg_extra_maneuvers`, over aircraft that exited only."""
    return _extra(run, _outcome(run, OUTCOME_EXIT))


@metric(title="Losses of separation (C2)", axis="LoS events per hour", header="LoS events / h")
def los_per_hour(run: RunRecord) -> float:
    """Loss-of-separation (C2) events per simulated hour: every new entry of a pair into C2
    counts once.  Denominator: simulated time (h).  Truncated aircraft: their LoS events before
    the day ended count."""
    hours = run.duration_s / 3600.0
    return run.los_events / hours if hours > 0 else float("nan")


@metric(title="Intrusion prevention rate (IPR)", axis="(predicted − LoS) / predicted pairs",
        header="IPR", digits=3)
def ipr(run: RunRecord) -> float:
    """Intrusion prevention rate (N_predicted − N_LoS) / N_predicted: N_predicted = distinct
    aircraft pairs whose state-based CPA (lookahead 300 s) fell inside C2 at some decision
    instant; N_LoS = distinct pairs that lost separation.  Denominator: N_predicted (NaN if 0).
    May be negative when pairs lose separation without ever being predicted to.  Truncated:
    events before the day ended count."""
    if run.predicted_pairs <= 0:
        return float("nan")
    return (run.predicted_pairs - run.los_pairs) / run.predicted_pairs


@metric(title="Domino effect parameter (DEP)", axis="conflict pairs / no-action twin's − 1",
        header="DEP", digits=3)
def dep(run: RunRecord, twin: RunRecord | None) -> float:
    """Domino effect parameter N_conf(policy) / N_conf(no resolution) − 1 with N_conf = distinct
    predicted-conflict pairs (as in :func:`ipr`), the no-resolution twin flying the identical
    traffic (same seed) with no action (``dep_twin=noop``, the default; ``dep_twin=nominal``
    uses the nominal controller instead).  Denominator: the twin's N_conf (NaN if 0)."""
    if twin is None or twin.predicted_pairs <= 0:
        return float("nan")
    return run.predicted_pairs / twin.predicted_pairs - 1.0


@metric(title="Domino effect parameter on LoS pairs", axis="LoS pairs / no-action twin's − 1",
        header="DEP (LoS pairs)", digits=3)
def dep_los(run: RunRecord, twin: RunRecord | None) -> float:
    """DEP variant on distinct LoS pairs: N_LoS(policy) / N_LoS(no resolution) − 1.
    Denominator: the twin's N_LoS pairs (NaN if 0)."""
    if twin is None or twin.los_pairs <= 0:
        return float("nan")
    return run.los_pairs / twin.los_pairs - 1.0


@metric(title="Mean aircraft in the airspace", axis="aircraft", header="Mean aircraft")
def mean_aircraft(run: RunRecord) -> float:
    """Mean number of aircraft present, sampled after every decision step.  Denominator: the
    number of decision steps.  Truncated aircraft count while present."""
    return float(run.present_counts.mean()) if run.present_counts.size else float("nan")


@metric(title="Maximum aircraft in the airspace", axis="aircraft", header="Max aircraft", digits=0)
def max_aircraft(run: RunRecord) -> float:
    """Maximum number of aircraft present at any decision step (no denominator)."""
    return float(run.present_counts.max()) if run.present_counts.size else float("nan")


def _event_stat(run: RunRecord, field: str, stat: Callable[[np.ndarray], float]) -> float:
    """``stat`` of the ``field`` of the run's LoS severity events (NaN: none, or not recorded)."""
    sev = run.los_severity
    if sev is None or sev.size == 0:
        return float("nan")
    return float(stat(sev[field]))


_SEVERITY_DOC = (
    "over the run's loss-of-separation events (each entry of a pair into C2, as `los_events` "
    "counts them) of the event's {what}, taken while the pair is inside C2 on its flown track "
    "sampled every 0.1 s, from the decision instant before the onset to the one that ends the "
    "event (preamble; every event in los_severity.csv).  Denominator: the run's LoS events "
    "(NaN without any, or when not recorded).  Truncated aircraft: their events before the day "
    "ended count, with the minimum reached until then.")
_SEP_M = "minimum horizontal separation `min_sep_m` (m)"
_SEP_NORM = ("minimum normalised separation `min_sep_norm` = max(d_h/R_C2, |dz|/H_C2) (below 1 "
             "inside C2; small only when the pair is close both horizontally and vertically)")


@metric(title="Minimum horizontal separation in losses of separation, median over events",
        axis="horizontal distance (m)", header="LoS min. sep. median (m)", digits=0,
        doc="Median " + _SEVERITY_DOC.format(what=_SEP_M))
def los_min_sep_median_m(run: RunRecord) -> float:
    """Median over the run's LoS events of their minimum horizontal separation (m)."""
    return _event_stat(run, "min_sep_m", np.median)


@metric(title="Minimum horizontal separation in losses of separation, worst event",
        axis="horizontal distance (m)", header="LoS min. sep. worst (m)", digits=0,
        doc="Minimum " + _SEVERITY_DOC.format(what=_SEP_M) + "  The worst event of the run.")
def los_min_sep_min_m(run: RunRecord) -> float:
    """Minimum over the run's LoS events of their minimum horizontal separation (m)."""
    return _event_stat(run, "min_sep_m", np.min)


@metric(title="Minimum normalised separation in losses of separation, median over events",
        axis="max(d_h/R_C2, |dz|/H_C2)", header="LoS min. norm. sep. median", digits=3,
        doc="Median " + _SEVERITY_DOC.format(what=_SEP_NORM))
def los_min_sep_norm_median(run: RunRecord) -> float:
    """Median over the run's LoS events of their minimum normalised separation."""
    return _event_stat(run, "min_sep_norm", np.median)


@metric(title="Minimum normalised separation in losses of separation, worst event",
        axis="max(d_h/R_C2, |dz|/H_C2)", header="LoS min. norm. sep. worst", digits=3,
        doc="Minimum " + _SEVERITY_DOC.format(what=_SEP_NORM) + "  The worst event of the run.")
def los_min_sep_norm_min(run: RunRecord) -> float:
    """Minimum over the run's LoS events of their minimum normalised separation."""
    return _event_stat(run, "min_sep_norm", np.min)


@metric(title="Near mid-air collisions (NMAC)", axis="NMAC events per hour", header="NMAC / h",
        digits=2)
def nmac_per_h(run: RunRecord) -> float:
    """Near mid-air collision (NMAC) events per simulated hour: entries of a pair into the NMAC
    volume, horizontal separation < 500 ft (152.4 m) and vertical separation < 100 ft
    (30.48 m) — the standard volume of collision-avoidance safety studies, not the
    simulator's crash sphere (3-D distance < 100 m; crashes are counted in `crashes`) — along
    the flown track (0.1 s segments, see the preamble).  A pair that stays inside over several
    steps counts once, one that leaves and enters again twice; an aircraft entering the
    airspace inside another's volume counts.  Denominator: simulated time (h).  NaN when not
    recorded.  Truncated aircraft: their events before the day ended count."""
    hours = run.duration_s / 3600.0
    if run.nmac_log is None or hours <= 0:
        return float("nan")
    return run.nmac_log.size / hours


def _counts(run: RunRecord) -> dict[str, float]:
    out = run.records["outcome"]
    return {"n_spawned": float(run.n_spawned), "n_exited": float((out == OUTCOME_EXIT).sum()),
            "n_crashed": float((out == OUTCOME_CRASH).sum()),
            "n_truncated": float((out == OUTCOME_TRUNCATED).sum()),
            "los_events": float(run.los_events), "los_pairs": float(run.los_pairs),
            "predicted_pairs": float(run.predicted_pairs),
            "unavoidable_los_events": float(unavoidable_events(run.los_log).sum())
            if run.los_log is not None else float("nan"),
            "nmac_events": float(run.nmac_log.size) if run.nmac_log is not None
            else float("nan")}


#: The function documenting each metric (its docstring is the metrics.md definition).
METRIC_DOCS: dict[str, Callable[..., float]] = {k: m.fn for k, m in METRICS.items()}

#: Plot title and axis label (with unit) of every metric; the definitions are in metrics.md.
METRIC_LABELS: dict[str, tuple[str, str]] = {k: (m.title, m.axis) for k, m in METRICS.items()}

#: Raw per-run counts written beside the metrics in runs.csv.
COUNT_COLUMNS = ("n_spawned", "n_exited", "n_crashed", "n_truncated", "los_events", "los_pairs",
                 "predicted_pairs", "unavoidable_los_events")

#: The separation-safety metrics (LoS severity, NMAC rate) and their raw count, added after
#: runs.csv's layout was in use: written after the columns above (``report.run_columns``), so
#: every older column keeps its position.
APPENDED_METRICS = ("los_min_sep_median_m", "los_min_sep_min_m", "los_min_sep_norm_median",
                    "los_min_sep_norm_min", "nmac_per_h")
APPENDED_COUNT_COLUMNS = ("nmac_events",)

#: Columns added after results were first written: a runs.csv without them still merges (NaN).
LATER_COLUMNS = ("solvable_conflicts_pct", "solved_of_solvable_pct", "unavoidable_los_events",
                 *APPENDED_METRICS, *APPENDED_COUNT_COLUMNS)


def all_metrics(run: RunRecord, twin: RunRecord | None = None) -> dict[str, float]:
    """Every metric of ``METRICS`` plus the raw counts (``COUNT_COLUMNS``,
    ``APPENDED_COUNT_COLUMNS``)."""
    out = {name: float(fn(run, twin)) for name, fn in METRICS.items()}
    out.update(_counts(run))
    return out
