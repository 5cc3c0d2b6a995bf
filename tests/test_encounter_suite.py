"""The encounter-family suite (marl_atc/evaluation/encounter_suite.py, eval/encounter_suite.py)
against slow, obviously right references: straight flight in a plain loop, a plain pairwise
CPA scan, direct ``protocol.fly`` calls and per-record counting."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import load_script, read_csv

from marl_atc.baselines import make_policy
from marl_atc.evaluation import encounter_suite as es
from marl_atc.evaluation.metrics import correct_exit_pct
from marl_atc.evaluation.protocol import fly
from marl_atc.sim.config import AirspaceConfig
from marl_atc.sim.core import OUTCOME_CRASH, OUTCOME_EXIT
from marl_atc.sim.traffic import load_scenario

AIR = AirspaceConfig()
SCRIPT = Path(__file__).resolve().parents[1] / "eval" / "encounter_suite.py"
CONVERGE = [f"converge_{n}" for n in range(2, 6)]
N_PER_FAMILY = 12


@pytest.fixture(scope="module")
def suite():
    """``N_PER_FAMILY`` encounters of every family at seed 0."""
    return {f: es.generate_family(f, N_PER_FAMILY, seed=0) for f in es.FAMILIES}


def fly_straight_loop(a: dict, t_end_s: float, dt_s: float = 0.1) -> tuple[float, float]:
    """Plain loop: position (x, y) in m of aircraft ``a`` at ``t_end_s``, flown straight from
    its entry (heading 0 = north, clockwise)."""
    x, y, t = a["x_m"], a["y_m"], a["t_s"]
    h = math.radians(a["heading_deg"])
    v = a["speed_mps"]
    while t < t_end_s - 1e-12:
        step = min(dt_s, t_end_s - t)
        x += v * math.sin(h) * step
        y += v * math.cos(h) * step
        t += step
    return x, y


def on_grid(value: float, low: float, high: float, step: float) -> bool:
    k = (value - low) / step
    return low - 1e-9 <= value <= high + 1e-9 and abs(k - round(k)) < 1e-9


def angle_diff_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def test_every_encounter_is_on_the_grids_inside_the_circle_and_separated_at_entry(suite):
    for family, encounters in suite.items():
        for e in encounters:
            assert e.family == family
            for k, a in enumerate(e.aircraft):
                assert math.hypot(a["x_m"], a["y_m"]) < AIR.radius_m, (family, e.index, k)
                assert on_grid(a["z_m"], AIR.alt_min_m, AIR.alt_max_m, AIR.alt_step_m)
                assert on_grid(a["desired_alt_m"], AIR.alt_min_m, AIR.alt_max_m, AIR.alt_step_m)
                for key in ("speed_mps", "desired_speed_mps"):
                    assert on_grid(a[key], AIR.speed_min_mps, AIR.speed_max_mps,
                                   AIR.speed_step_mps)
                for key in ("heading_deg", "desired_heading_deg"):
                    assert on_grid(a[key], 0.0, 355.0, AIR.heading_step_deg)
                assert angle_diff_deg(a["desired_heading_deg"], a["heading_deg"]) <= 30.0 + 1e-9
                assert on_grid(a["t_s"], 0.0, 1e6, AIR.decision_dt_s)
                assert a["pair"] == k
            # the core accepts it as a scenario
            assert load_scenario(e.items(), AIR).table.shape[0] == len(e.aircraft)
            # separation at entry: plain loop over pairs at the later one's entry
            for i, a in enumerate(e.aircraft):
                for b in e.aircraft[i + 1:]:
                    t = max(a["t_s"], b["t_s"])
                    (xa, ya), (xb, yb) = fly_straight_loop(a, t), fly_straight_loop(b, t)
                    assert (math.hypot(xa - xb, ya - yb) >= es.ENTRY_SEP_H_M - 1.0
                            or abs(a["z_m"] - b["z_m"]) >= es.ENTRY_SEP_Z_M), (family, e.index)


@pytest.mark.parametrize("family", CONVERGE + ["level_change"])
def test_converging_aircraft_reach_p_at_t(suite, family):
    for e in suite[family]:
        n = len(e.aircraft)
        if family == "level_change":
            assert 2 <= n <= 4
        else:
            assert n == int(family.split("_")[1])
        assert math.hypot(e.meet_x_m, e.meet_y_m) <= es.MEET_RADIUS_M
        assert es.MEET_TIME_RANGE_S[0] <= e.meet_t_s <= es.MEET_TIME_RANGE_S[1]
        for a in e.aircraft:
            x, y = fly_straight_loop(a, e.meet_t_s)
            assert math.hypot(x - e.meet_x_m, y - e.meet_y_m) < 1.0, (family, e.index)
        headings = [a["heading_deg"] for a in e.aircraft]
        for i in range(n):
            for j in range(i + 1, n):
                assert angle_diff_deg(headings[i], headings[j]) >= es.MIN_HEADING_SEP_DEG


@pytest.mark.parametrize("family", CONVERGE)
def test_converge_levels_are_nearby_and_kept(suite, family):
    for e in suite[family]:
        z = [a["z_m"] for a in e.aircraft]
        assert max(z) - min(z) <= 400.0
        assert all(a["t_s"] == 0.0 for a in e.aircraft)
        assert all(a["desired_alt_m"] == a["z_m"] for a in e.aircraft)


def test_level_changers_cross_the_others_level(suite):
    for e in suite["level_change"]:
        n = len(e.aircraft)
        assert 1 <= len(e.changers) <= n - 1
        level = {a["z_m"] for k, a in enumerate(e.aircraft) if k not in e.changers}
        assert len(level) == 1
        level_m = level.pop()
        for k, a in enumerate(e.aircraft):
            if k not in e.changers:
                assert a["desired_alt_m"] == level_m and a["t_s"] == 0.0
                continue
            start, goal = a["z_m"] - level_m, a["desired_alt_m"] - level_m
            assert start * goal < 0, "a changer wants the other side of the level"
            assert min(abs(start), abs(goal)) >= es.CHANGER_MIN_OFFSET_M
            lead_s = e.meet_t_s - a["t_s"]
            assert es.CHANGER_LEAD_RANGE_S[0] <= lead_s <= es.CHANGER_LEAD_RANGE_S[1] + 5.0


def test_random_encounters_hold_a_pair_with_cpa_inside_c2(suite):
    lookahead_s, dt_s = 300.0, 0.1
    # the scan's worst miss of the true minimum distance is rel_speed·dt/2
    slack_m = 2 * AIR.speed_max_mps * dt_s / 2
    for e in suite["random"]:
        n = len(e.aircraft)
        assert 3 <= n <= 6
        assert all(a["t_s"] == 0.0 for a in e.aircraft)
        for a in e.aircraft:
            # plain loop: straight flight stays inside the circle for MIN_TIME_INSIDE_S
            x, y, h = a["x_m"], a["y_m"], math.radians(a["heading_deg"])
            for _ in range(int(es.MIN_TIME_INSIDE_S)):
                x += a["speed_mps"] * math.sin(h) * 1.0
                y += a["speed_mps"] * math.cos(h) * 1.0
                assert math.hypot(x, y) <= AIR.radius_m
        # plain loop: every aircraft flown straight in steps of dt, every pair checked each step
        pos = [[a["x_m"], a["y_m"]] for a in e.aircraft]
        found = False
        for _ in range(int(lookahead_s / dt_s) + 1):
            for i in range(n):
                for j in range(i + 1, n):
                    a, b = e.aircraft[i], e.aircraft[j]
                    if (abs(a["z_m"] - b["z_m"]) < AIR.c2_half_height_m
                            and math.hypot(pos[i][0] - pos[j][0], pos[i][1] - pos[j][1])
                            < AIR.c2_radius_m + slack_m
                            and math.hypot(*pos[i]) < AIR.radius_m
                            and math.hypot(*pos[j]) < AIR.radius_m):
                        found = True
            if found:
                break
            for k, a in enumerate(e.aircraft):
                h = math.radians(a["heading_deg"])
                pos[k][0] += a["speed_mps"] * math.sin(h) * dt_s
                pos[k][1] += a["speed_mps"] * math.cos(h) * dt_s
        assert found, e.index
        i, j = e.conflict_pair
        assert 0 <= i < j < n


def test_generator_is_deterministic_and_seeded_per_encounter():
    for family in es.FAMILIES:
        a = es.generate_family(family, 4, seed=3)
        assert a == es.generate_family(family, 4, seed=3)
        # encounter k does not depend on how many are drawn
        assert a[:2] == es.generate_family(family, 2, seed=3)
        assert [e.aircraft for e in a] != [e.aircraft for e in es.generate_family(family, 4, 4)]
        assert len({e.flight_seed for e in a}) == 4
    # a family's encounters do not depend on the other families of the suite
    both = es.generate_suite(["random", "converge_3"], 3, seed=1)
    assert both[3:] == es.generate_family("converge_3", 3, seed=1)
    # no global seeding: the global generator's state is untouched
    state = np.random.get_state()[1].copy()
    es.generate_family("random", 2)
    assert np.array_equal(state, np.random.get_state()[1])


def test_bad_family_and_count_raise():
    with pytest.raises(ValueError, match="unknown encounter family"):
        es.generate_family("spiral", 2)
    with pytest.raises(ValueError, match="unknown encounter family"):
        es.generate_suite(["converge_2", "spiral"], 2)
    with pytest.raises(ValueError, match=">= 0"):
        es.generate_family("random", -1)
    with pytest.raises(ValueError, match="batch_size"):
        es.fly_encounters(make_policy("nominal"), [], batch_size=0)


def _few(suite, per_family: int = 2):
    return [e for f in es.FAMILIES for e in suite[f][:per_family]]


@pytest.mark.parametrize("name", ["nominal", "mvp"])
def test_batched_suite_equals_direct_fly_calls(suite, name):
    encounters = _few(suite)
    policy = make_policy(name)
    got = es.fly_encounters(policy, encounters, batch_size=5)
    assert [(r.family, r.index) for r in got] == [(e.family, e.index) for e in encounters]
    for rec, e in zip(got, encounters, strict=True):
        cfg = es.encounter_config(e.aircraft, es.DEFAULT_STEP_LIMIT)
        (run,) = fly(policy, cfg, [e.flight_seed], compute_nominal=False)
        out = run.records["outcome"]
        assert rec.los_events == run.los_events
        assert rec.crash_events == run.crash_events
        assert rec.n_exited == int((out == OUTCOME_EXIT).sum())
        assert rec.n_crashed == int((out == OUTCOME_CRASH).sum())
        assert rec.n_exited + rec.n_crashed + rec.n_truncated == len(e.aircraft)
        assert rec.duration_s == run.duration_s
        assert rec.correct_exit_pct == pytest.approx(correct_exit_pct(run), nan_ok=True)
        assert np.array_equal(rec.run.records, run.records)
    if name == "nominal":
        # the nominal controller does not avoid: a converging family must lose separation
        assert sum(r.los_events for r in got if r.family == "converge_5") > 0


def _tiny_checkpoint(path: Path) -> Path:
    import torch

    from marl_atc.checkpoint import save_checkpoint
    from marl_atc.models import GraphNet, ModelConfig
    from marl_atc.sim import obs_dim

    torch.manual_seed(0)
    net = GraphNet(obs_dim(0), 7, "gat")
    cfg = {"model": dataclasses.asdict(ModelConfig(layer="gat")), "sim": {"n_intruders": 0},
           "density": 1.0}
    return save_checkpoint(path, {"format_version": 1, "actor": net.state_dict(), "critic": {},
                                  "optimizer": {}, "rng": {}, "config": cfg, "counters": {},
                                  "actor_spec": {"obs_dim": obs_dim(0), "n_actions": 7}})


def test_learned_policy_batched_equals_one_at_a_time(suite, tmp_path, one_torch_thread):
    policy = make_policy(str(_tiny_checkpoint(tmp_path / "ck.pt")))
    encounters = [suite["converge_3"][0], suite["level_change"][0], suite["random"][0]]
    a = es.fly_encounters(policy, encounters, batch_size=3, step_limit=200)
    b = es.fly_encounters(policy, encounters, batch_size=1, step_limit=200)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.run.records, y.run.records)
        assert (x.los_events, x.crash_events) == (y.los_events, y.crash_events)


def test_summary_against_per_record_counts(suite):
    encounters = _few(suite, 3)
    records = []
    for name in ("nominal", "mvp"):
        records += es.fly_encounters(make_policy(name), encounters, batch_size=64)
    rows = es.summarise(records)
    assert [(r["controller"], r["family"]) for r in rows] == [
        (c, f) for c in ("nominal", "mvp") for f in [*es.FAMILIES, "all"]]
    for row in rows:
        sel = [r for r in records if r.controller == row["controller"]
               and (row["family"] == "all" or r.family == row["family"])]
        correct = exited_or_crashed = 0
        for r in sel:
            for rec in r.run.records:
                if rec["outcome"] in (OUTCOME_EXIT, OUTCOME_CRASH):
                    exited_or_crashed += 1
                    correct += bool(rec["correct_exit"]) and rec["outcome"] == OUTCOME_EXIT
        assert row["encounters"] == len(sel)
        assert row["encounters_with_los"] == sum(1 for r in sel if r.los_events > 0)
        assert row["los_events"] == sum(r.los_events for r in sel)
        assert row["crash_events"] == sum(r.crash_events for r in sel)
        assert row["aircraft"] == exited_or_crashed
        assert row["correct_exit_pct"] == pytest.approx(100.0 * correct / exited_or_crashed)
    md = es.summary_markdown(rows, {"seed": 0})
    assert md.count("\n| nominal |") == len(es.FAMILIES) + 1


# ------------------------------------------------------------------ the command line
@pytest.fixture(scope="module")
def cli():
    return load_script(SCRIPT, "encounter_suite_cli")


def test_cli_writes_the_files_and_refuses_to_overwrite(cli, tmp_path, capsys):
    out = tmp_path / "suite"
    argv = ["--controllers", "nominal", "mvp", "--families", "converge_3", "random",
            "--per-family", "2", "--seed", "5", "--out", str(out)]
    assert cli.main(argv) == 0
    for name in cli.OUTPUT_FILES:
        assert (out / name).is_file(), name
    enc = read_csv(out / "encounters.csv")
    assert list(enc[0]) == list(es.ENCOUNTER_COLUMNS)
    assert len(enc) == 2 * 2 * 2
    assert {(r["controller"], r["family"]) for r in enc} == {
        (c, f) for c in ("nominal", "mvp") for f in ("converge_3", "random")}
    summary = read_csv(out / "summary.csv")
    assert list(summary[0]) == list(es.SUMMARY_COLUMNS)
    assert len(summary) == 2 * 3
    assert "| mvp | random |" in (out / "summary.md").read_text()
    # same figures as the library
    direct = es.fly_encounters(make_policy("mvp"),
                               es.generate_suite(["converge_3", "random"], 2, seed=5))
    assert [int(r["los_events"]) for r in enc if r["controller"] == "mvp"] == [
        r.los_events for r in direct]
    before = (out / "summary.csv").read_text()
    capsys.readouterr()
    assert cli.main(argv) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert (out / "summary.csv").read_text() == before
    assert cli.main(argv + ["--overwrite"]) == 0
    assert not list(out.glob(".*.tmp"))


@pytest.mark.parametrize("args, message", [
    (["--families", "spiral"], "unknown encounter family"),
    (["--per-family", "0"], "must be a positive integer"),
    (["--per-family", "-3"], "must be a positive integer"),
    (["--step-limit", "0"], "must be a positive integer"),
])
def test_cli_bad_arguments_exit_2(cli, tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as err:
        cli.main(["--controllers", "nominal", "--out", str(tmp_path / "x"), *args])
    assert err.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_cli_missing_checkpoint_and_unknown_controller_exit_2(cli, tmp_path, capsys):
    out = tmp_path / "x"
    assert cli.main(["--controllers", "nominal", str(tmp_path / "nope.pt"), "--out",
                     str(out)]) == 2
    err = capsys.readouterr().err
    assert "nope.pt" in err and "not found" in err
    assert cli.main(["--controllers", "no_such_rule", "--out", str(out)]) == 2
    assert "unknown policy" in capsys.readouterr().err
    assert not out.exists()
