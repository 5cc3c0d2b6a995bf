"""The stress suite (marl_atc/evaluation/stress.py, eval/stress.py) against plain references:
straight flight and closest approach in plain Python loops over aircraft and pairs, direct
single-airspace ``protocol.fly`` calls, and a toy objective for the cross-entropy method."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import load_script, read_csv

from marl_atc.baselines import make_policy
from marl_atc.evaluation import stress as st
from marl_atc.evaluation.encounter_suite import ENTRY_MARGIN_M, encounter_config
from marl_atc.evaluation.metrics import avg_extra_maneuvers, correct_exit_pct
from marl_atc.evaluation.protocol import fly
from marl_atc.sim.config import AirspaceConfig
from marl_atc.sim.core import OUTCOME_CRASH, OUTCOME_EXIT, BatchedAirspace
from marl_atc.sim.traffic import load_scenario

AIR = AirspaceConfig()
SCRIPT = Path(__file__).resolve().parents[1] / "eval" / "stress.py"
SIZES = (2, 3, 4, 8, 16, 24)


def straight(a: dict, t_s: float) -> tuple[float, float]:
    """Plain math: (x, y) in m of aircraft ``a`` at ``t_s`` flown straight from its entry."""
    h = math.radians(a["heading_deg"])
    d = a["speed_mps"] * (t_s - a["t_s"])
    return a["x_m"] + d * math.sin(h), a["y_m"] + d * math.cos(h)


def cpa(p1, v1, p2, v2) -> tuple[float, float]:
    """Plain closest point of approach of two straight 2-D tracks: (time from now, distance)."""
    rx, ry, wx, wy = p1[0] - p2[0], p1[1] - p2[1], v1[0] - v2[0], v1[1] - v2[1]
    ww = wx * wx + wy * wy
    t = -(rx * wx + ry * wy) / ww if ww > 0 else 0.0
    return t, math.hypot(rx + t * wx, ry + t * wy)


def on_grid(value: float, low: float, high: float, step: float) -> bool:
    k = (value - low) / step
    return low - 1e-9 <= value <= high + 1e-9 and abs(k - round(k)) < 1e-9


def angle_diff_deg(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


# ------------------------------------------------------------------ the geometries
@pytest.mark.parametrize("family", list(st.FAMILIES))
def test_sizes_give_n_aircraft_inside_the_sector_on_the_grids(family):
    for size in SIZES:
        for variant in range(3):
            case = st.generate_case(family, size, variant, seed=0)
            assert case.size == size == len(case.aircraft)
            assert case.case_id == f"{family}_n{size}_v{variant}"
            changers = case.params.get("changers", ())
            for k, a in enumerate(case.aircraft):
                assert math.hypot(a["x_m"], a["y_m"]) <= AIR.radius_m - ENTRY_MARGIN_M + 1e-6
                assert on_grid(a["z_m"], AIR.alt_min_m, AIR.alt_max_m, AIR.alt_step_m)
                assert on_grid(a["speed_mps"], AIR.speed_min_mps, AIR.speed_max_mps,
                               AIR.speed_step_mps)
                assert on_grid(a["t_s"], 0.0, 1e6, AIR.decision_dt_s)
                assert a["desired_speed_mps"] == a["speed_mps"]
                assert a["desired_heading_deg"] == a["heading_deg"]
                if k not in changers:
                    assert a["desired_alt_m"] == a["z_m"]
            # the meeting point lies in the sector
            assert math.hypot(case.meet_x_m, case.meet_y_m) <= st.VARIANT_OFFSET_M + 1e-6
            assert load_scenario(case.items(), AIR).table.shape[0] == size
            # separated at entry: plain loop over pairs at the later one's entry
            for i, a in enumerate(case.aircraft):
                for b in case.aircraft[i + 1:]:
                    t = max(a["t_s"], b["t_s"])
                    (xa, ya), (xb, yb) = straight(a, t), straight(b, t)
                    assert (math.hypot(xa - xb, ya - yb) >= 20_000.0 - 1.0
                            or abs(a["z_m"] - b["z_m"]) >= 700.0), (family, size, variant)


def test_variant_zero_is_canonical_and_variants_are_seeded():
    for family in st.FAMILIES:
        c = st.generate_case(family, 8, 0, seed=0)
        assert (c.meet_x_m, c.meet_y_m, c.meet_t_s) == (0.0, 0.0, st.CANONICAL_T_S[family])
        assert c.params["speed_mps"] == 230.0 and c.params["level_m"] == 8000.0
        # the canonical case does not depend on the seed; its flight seed does
        d = st.generate_case(family, 8, 0, seed=5)
        assert d.aircraft == c.aircraft and d.flight_seed != c.flight_seed
        v1 = st.generate_case(family, 8, 1, seed=0)
        assert v1 == st.generate_case(family, 8, 1, seed=0)
        assert v1.aircraft != st.generate_case(family, 8, 1, seed=1).aircraft
    cases = st.generate_cases(["wall", "circle"], [4, 8], variants=2, seed=3)
    assert [c.case_id for c in cases] == [f"{f}_n{n}_v{k}" for f in ("wall", "circle")
                                          for n in (4, 8) for k in range(2)]
    assert cases[5] == st.generate_case("circle", 4, 1, seed=3)


def test_bad_family_and_size_raise():
    with pytest.raises(ValueError, match="unknown stress family"):
        st.generate_case("spiral", 4)
    with pytest.raises(ValueError, match="at least 2"):
        st.generate_case("circle", 1)
    # 40 aircraft abreast do not fit; 48 on the circle are closer than the entry separation
    with pytest.raises(ValueError, match="does not fit|entry separation"):
        st.generate_case("wall", 40)
    with pytest.raises(ValueError, match="entry separation"):
        st.generate_case("circle", 48)
    # circle_level at 14: the wrap-around puts two climbers next to each other at one level
    with pytest.raises(ValueError, match="entry separation"):
        st.generate_case("circle_level", 14)


@pytest.mark.parametrize("size, variant", [(4, 0), (16, 0), (24, 0), (8, 2)])
def test_circle_meets_at_the_centre_at_one_time_when_flown_straight(size, variant):
    case = st.generate_case("circle", size, variant, seed=0)
    t_meet = case.meet_t_s
    p = (case.meet_x_m, case.meet_y_m)
    for a in case.aircraft:   # plain math: every aircraft is at P at T
        x, y = straight(a, t_meet)
        assert math.hypot(x - p[0], y - p[1]) < 1.0
        assert a["z_m"] == case.aircraft[0]["z_m"]
    # Fly the simulator without actions up to one step before T, then the plain closest
    # approach of every pair from the flown state: within 1 m, at T.
    sim = BatchedAirspace(encounter_config(case.aircraft), 1)
    sim.reset(seeds=[case.flight_seed])
    dt = AIR.decision_dt_s
    for _ in range(int(round(t_meet / dt)) - 1):
        sim.step(np.zeros((1, sim.n_slots), np.int64))
    assert int(sim.present[0].sum()) == size and int(sim.crash_events[0]) == 0
    idx = np.flatnonzero(sim.present[0])
    pos = [(float(sim.x_m[0, k]), float(sim.y_m[0, k])) for k in idx]
    vel = [(float(sim.speed_mps[0, k] * math.sin(math.radians(sim.heading_deg[0, k]))),
            float(sim.speed_mps[0, k] * math.cos(math.radians(sim.heading_deg[0, k]))))
           for k in idx]
    for i in range(size):
        for j in range(i + 1, size):
            t, d = cpa(pos[i], vel[i], pos[j], vel[j])
            assert d < 1.0 and t == pytest.approx(dt, abs=1e-3), (i, j)
    # ...and the nominal controller (no avoidance) crashes every pair there
    (run,) = fly(make_policy("nominal"), encounter_config(case.aircraft), [case.flight_seed],
                 compute_nominal=False)
    assert run.crash_events == size * (size - 1) // 2


@pytest.mark.parametrize("size, variant", [(8, 0), (9, 0), (24, 0), (16, 1)])
def test_wall_fronts_are_parallel_and_opposite(size, variant):
    case = st.generate_case("wall", size, variant, seed=0)
    n_a, n_b = case.params["fronts"]
    assert (n_a, n_b) == ((size + 1) // 2, size // 2)
    front_a, front_b = case.aircraft[:n_a], case.aircraft[n_a:]
    h = front_a[0]["heading_deg"]
    assert all(a["heading_deg"] == h for a in front_a)
    assert all(angle_diff_deg(b["heading_deg"], h + 180.0) < 1e-9 for b in front_b)
    ux, uy = math.sin(math.radians(h)), math.cos(math.radians(h))
    for front in (front_a, front_b):
        # abreast: every aircraft of a front on one line across the direction of flight
        along = [a["x_m"] * ux + a["y_m"] * uy for a in front]
        assert max(along) - min(along) < 1e-6
        across = sorted(a["x_m"] * uy - a["y_m"] * ux for a in front)
        for k in range(1, len(across)):
            assert across[k] - across[k - 1] == pytest.approx(st.WALL_SPACING_M)
    # the (P-centred) front A is centred on P's track
    mid = sum(a["x_m"] * uy - a["y_m"] * ux for a in front_a) / n_a
    assert mid == pytest.approx(case.meet_x_m * uy - case.meet_y_m * ux, abs=1e-6)
    # the fronts are 2·v·T apart and meet at T, each B aircraft head-on to an A aircraft
    v, t_meet = case.params["speed_mps"], case.meet_t_s
    gap = (sum(b["x_m"] * ux + b["y_m"] * uy for b in front_b) / n_b
           - sum(a["x_m"] * ux + a["y_m"] * uy for a in front_a) / n_a)
    assert gap == pytest.approx(2 * v * t_meet)
    met = 0
    for a in front_a:
        xa, ya = straight(a, t_meet)
        met += min(math.hypot(xa - xb, ya - yb) for xb, yb in
                   (straight(b, t_meet) for b in front_b)) < 1.0
    assert met == n_b


@pytest.mark.parametrize("size, variant", [(8, 0), (7, 0), (16, 2)])
def test_trail_crossing_streams_cross_at_p_in_trail(size, variant):
    case = st.generate_case("trail_crossing", size, variant, seed=0)
    n_a, _ = case.params["streams"]
    trail_s, cross = case.params["trail_s"], case.params["crossing_deg"]
    assert trail_s * case.params["speed_mps"] >= st.TRAIL_SPACING_M
    streams = [case.aircraft[:n_a], case.aircraft[n_a:]]
    assert angle_diff_deg(streams[1][0]["heading_deg"],
                          streams[0][0]["heading_deg"]) == pytest.approx(min(cross, 360 - cross))
    p = (case.meet_x_m, case.meet_y_m)
    for stream in streams:
        for k, a in enumerate(stream):
            assert a["heading_deg"] == stream[0]["heading_deg"]
            assert (a["x_m"], a["y_m"]) == (stream[0]["x_m"], stream[0]["y_m"])
            assert a["t_s"] == k * trail_s
            x, y = straight(a, case.meet_t_s + k * trail_s)
            assert math.hypot(x - p[0], y - p[1]) < 1.0


def test_circle_level_changers_cross_the_level_at_t():
    case = st.generate_case("circle_level", 8, 0, seed=0)
    assert (case.meet_x_m, case.meet_y_m) == (0.0, 0.0)
    level = case.params["level_m"]
    changers = case.params["changers"]
    assert changers == (1, 3, 5, 7)
    nominal = make_policy("nominal")
    dt = AIR.decision_dt_s
    for k, a in enumerate(case.aircraft):
        if k in changers:
            sign = 1.0 if k % 4 == 1 else -1.0  # climbers, then descenders
            assert a["z_m"] == level - sign * st.CHANGER_OFFSET_M
            assert a["desired_alt_m"] == level + sign * st.CHANGER_OFFSET_M
            assert a["t_s"] == case.meet_t_s - st.CHANGER_LEAD_S
        else:
            assert a["z_m"] == a["desired_alt_m"] == level and a["t_s"] == 0.0
        # Flown alone under the nominal controller (with the others the uncontrollable rule
        # would freeze it inside C2), a changer is one 100 m step short of L one step before
        # T, on its radial, and at L at T: the flight-plan pace crosses L at P at T.
        if k not in changers:
            continue
        sim = BatchedAirspace(encounter_config([a]), 1)
        sim.reset(seeds=[case.flight_seed])
        nominal.reset(sim, [case.flight_seed])
        for _ in range(int(round(case.meet_t_s / dt)) - 1):
            sim.step(nominal.act(sim, None))
        (m,) = np.flatnonzero(sim.present[0])
        assert float(sim.z_m[0, m]) == pytest.approx(level - sign * AIR.alt_step_m, abs=1.0)
        # (the climb's path angle costs ground speed: ~125 m, half a second, behind)
        assert math.hypot(float(sim.x_m[0, m]), float(sim.y_m[0, m])) == pytest.approx(
            case.params["speed_mps"] * dt, abs=200.0)
        sim.step(nominal.act(sim, None))
        assert float(sim.z_m[0, m]) == pytest.approx(level, abs=1.0)


# ------------------------------------------------------------------ flying
def _some_cases():
    return ([st.generate_case(f, n, 0) for f in st.FAMILIES for n in (4, 8)]
            + [st.generate_case("circle_level", 6, 1), st.generate_case("wall", 5, 1)])


@pytest.mark.parametrize("name", ["nominal", "mvp"])
def test_batched_figures_equal_single_airspace_flights(name):
    cases = _some_cases()
    policy = make_policy(name)
    got = st.fly_cases([(name, policy)], cases)
    alone = st.fly_cases([(name, policy)], cases, batch_size=1)
    assert [r.case_id for r in got] == [c.case_id for c in cases]
    for rec, one, case in zip(got, alone, cases, strict=True):
        (run,) = fly(policy, encounter_config(case.aircraft), [case.flight_seed],
                     compute_nominal=False)
        assert np.array_equal(rec.run.records, run.records)
        assert (rec.los_events, rec.los_pairs, rec.crash_events) == (
            run.los_events, run.los_pairs, run.crash_events)
        assert rec.n_exited + rec.n_crashed + rec.n_truncated == case.size
        assert rec.correct_exit_pct == pytest.approx(correct_exit_pct(run), nan_ok=True)
        assert rec.extra_maneuvers == pytest.approx(avg_extra_maneuvers(run), nan_ok=True)
        assert rec.duration_s == run.duration_s
        assert rec.closest_c2_ratio == one.closest_c2_ratio
        assert (rec.closest_c2_ratio < 1.0) == (rec.los_events > 0 or rec.crash_events > 0)
    if name == "nominal":   # no avoidance: every geometry of the suite ends in a crash
        assert all(r.crash_events > 0 for r in got)


def test_learned_policy_batched_equals_alone(tmp_path, one_torch_thread):
    from test_encounter_suite import _tiny_checkpoint

    policy = make_policy(str(_tiny_checkpoint(tmp_path / "ck.pt")))
    cases = [st.generate_case("circle", 4, 1), st.generate_case("trail_crossing", 4, 0)]
    a = st.fly_cases([("tiny", policy)], cases, step_limit=200)
    b = st.fly_cases([("tiny", policy)], cases, step_limit=200, batch_size=1)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.run.records, y.run.records)
        assert (x.los_events, x.crash_events, x.closest_c2_ratio) == (
            y.los_events, y.crash_events, y.closest_c2_ratio)


def test_summary_against_per_record_counts():
    cases = st.generate_cases(["circle", "wall"], [4, 8], variants=2)
    records = st.fly_cases([("nominal", make_policy("nominal")), ("mvp", make_policy("mvp"))],
                           cases)
    rows = st.summarise(records)
    assert [(r["family"], r["size"], r["controller"]) for r in rows] == [
        (f, n, c) for f in ("circle", "wall") for n in (4, 8) for c in ("nominal", "mvp")]
    for row in rows:
        sel = [r for r in records if (r.family, r.size, r.controller)
               == (row["family"], row["size"], row["controller"])]
        assert row["cases"] == 2
        assert row["los_events"] == sum(r.los_events for r in sel)
        assert row["crash_events"] == sum(r.crash_events for r in sel)
        finished = correct = 0
        for r in sel:   # per aircraft record
            for rec in r.run.records:
                if rec["outcome"] in (OUTCOME_EXIT, OUTCOME_CRASH):
                    finished += 1
                    correct += bool(rec["correct_exit"]) and rec["outcome"] == OUTCOME_EXIT
        assert row["aircraft"] == finished
        assert row["correct_exit_pct"] == pytest.approx(100.0 * correct / finished)
    md = st.summary_markdown(rows, [], {"seed": 0})
    assert md.count("| mvp | 2 |") == 4   # the full table: mvp, 2 cases, per family × size
    # the compact table: one line per family × size, a column per controller
    compact = st.compact_markdown(rows)
    assert compact[0] == "| Family | N | nominal | mvp |" and len(compact) == 2 + 4
    first = rows[0]
    assert compact[2].startswith(f"| circle | 4 | {first['los_events']} / "
                                 f"{first['crash_events']} / ")


# ------------------------------------------------------------------ the search
def _toy(center: np.ndarray):
    def objective(u: np.ndarray, _it: int) -> np.ndarray:
        return -((u - center) ** 2).sum(axis=1)

    return objective


def test_cem_is_deterministic_and_improves_on_a_toy_objective():
    center = np.array([0.1, 0.9, 0.3, 0.7, 0.5])
    run = st.cross_entropy_search(_toy(center), 5, seed=4, iterations=8, population=32,
                                  elite_frac=0.2)
    again = st.cross_entropy_search(_toy(center), 5, seed=4, iterations=8, population=32,
                                    elite_frac=0.2)
    other = st.cross_entropy_search(_toy(center), 5, seed=5, iterations=8, population=32,
                                    elite_frac=0.2)
    assert np.array_equal(run.samples, again.samples) and np.array_equal(run.scores,
                                                                         again.scores)
    assert not np.array_equal(run.samples, other.samples)
    assert run.samples.shape == (8, 32, 5) and run.mean.shape == (9, 5)
    assert ((run.samples >= 0) & (run.samples <= 1)).all()
    # the best score never drops, and it improves on the uniform first iteration
    assert (np.diff(run.best_history) >= 0).all()
    assert run.best_history[-1] > run.best_history[0]
    assert run.best_history[-1] == run.scores.max()
    # the sampling distribution moved to the optimum and narrowed
    assert np.abs(run.mean[-1] - center).max() < 0.1
    assert (run.std[-1] < run.std[0]).all()
    it, i, score = run.top(1)[0]
    assert score == run.scores[it, i] == run.scores.max()


def test_cem_never_keeps_infeasible_candidates():
    def objective(u, _it):
        s = u[:, 0].copy()
        s[u[:, 1] > 0.5] = -np.inf   # the half with u1 > 1/2 is infeasible
        return s

    run = st.cross_entropy_search(objective, 2, seed=0, iterations=4, population=16)
    assert all(run.samples[it, i, 1] <= 0.5 for it, i, _ in run.top(64))
    assert run.mean[-1][1] < 0.5
    with pytest.raises(ValueError, match="elite_frac"):
        st.cross_entropy_search(objective, 2, elite_frac=0.0)


def _record(los: int, closest: float) -> st.StressRecord:
    return st.StressRecord(
        controller="x", case_id="c", family="search", size=3, variant=0, flight_seed=0,
        n_aircraft=3, crash_events=0, los_events=los, los_pairs=los, n_exited=3, n_crashed=0,
        n_truncated=0, n_correct_exit=3, correct_exit_pct=100.0, extra_maneuvers=0.0,
        closest_c2_ratio=closest, duration_s=1.0, run=None)


def test_differential_score_sign_convention():
    # A lost separation twice, B never: positive, integer part = the LoS difference
    assert round(st.differential_score(_record(2, 0.5), _record(0, 1.5))) == 2
    assert st.differential_score(_record(2, 0.5), _record(0, 1.5)) > 0
    assert st.differential_score(_record(0, 1.5), _record(2, 0.5)) < 0
    # equal LoS: the one that came closer scores higher as A; the tie-breaker stays under 1/2
    assert st.differential_score(_record(0, 1.1), _record(0, 2.0)) > 0
    assert abs(st.differential_score(_record(0, 0.0), _record(0, math.inf))) < 0.5
    assert st.differential_score(_record(1, math.inf), _record(0, 0.0)) > 0.5


def test_decoded_search_cases_converge_inside_the_sector():
    rng = np.random.default_rng(0)
    for _ in range(50):
        d = st.decode_search_case(rng.uniform(size=st.SEARCH_DIM))
        n = len(d["aircraft"])
        assert 3 <= n <= 6 and d["feasible"]
        for a, dt in zip(d["aircraft"], d["params"]["arrival_offset_s"], strict=True):
            assert math.hypot(a["x_m"], a["y_m"]) < AIR.radius_m - ENTRY_MARGIN_M
            x, y = straight(a, d["meet_t_s"] + dt)
            assert math.hypot(x - d["meet_x_m"], y - d["meet_y_m"]) < 1.0
            assert on_grid(a["heading_deg"], 0.0, 355.0, AIR.heading_step_deg)
            assert on_grid(a["z_m"], AIR.alt_min_m, AIR.alt_max_m, AIR.alt_step_m)
    with pytest.raises(ValueError, match="shape"):
        st.decode_search_case(np.zeros(3))


def test_differential_search_sign_and_determinism():
    nominal, mvp = ("nominal", make_policy("nominal")), ("mvp", make_policy("mvp"))
    kw = dict(seed=2, iterations=2, population=4, n_worst=2, step_limit=300)
    # nominal never avoids: on converging encounters it loses separation where MVP does not
    bad_nominal = st.differential_search(nominal, mvp, **kw)
    assert bad_nominal.worst and bad_nominal.worst[0].score >= 1
    for w in bad_nominal.worst:
        assert w.record_a.controller == "nominal" and w.record_b.controller == "mvp"
        assert round(w.score) == w.record_a.los_events - w.record_b.los_events
        assert w.score == st.differential_score(w.record_a, w.record_b)
        assert w.score == bad_nominal.cem.scores[w.iteration, w.index]
    scores = [w.score for w in bad_nominal.worst]
    assert scores == sorted(scores, reverse=True)
    again = st.differential_search(nominal, mvp, **kw)
    assert np.array_equal(again.cem.scores, bad_nominal.cem.scores)
    assert [w.case for w in again.worst] == [w.case for w in bad_nominal.worst]
    # the reverse direction: MVP worse than nominal is (near) impossible here
    bad_mvp = st.differential_search(mvp, nominal, **kw)
    assert bad_mvp.cem.scores.max() < bad_nominal.cem.scores.max()


# ------------------------------------------------------------------ the command line
@pytest.fixture(scope="module")
def cli():
    return load_script(SCRIPT, "stress_cli")


def test_cli_writes_the_files_and_refuses_to_overwrite(cli, tmp_path, capsys):
    out = tmp_path / "stress"
    argv = ["--controllers", "nominal", "mvp", "--families", "circle", "wall", "--sizes", "4",
            "8", "--search-against", "nominal", "--search-iterations", "1",
            "--search-population", "3", "--worst", "1", "--step-limit", "300", "--out",
            str(out)]
    assert cli.main(argv) == 0
    for name in cli.OUTPUT_FILES:
        assert (out / name).is_file(), name
    rows = read_csv(out / "cases.csv")
    assert list(rows[0]) == list(st.CASE_COLUMNS)
    geometry = [r for r in rows if r["family"] != st.SEARCH_FAMILY]
    assert len(geometry) == 2 * 2 * 2
    # two search directions × one worst case × two controllers
    assert len([r for r in rows if r["family"] == st.SEARCH_FAMILY]) == 2 * 1 * 2
    md = (out / "summary.md").read_text()
    assert "| circle | 8 | mvp |" in md and "Differential search" in md
    worst = json.loads((out / "worst_cases.json").read_text())
    dirs = [(s["controller_a"], s["controller_b"]) for s in worst["searches"]]
    assert dirs == [("nominal", "mvp"), ("mvp", "nominal")]
    first = worst["searches"][0]["worst"][0]
    assert set(first["figures"]) == {"nominal", "mvp"}
    assert first["params"]["n_aircraft"] == len(first["aircraft"])
    # same figures as the library
    direct = st.fly_cases([("mvp", make_policy("mvp"))],
                          st.generate_cases(["circle", "wall"], [4, 8], 1, 0), step_limit=300)
    assert [int(r["los_events"]) for r in geometry if r["controller"] == "mvp"] == [
        r.los_events for r in direct]
    before = (out / "cases.csv").read_text()
    capsys.readouterr()
    assert cli.main(argv) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert (out / "cases.csv").read_text() == before
    assert cli.main(argv + ["--overwrite"]) == 0
    assert not list(out.glob(".*.tmp"))


def test_cli_unknown_controller_and_missing_checkpoint_exit_2(cli, tmp_path, capsys):
    out = tmp_path / "x"
    base = ["--sizes", "4", "--families", "circle", "--search-iterations", "0", "--out",
            str(out)]
    assert cli.main(["--controllers", "nominal", "no_such_rule", *base]) == 2
    assert "unknown policy" in capsys.readouterr().err
    assert cli.main(["--controllers", "nominal", str(tmp_path / "nope.pt"), *base]) == 2
    err = capsys.readouterr().err
    assert "nope.pt" in err and "not found" in err
    assert cli.main(["--controllers", "nominal", "--sizes", "4", "--out", str(out)]) == 2
    assert "--search-reference" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("args, message", [
    (["--families", "spiral"], "unknown stress family"),
    (["--sizes", "1"], "at least 2"),
    (["--variants", "0"], "must be a positive integer"),
    (["--search-iterations", "-1"], "must be >= 0"),
])
def test_cli_bad_arguments_exit_2(cli, tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as err:
        cli.main(["--controllers", "nominal", "--out", str(tmp_path / "x"), *args])
    assert err.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
