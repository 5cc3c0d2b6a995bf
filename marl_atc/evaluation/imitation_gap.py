"""The imitation gap: a student against its teacher, on the same traffic and in the teacher's
own states.

Two measurements, both on Poisson evaluation traffic:

* **Outcome gap** (:func:`outcome_rows`): the teacher and every student fly the same days
  (``fly`` of the evaluation protocol, same seeds: identical aircraft); the safety and
  efficiency figures of each (% potential conflicts solved, LoS/h, delay, correct exits,
  crashes) and the student's difference to the teacher.
* **Action agreement** (:func:`agreement`): the teacher flies; in every state it reaches, the
  student's greedy action is compared with the teacher's, over all present controllable
  aircraft, over the teacher's *resolution* steps (its action differs from the nominal
  controller's), and over the two kinds of resolution step that the MVP family has: *holds*
  (no current conflict, action 0 held from memory or from the hold rule) and *resolutions*
  proper (a current conflict: the MVP action).

A student that agrees on the resolution steps but not on the holds lacks the teacher's memory
(or its hold rule's inputs); one that disagrees on the resolutions lacks the geometry.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from marl_atc.baselines.simple import sim_nominal_actions
from marl_atc.sim.config import SimConfig
from marl_atc.sim.core import BatchedAirspace

from .metrics import avg_delay_s, conflicts_solved_pct, correct_exit_pct, crashes, los_per_hour
from .protocol import day_config, fly
from .report import median_iqr

__all__ = ["GAP_METRICS", "Agreement", "agreement", "agreement_counts", "outcome_rows"]

#: The figures compared, (column, function of a RunRecord).
GAP_METRICS = (("solved_pct", conflicts_solved_pct), ("los_per_h", los_per_hour),
               ("delay_s", avg_delay_s), ("correct_exit_pct", correct_exit_pct),
               ("crashes", crashes))


def outcome_rows(teacher, students: Sequence, density: float, seeds: Sequence[int],
                 duration_s: float) -> list[dict]:
    """One row per policy (teacher first): the median over ``seeds`` of each
    :data:`GAP_METRICS` figure, and for students ``d_<figure>`` = student − teacher."""
    cfg = day_config(density, duration_s)
    rows = []
    ref: dict[str, float] = {}
    for k, policy in enumerate([teacher, *students]):
        runs = fly(policy, cfg, seeds)
        row = {"method": getattr(policy, "name", str(policy)), "role":
               "teacher" if k == 0 else "student", "density": float(density),
               "runs": len(runs)}
        for col, fn in GAP_METRICS:
            row[col] = median_iqr([fn(r) for r in runs])[0]
        if k == 0:
            ref = {col: row[col] for col, _ in GAP_METRICS}
        else:
            row.update({f"d_{col}": row[col] - ref[col] for col, _ in GAP_METRICS})
        rows.append(row)
    return rows


@dataclass
class Agreement:
    """Shares of aircraft-steps (teacher's states) where the student took the teacher's action."""

    aircraft_steps: int
    resolution_share: float     # teacher's action ≠ nominal, of all steps
    all_steps: float
    resolution_steps: float
    hold_steps: float           # resolution steps where the teacher holds (no current conflict)
    conflict_steps: float       # resolution steps with a current conflict (the MVP action)
    hold_share: float           # holds, of the resolution steps

    def as_dict(self) -> dict[str, float]:
        return dict(self.__dict__)

    @classmethod
    def from_counts(cls, counts: np.ndarray) -> Agreement:
        """The shares of :func:`agreement_counts`' eight counts (0 where a split is empty)."""
        def share(num, den):
            return float(num) / max(1, int(den))

        return cls(aircraft_steps=int(counts[0]), resolution_share=share(counts[2], counts[0]),
                   all_steps=share(counts[1], counts[0]),
                   resolution_steps=share(counts[3], counts[2]),
                   hold_steps=share(counts[5], counts[4]),
                   conflict_steps=share(counts[7], counts[6]),
                   hold_share=share(counts[4], counts[2]))


def agreement_counts(same, live, label, nominal, in_conflict) -> np.ndarray:
    """The eight counts of the agreement split, int64 ``[8]``: all steps, agreed; resolution
    steps (the teacher's action is not nominal's), agreed; holds (resolutions without a current
    conflict), agreed; conflict resolutions, agreed.  Boolean masks (``same``: the student took
    the teacher's action; ``live``: the steps that count) and action arrays of one shape,
    NumPy or torch alike; :meth:`Agreement.from_counts` turns them into shares."""
    resolve = live & (label != nominal)
    conflict = resolve & in_conflict
    hold = resolve & ~in_conflict
    same = same & live
    return np.array([int(m.sum()) for m in (live, same, resolve, same & resolve, hold,
                                             same & hold, conflict, same & conflict)], np.int64)


def agreement(teacher, student, density: float = 1.0, hours: float = 1.0,
              n_airspaces: int = 4, seed: int = 123) -> Agreement:
    """Fly ``teacher`` on ``n_airspaces`` Poisson airspaces of ``hours`` (seeds ``seed …``,
    apart from the evaluation seeds) and compare ``student``'s greedy action with the
    teacher's in each state (module docstring).  ``teacher`` must expose ``last_in_conflict``
    after ``act`` (every MVP-family policy does)."""
    cfg = SimConfig()
    cfg.traffic.mode, cfg.traffic.density = "poisson", float(density)
    cfg.traffic.duration_s = float(hours) * 3600.0
    cfg.grow_slots = True
    sim = BatchedAirspace(cfg, n_airspaces)
    seeds = [seed + k for k in range(n_airspaces)]
    sim.reset(seeds=seeds)
    teacher.reset(sim, seeds)
    student.reset(sim, seeds)
    counts = np.zeros(8, np.int64)
    with torch.no_grad():
        while not sim.done.all():
            label = teacher.act(sim)
            pred = student.act(sim)
            counts += agreement_counts(pred == label, sim.present & sim.controllable, label,
                                       sim_nominal_actions(sim), teacher.last_in_conflict)
            sim.step(label)
    return Agreement.from_counts(counts)
