"""eval/exit_causes.py's counts against a plain loop over the records of a flown day."""

import math
import statistics

import numpy as np

from marl_atc.baselines import make_policy
from marl_atc.evaluation.exit_causes import exit_causes
from marl_atc.evaluation.protocol import day_config, fly
from marl_atc.sim.records import OUTCOME_EXIT


def test_exit_causes_against_loop():
    cfg = day_config(1.5, 3600.0)
    runs = fly(make_policy("mvp"), cfg, [0, 1], compute_nominal=False)
    rec = np.concatenate([r.records for r in runs])
    air = cfg.airspace
    got = exit_causes(rec, air, short_s=500.0)
    n = wrong = alt = spd = hdg = conf = short = 0
    wrong_t, right_t = [], []
    for r in rec:
        if r["outcome"] != OUTCOME_EXIT:
            continue
        n += 1
        t = r["end_time_s"] - r["entry_time_s"]
        if r["correct_exit"]:
            right_t.append(t)
            continue
        wrong += 1
        wrong_t.append(t)
        alt += abs(r["end_z_m"] - r["desired_alt_m"]) >= air.goal_alt_tol_m
        spd += abs(r["end_speed_mps"] - r["desired_speed_mps"]) >= air.goal_speed_tol_mps
        dh = (r["end_heading_deg"] - r["desired_heading_deg"] + 180.0) % 360.0 - 180.0
        hdg += abs(dh) >= air.goal_heading_tol_deg
        conf += r["n_conflicts"] > 0
        short += t < 500.0
    assert n > 0 and wrong > 0
    assert (got.n_exits, got.n_wrong, got.wrong_alt, got.wrong_speed, got.wrong_heading,
            got.wrong_with_conflict, got.wrong_short) == (n, wrong, alt, spd, hdg, conf, short)
    # every wrong exit misses at least one dimension
    assert max(alt, spd, hdg) > 0 and alt + spd + hdg >= wrong
    assert math.isclose(got.wrong_flight_median_s, statistics.median(wrong_t))
    assert math.isclose(got.correct_flight_median_s, statistics.median(right_t))
    assert math.isclose(got.correct_pct, 100.0 * (n - wrong) / n)


def test_exit_causes_cli_rejects_unknown_policy(capsys):
    import importlib.util
    import pathlib

    import pytest
    path = pathlib.Path(__file__).resolve().parent.parent / "eval" / "exit_causes.py"
    spec = importlib.util.spec_from_file_location("exit_causes_cli", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    with pytest.raises(SystemExit) as err:
        mod.main(["not_a_policy"])
    assert err.value.code == 2 and "unknown policy" in capsys.readouterr().err
