"""The imitation-gap measurements (marl_atc/evaluation/imitation_gap.py)."""

from __future__ import annotations

import pytest

from marl_atc.baselines import make_policy
from marl_atc.evaluation.imitation_gap import agreement, outcome_rows


def test_a_teacher_agrees_with_itself_and_nominal_never_holds():
    same = agreement(make_policy("mvp_goalhold"), make_policy("mvp_goalhold"), hours=0.25,
                     n_airspaces=1)
    assert same.aircraft_steps > 0 and 0 < same.resolution_share < 1
    assert same.all_steps == same.resolution_steps == same.hold_steps == 1.0
    nominal = agreement(make_policy("mvp_goalhold"), make_policy("nominal"), hours=0.25,
                        n_airspaces=1)
    # nominal differs from the teacher exactly on the teacher's resolution steps
    assert nominal.resolution_steps == nominal.hold_steps == nominal.conflict_steps == 0.0
    assert nominal.all_steps == pytest.approx(1.0 - nominal.resolution_share)


def test_outcome_rows_difference_to_the_teacher():
    rows = outcome_rows(make_policy("mvp"), [make_policy("mvp"), make_policy("nominal")], 1.0,
                        [0], 1800.0)
    assert [r["role"] for r in rows] == ["teacher", "student", "student"]
    assert rows[1]["d_solved_pct"] == 0.0 and rows[1]["d_los_per_h"] == 0.0
    assert rows[2]["d_solved_pct"] == rows[2]["solved_pct"] - rows[0]["solved_pct"]
