"""Why aircraft exit away from their desired state: the wrong exits of a set of runs, split by
the dimension that missed its tolerance and by how long the aircraft flew in the sector.

The correct-exits metric (:func:`marl_atc.evaluation.metrics.correct_exit_pct`) only counts;
this says whether a wrong exit is one a controller could have avoided (a long flight that ended
off its goal) or one the geometry bounds (an aircraft that entered close to where it left).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from marl_atc.sim.config import AirspaceConfig
from marl_atc.sim.geometry import wrap_deg_180
from marl_atc.sim.records import OUTCOME_EXIT


@dataclass(frozen=True)
class ExitCauses:
    """Counts over the exited aircraft of some runs (an aircraft may miss several dimensions)."""

    n_exits: int
    n_wrong: int
    wrong_alt: int
    wrong_speed: int
    wrong_heading: int
    wrong_with_conflict: int        # wrong exits of aircraft that had a loss of separation
    wrong_flight_median_s: float    # median time in the sector of the wrong exits
    correct_flight_median_s: float  # ... and of the correct ones
    wrong_short: int                # wrong exits that flew less than ``short_s``

    @property
    def correct_pct(self) -> float:
        """% of the exits that were correct (the metric's value over exits only)."""
        if not self.n_exits:
            return float("nan")
        return 100.0 * (self.n_exits - self.n_wrong) / self.n_exits


def exit_causes(records: np.ndarray, air: AirspaceConfig, short_s: float = 600.0) -> ExitCauses:
    """:class:`ExitCauses` of ``records`` (``RECORD_DTYPE``, any number of runs concatenated).

    A wrong exit misses a dimension when its final value lies outside the model.md §2 tolerance
    (the same test that sets ``correct_exit``)."""
    ex = records[records["outcome"] == OUTCOME_EXIT]
    wrong = ex[~ex["correct_exit"]]
    right = ex[ex["correct_exit"]]
    flight_s = wrong["end_time_s"] - wrong["entry_time_s"]

    def median(a: np.ndarray) -> float:
        return float(np.median(a)) if a.size else float("nan")

    return ExitCauses(
        n_exits=int(ex.size), n_wrong=int(wrong.size),
        wrong_alt=int(np.count_nonzero(np.abs(wrong["end_z_m"] - wrong["desired_alt_m"])
                                       >= air.goal_alt_tol_m)),
        wrong_speed=int(np.count_nonzero(np.abs(wrong["end_speed_mps"]
                                                - wrong["desired_speed_mps"])
                                         >= air.goal_speed_tol_mps)),
        wrong_heading=int(np.count_nonzero(np.abs(heading_miss_deg(wrong))
                                           >= air.goal_heading_tol_deg)),
        wrong_with_conflict=int(np.count_nonzero(wrong["n_conflicts"])),
        wrong_flight_median_s=median(flight_s),
        correct_flight_median_s=median(right["end_time_s"] - right["entry_time_s"]),
        wrong_short=int(np.count_nonzero(flight_s < short_s)))


def heading_miss_deg(rec: np.ndarray) -> np.ndarray:
    """Final heading minus desired heading in (−180°, 180°] of each record."""
    return wrap_deg_180(rec["end_heading_deg"] - rec["desired_heading_deg"])
