"""The 24-hour evaluation protocol (paper §IV.A, §VI; docs/model.md §4, §8).

* The day: ``traffic.mode = "poisson"`` over ``duration_s`` (86 400 s = 17 280 decision steps)
  at the given density, ``track_predicted_conflicts = True`` (for IPR/DEP), slots growing with
  traffic, in the ideal world unless a ``WorldConfig`` is given.  :func:`day_config` builds it.
* Identical traffic: airspace b is seeded with its evaluation seed only
  (``reset(seeds=[...])`` → ``SeedSequence([seed, 0])``), so every method flies the same
  aircraft at a given seed, whatever else shares the batch.
* One batch per cell: :func:`fly` steps B airspaces together under one policy (on a simulator
  of its config; :func:`fly_sim` on one the caller built).  A learned
  (method, density) cell puts its C checkpoints × S seeds into one batch of C·S airspaces
  (rows ``c·S … c·S + S − 1`` = checkpoint c, see :class:`~marl_atc.baselines.GroupedPolicy`);
  a baseline cell is one batch of S airspaces.
* The DEP twin: the no-action run on the same traffic, flown once per (density, seed) and
  reused for every method (:class:`TwinCache`; optionally the nominal controller's run).
* Nominal crossing times of all aircraft of a batch are computed in one vectorised call
  (:mod:`.nominal`).
* Every loss of separation is logged with its onset and whether it was unavoidable
  (:class:`~.solvable.ConflictLog`, for the solvable-limit metrics).
* Opt-in (``track_separation=True``, off by default; the evaluation CLI turns it on): the
  severity of every loss of separation and the NMAC events
  (:class:`~.separation.SeparationLog`), read from the simulator without changing it.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from marl_atc.baselines.simple import NominalPolicy, NoopPolicy
from marl_atc.sim.config import SimConfig, WorldConfig
from marl_atc.sim.core import BatchedAirspace
from marl_atc.sim.external import ExternalFlight
from marl_atc.task import Task

from .metrics import RunRecord
from .nominal import nominal_times_for_records
from .separation import SeparationLog
from .solvable import ConflictLog

__all__ = ["DAY_S", "NominalCache", "TrackLog", "TwinCache", "attach_nominal_times", "day_config",
           "fly", "fly_sim"]

DAY_S = 86_400.0


def day_config(density: float, duration_s: float = DAY_S, base: SimConfig | None = None,
               pairs_per_day_at_1x: float | None = None,
               world: WorldConfig | None = None) -> SimConfig:
    """The evaluation day's ``SimConfig`` at ``density`` (a copy of ``base``, default: model.md),
    flown in ``world`` (a copy; default: ``base``'s world, the ideal one)."""
    cfg = copy.deepcopy(base) if base is not None else SimConfig()
    if world is not None:
        cfg.world = copy.deepcopy(world)
    cfg.traffic.mode = "poisson"
    cfg.traffic.density = float(density)
    cfg.traffic.duration_s = float(duration_s)
    if pairs_per_day_at_1x is not None:
        cfg.traffic.pairs_per_day_at_1x = float(pairs_per_day_at_1x)
    cfg.track_predicted_conflicts = True
    cfg.grow_slots = True
    cfg.validate()
    return cfg


@dataclass
class TrackLog:
    """Positions of every aircraft of some airspaces during a time window (for the traffic
    picture).  ``points[row]``: float ``[P, 5]`` columns (t_s, agent_id, x_m, y_m, in_c2)."""

    rows: Sequence[int]
    t0_s: float
    t1_s: float
    points: dict[int, list[np.ndarray]] = field(default_factory=dict)

    def sample(self, sim: BatchedAirspace) -> None:
        in_c2 = None
        for r in self.rows:
            t = float(sim.step_count[r]) * sim.config.airspace.decision_dt_s
            if not (self.t0_s <= t <= self.t1_s):
                continue
            if in_c2 is None:
                in_c2 = sim.in_c2.any(axis=2)
            sel = sim.present[r]
            if not sel.any():
                continue
            pts = np.stack([np.full(sel.sum(), t), sim.agent_id[r, sel], sim.x_m[r, sel],
                            sim.y_m[r, sel], in_c2[r, sel]], axis=-1)
            self.points.setdefault(r, []).append(pts)

    def array(self, row: int) -> np.ndarray:
        chunks = self.points.get(row, [])
        return np.concatenate(chunks) if chunks else np.zeros((0, 5))


def fly(policy, config: SimConfig, seeds: Sequence[int], progress=None,
        track: TrackLog | None = None, compute_nominal: bool = True,
        nominal_cache: NominalCache | None = None, on_step=None,
        flight: ExternalFlight | None = None, task: Task | None = None,
        track_separation: bool = False) -> list[RunRecord]:
    """Fly ``len(seeds)`` airspaces of ``config`` together under ``policy`` until every one is
    done (step limit or empty); airspace b gets ``seeds[b]``.

    A new :class:`~marl_atc.sim.core.BatchedAirspace` of ``config`` flown by :func:`fly_sim`
    (which documents the other arguments).  Returns one :class:`RunRecord` per airspace, in
    ``seeds`` order.
    """
    seeds = [int(s) for s in seeds]
    return fly_sim(policy, BatchedAirspace(config, len(seeds)), seeds, progress=progress,
                   track=track, compute_nominal=compute_nominal, nominal_cache=nominal_cache,
                   on_step=on_step, flight=flight, task=task, track_separation=track_separation)


def fly_sim(policy, sim: BatchedAirspace, seeds: Sequence[int], progress=None,
            track: TrackLog | None = None, compute_nominal: bool = True,
            nominal_cache: NominalCache | None = None, on_step=None,
            flight: ExternalFlight | None = None, task: Task | None = None,
            track_separation: bool = False) -> list[RunRecord]:
    """Fly the simulator ``sim`` (built by the caller, e.g. over a per-airspace scenario)
    under ``policy`` until every airspace is done (``sim.config.step_limit`` or empty): reset
    with ``seeds`` (airspace b gets ``seeds[b]``; ``len(seeds) == sim.n_airspaces``), then
    stepped.  :func:`fly` is this on a fresh simulator of its config.

    ``flight``: fly every step in another simulator instead of the core's closed form
    (``BatchedAirspace.step(..., flight=)``, e.g. :class:`~.bluesky_loop.BlueSkyFlight`); the
    records, counters and conflict log are then those of its positions.

    ``progress``: optional callable ``(n_steps)`` called after each step (a tqdm ``update``).
    ``on_step``: optional callable ``(sim, StepResult, reward)`` called after each step;
    ``reward`` ``[B, M]`` is ``task``'s (:class:`~marl_atc.task.Task`, e.g. to sum the rewards,
    :mod:`.reward_ranking`), None without a task: the protocol itself needs no reward.
    ``nominal_cache``: reuse nominal crossing times across calls flying the same seeds (keyed
    by ``sim.config``'s traffic settings and the seed).
    ``track_separation``: also record the severity of every loss of separation and the NMAC
    events (:class:`~.separation.SeparationLog`: ``RunRecord.los_severity`` / ``nmac_log``,
    else None and those metrics NaN); not with ``flight``, whose track it cannot rebuild.
    Returns one :class:`RunRecord` per airspace, in ``seeds`` order.
    """
    seeds = [int(s) for s in seeds]
    b = len(seeds)
    if b != sim.n_airspaces:
        raise ValueError(f"fly_sim needs one seed per airspace: {b} seeds for "
                         f"{sim.n_airspaces} airspaces")
    if track_separation and flight is not None:
        raise ValueError("track_separation needs the core's own flight: the track of a step "
                         "flown by an ExternalFlight cannot be rebuilt")
    config = sim.config
    sim.reset(seeds=seeds)
    if task is not None:
        task.sync(sim)
    policy.reset(sim, seeds)
    n_max = config.step_limit
    counts = np.zeros((n_max, b), np.int32)
    n = 0
    conflicts = ConflictLog(sim)
    conflicts.update(sim)
    separation = SeparationLog(sim) if track_separation else None
    if separation is not None:
        separation.start(sim)
    if track is not None:
        track.sample(sim)
    while not sim.done.all() and n < n_max:
        actions = policy.act(sim, None)
        if task is not None:
            task.begin_step(sim)
        if separation is not None:
            separation.before_step(sim)
        res = sim.step(actions, flight=flight)
        reward = task.rewards(sim, res) if task is not None else None
        conflicts.update(sim)
        if separation is not None:
            separation.after_step(sim, res)
        if on_step is not None:
            on_step(sim, res, reward)
        counts[n] = sim.present.sum(axis=1)
        n += 1
        if track is not None:
            track.sample(sim)
        if progress is not None:
            progress(1)
    dt = config.airspace.decision_dt_s
    runs = []
    for k in range(b):
        rec = sim.finished_records(k)
        steps_k = int(sim.step_count[k])
        runs.append(RunRecord(records=rec, duration_s=steps_k * dt,
                              crash_events=int(sim.crash_events[k]),
                              los_events=int(sim.los_events[k]), los_pairs=int(sim.los_pairs[k]),
                              predicted_pairs=int(sim.predicted_pairs[k]),
                              n_spawned=int(sim.n_spawned[k]),
                              present_counts=counts[:steps_k, k].copy(),
                              air=config.airspace, los_log=conflicts.events(k),
                              los_severity=None if separation is None
                              else separation.severity.events(k),
                              nmac_log=None if separation is None
                              else separation.nmac.events(k)))
    if compute_nominal:
        attach_nominal_times(runs, config, seeds, nominal_cache)
    return runs


class NominalCache:
    """Nominal crossing times per (traffic settings, seed), indexed by ``agent_id``.

    The traffic of a seed does not depend on the method (the same aircraft enter in the same
    order, so with the same ``agent_id``), so the alone-flights of a seed are computed once and
    reused by every method and checkpoint flying it.  Each reuse checks the aircraft's entry
    time and position against the cached ones.
    """

    def __init__(self) -> None:
        self._by_key: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

    @staticmethod
    def key(config: SimConfig, seed: int) -> tuple:
        t = config.traffic
        return (t.mode, float(t.density), float(t.duration_s), float(t.pairs_per_day_at_1x),
                int(seed))

    def lookup(self, key: tuple, rec: np.ndarray) -> np.ndarray | None:
        hit = self._by_key.get(key)
        if hit is None:
            return None
        entry, times = hit
        ids = rec["agent_id"]
        if ids.size and (ids.max() >= times.size or not np.array_equal(
                entry[ids], np.stack([rec["entry_time_s"], rec["entry_x_m"],
                                      rec["entry_y_m"]], axis=-1))):
            return None
        return times[ids]

    def store(self, key: tuple, rec: np.ndarray, times: np.ndarray) -> None:
        n = int(rec["agent_id"].max()) + 1 if rec.size else 0
        entry = np.full((n, 3), np.nan)
        by_id = np.full(n, np.nan)
        entry[rec["agent_id"]] = np.stack([rec["entry_time_s"], rec["entry_x_m"],
                                           rec["entry_y_m"]], axis=-1)
        by_id[rec["agent_id"]] = times
        self._by_key[key] = (entry, by_id)


def attach_nominal_times(runs: Sequence[RunRecord], config: SimConfig,
                         seeds: Sequence[int] | None = None,
                         cache: NominalCache | None = None) -> None:
    """Set ``nominal_time_s`` of every run from one vectorised alone-flight of all aircraft
    (of one run per distinct seed, when ``seeds`` and a ``cache`` are given)."""
    if not runs:
        return
    if seeds is None or cache is None:
        todo = list(range(len(runs)))
    else:
        todo, pending = [], set()
        for k, (r, s) in enumerate(zip(runs, seeds, strict=True)):
            key = cache.key(config, s)
            if key in pending:
                continue
            times = cache.lookup(key, r.records)
            if times is None:
                todo.append(k)
                pending.add(key)
            else:
                r.nominal_time_s = times
    if todo:
        recs = [runs[k].records for k in todo]
        sizes = np.cumsum([0] + [x.size for x in recs])
        times = nominal_times_for_records(np.concatenate(recs), config.airspace)
        for n, k in enumerate(todo):
            runs[k].nominal_time_s = times[sizes[n]:sizes[n + 1]]
            if cache is not None and seeds is not None:
                cache.store(cache.key(config, seeds[k]), runs[k].records,
                            runs[k].nominal_time_s)
    if cache is not None and seeds is not None:
        for r, s in zip(runs, seeds, strict=True):
            if r.nominal_time_s is None:
                times = cache.lookup(cache.key(config, s), r.records)
                if times is None:  # not the same aircraft after all: compute directly
                    times = nominal_times_for_records(r.records, config.airspace)
                r.nominal_time_s = times


class TwinCache:
    """The no-resolution twin of each (density, seed), flown once and reused: the no-action
    run (``policy="noop"``, docs/model.md §8) or, as an option, the nominal controller's
    (``policy="nominal"``: flight plans followed, no avoidance)."""

    def __init__(self, policy: str = "noop") -> None:
        if policy not in ("noop", "nominal"):
            raise ValueError(f"twin policy must be 'noop' or 'nominal', got {policy!r}")
        self.policy = policy
        self._runs: dict[tuple[float, int], RunRecord] = {}

    def put(self, density: float, seeds: Sequence[int], runs: Sequence[RunRecord]) -> None:
        for s, r in zip(seeds, runs, strict=True):
            self._runs[(float(density), int(s))] = r

    def get(self, density: float, seed: int) -> RunRecord:
        return self._runs[(float(density), int(seed))]

    def missing(self, density: float, seeds: Sequence[int]) -> list[int]:
        """Seeds whose twin at ``density`` has not been flown yet."""
        have = {s for d, s in self._runs if d == float(density)}
        return sorted({int(s) for s in seeds} - have)

    def ensure(self, density: float, seeds: Sequence[int], config: SimConfig,
               progress=None) -> None:
        """Fly the twins still missing for ``seeds`` (one batch)."""
        missing = self.missing(density, seeds)
        if missing:
            pol = NoopPolicy() if self.policy == "noop" else NominalPolicy()
            self.put(density, missing, fly(pol, config, missing, progress=progress,
                                          compute_nominal=False))
