"""Evaluation metrics against slow, obviously-right per-aircraft references.

Two kinds of cases: hand-made record arrays (every field chosen by a seeded generator, so all
outcome/flag combinations occur), and hand-placed scenarios flown by the real core
(``traffic.mode="scenario"``) where the expected values follow from the geometry.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from marl_atc.baselines import MVPPolicy, NominalPolicy, NoopPolicy
from marl_atc.evaluation import metrics as M
from marl_atc.evaluation.nominal import nominal_crossing_times, nominal_times_for_records
from marl_atc.evaluation.protocol import TwinCache, day_config, fly
from marl_atc.sim import RECORD_DTYPE, AirspaceConfig, BatchedAirspace, SimConfig
from marl_atc.sim.core import OUTCOME_CRASH, OUTCOME_EXIT, OUTCOME_TRUNCATED

AIR = AirspaceConfig()


# ---------------------------------------------------------------------------- references
def ref_solved(records, key="any"):
    pairs: dict[int, list] = {}
    for r in records:
        pairs.setdefault(int(r["pair_id"]), []).append(r)
    solved = 0
    for members in pairs.values():
        ok = True
        for r in members:
            if key == "any" and (r["ever_in_c2"] or r["outcome"] == OUTCOME_CRASH):
                ok = False
            if key == "pair" and r["ever_in_partner_c2"]:
                ok = False
        solved += ok
    return 100.0 * solved / len(pairs) if pairs else math.nan


def ref_delay(records, nominal):
    total, n = 0.0, 0
    for r, nom in zip(records, nominal, strict=True):
        if r["outcome"] == OUTCOME_EXIT:
            total += (r["end_time_s"] - r["entry_time_s"]) - nom
            n += 1
    return total / n if n else math.nan


def ref_min_maneuvers(r):
    dh = (r["desired_heading_deg"] - r["entry_heading_deg"]) % 360.0
    if dh > 180.0:
        dh -= 360.0
    return (abs(r["desired_alt_m"] - r["entry_z_m"]) / 100.0
            + abs(r["desired_speed_mps"] - r["entry_speed_mps"]) / 5.0 + abs(dh) / 5.0)


def ref_extra(records, outcomes):
    vals = [r["n_actions"] - ref_min_maneuvers(r) for r in records if r["outcome"] in outcomes]
    return sum(vals) / len(vals) if vals else math.nan


def ref_correct(records):
    num = den = 0
    for r in records:
        if r["outcome"] in (OUTCOME_EXIT, OUTCOME_CRASH):
            den += 1
            num += bool(r["correct_exit"]) and r["outcome"] == OUTCOME_EXIT
    return 100.0 * num / den if den else math.nan


def ref_mean_max(counts):
    total, best = 0, -1
    for c in counts:
        total += c
        best = max(best, c)
    return total / len(counts), best


def check_against_refs(run: M.RunRecord) -> None:
    rec = run.records
    assert M.conflicts_solved_pct(run) == pytest.approx(ref_solved(rec, "any"), nan_ok=True)
    assert M.conflicts_solved_pair_pct(run) == pytest.approx(ref_solved(rec, "pair"),
                                                             nan_ok=True)
    assert M.avg_delay_s(run) == pytest.approx(ref_delay(rec, run.nominal_time_s), nan_ok=True)
    assert M.avg_extra_maneuvers(run) == pytest.approx(
        ref_extra(rec, (OUTCOME_EXIT, OUTCOME_CRASH)), nan_ok=True)
    assert M.avg_extra_maneuvers_exited(run) == pytest.approx(ref_extra(rec, (OUTCOME_EXIT,)),
                                                              nan_ok=True)
    assert M.correct_exit_pct(run) == pytest.approx(ref_correct(rec), nan_ok=True)
    mean, best = ref_mean_max(run.present_counts)
    assert M.mean_aircraft(run) == pytest.approx(mean)
    assert M.max_aircraft(run) == best
    assert M.crashes(run) == run.crash_events
    assert M.los_per_hour(run) == pytest.approx(run.los_events / (run.duration_s / 3600.0))


# ---------------------------------------------------------------------------- hand-made records
def random_records(seed: int, n_pairs: int = 40) -> M.RunRecord:
    rng = np.random.default_rng(seed)
    n = 2 * n_pairs
    rec = np.zeros(n, RECORD_DTYPE)
    rec["agent_id"] = np.arange(n)
    rec["pair_id"] = np.repeat(rng.permutation(1000)[:n_pairs], 2)
    rec["entry_time_s"] = np.repeat(rng.integers(0, 5000, n_pairs) * 5.0, 2)
    rec["end_time_s"] = rec["entry_time_s"] + rng.integers(100, 300, n) * 5.0
    rec["outcome"] = rng.choice([OUTCOME_EXIT, OUTCOME_CRASH, OUTCOME_TRUNCATED], n,
                                p=[0.7, 0.15, 0.15])
    rec["correct_exit"] = (rng.random(n) < 0.6) & (rec["outcome"] == OUTCOME_EXIT)
    rec["entry_z_m"] = rng.integers(60, 101, n) * 100.0
    rec["desired_alt_m"] = rng.integers(60, 101, n) * 100.0
    rec["entry_speed_mps"] = 215 + 5.0 * rng.integers(0, 8, n)
    rec["desired_speed_mps"] = 215 + 5.0 * rng.integers(0, 8, n)
    rec["entry_heading_deg"] = 5.0 * rng.integers(0, 72, n)
    rec["desired_heading_deg"] = (rec["entry_heading_deg"] + 5.0 * rng.integers(-6, 7, n)) % 360
    rec["n_actions"] = rng.integers(0, 80, n)
    rec["ever_in_c2"] = rng.random(n) < 0.2
    rec["ever_in_partner_c2"] = rec["ever_in_c2"] & (rng.random(n) < 0.5)
    counts = rng.integers(0, 40, 500)
    return M.RunRecord(records=rec, duration_s=500 * 5.0, crash_events=int(rng.integers(0, 9)),
                       los_events=int(rng.integers(0, 50)), los_pairs=17, predicted_pairs=40,
                       n_spawned=n, present_counts=counts,
                       nominal_time_s=rng.integers(90, 280, n) * 5.0)


@pytest.mark.parametrize("seed", range(5))
def test_metrics_match_references_on_hand_made_records(seed):
    check_against_refs(random_records(seed))


def test_heading_wrap_in_minimum_maneuvers():
    rec = np.zeros(3, RECORD_DTYPE)
    rec["entry_heading_deg"] = [355.0, 10.0, 180.0]
    rec["desired_heading_deg"] = [15.0, 340.0, 180.0]
    rec["entry_z_m"] = rec["desired_alt_m"] = 8000.0
    rec["entry_speed_mps"], rec["desired_speed_mps"] = 230.0, [245.0, 215.0, 230.0]
    np.testing.assert_allclose(M.minimum_maneuvers(rec, AIR), [4 + 3, 6 + 3, 0])


def test_ipr_and_dep_definitions():
    rec = np.zeros(0, RECORD_DTYPE)
    run = M.RunRecord(records=rec, duration_s=3600.0, predicted_pairs=20, los_pairs=5,
                      los_events=7)
    twin = M.RunRecord(records=rec, duration_s=3600.0, predicted_pairs=40, los_pairs=25)
    assert M.ipr(run) == pytest.approx(15 / 20)
    assert M.dep(run, twin) == pytest.approx(20 / 40 - 1)
    assert M.dep_los(run, twin) == pytest.approx(5 / 25 - 1)
    assert M.los_per_hour(run) == pytest.approx(7.0)
    assert math.isnan(M.ipr(M.RunRecord(records=rec, duration_s=1.0)))
    assert math.isnan(M.dep(run, None))


def test_empty_run_gives_nan_not_errors():
    run = M.RunRecord(records=np.zeros(0, RECORD_DTYPE), duration_s=100.0,
                      present_counts=np.zeros(20, np.int64), nominal_time_s=np.zeros(0))
    out = M.all_metrics(run, None)
    assert out["crashes"] == 0
    for key in ("avg_delay_s", "conflicts_solved_pct", "correct_exit_pct", "ipr"):
        assert math.isnan(out[key])


# ---------------------------------------------------------------------------- scenarios
def aircraft(x, y, heading, z=8000.0, speed=230.0, t=0.0, pair=0, dz=None, ds=None, dh=None):
    return dict(t_s=t, x_m=x, y_m=y, z_m=z, heading_deg=heading, speed_mps=speed,
                desired_alt_m=z if dz is None else dz,
                desired_speed_mps=speed if ds is None else ds,
                desired_heading_deg=heading if dh is None else dh, pair=pair)


def scenario_config(items, step_limit=1000):
    cfg = SimConfig()
    cfg.traffic.mode = "scenario"
    cfg.traffic.scenario = items
    cfg.traffic.step_limit = step_limit
    cfg.track_predicted_conflicts = True
    return cfg


# Pair 0: head-on at the same altitude (collides without action).  Pair 1: parallel tracks
# 60 km apart (never in conflict).  Pair 2: enters later, crossing tracks 4000 m apart
# vertically (never in C2).
SCENARIO = [
    aircraft(0, -60_000, 0, pair=0), aircraft(0, 60_000, 180, pair=0),
    aircraft(-60_000, -100_000, 0, pair=1), aircraft(60_000, -100_000, 0, pair=1, ds=250.0),
    aircraft(-100_000, 20_000, 90, z=6000, t=100.0, pair=2, dz=6500.0),
    aircraft(20_000, -100_000, 0, z=10000, t=100.0, pair=2, dh=20.0),
]


def test_scenario_metrics_noop():
    runs = fly(NoopPolicy(), scenario_config(SCENARIO), [0])
    run = runs[0]
    check_against_refs(run)
    assert M.crashes(run) == 1
    assert M.conflicts_solved_pct(run) == pytest.approx(100 * 2 / 3)
    assert M.conflicts_solved_pair_pct(run) == pytest.approx(100 * 2 / 3)
    # 2 crashes (pair 0) and 4 exits flown on their entry state: only one of them wanted
    # exactly that state.
    assert M.correct_exit_pct(run) == pytest.approx(100 * 1 / 6)
    assert M.max_aircraft(run) == 6
    assert run.los_events == 1 and run.los_pairs == 1 and run.predicted_pairs == 1
    assert M.ipr(run) == 0.0


def test_scenario_metrics_nominal_and_mvp():
    cfg = scenario_config(SCENARIO)
    twins = TwinCache()
    twins.ensure(0.0, [0], cfg)
    nominal = fly(NominalPolicy(), cfg, [0])[0]
    check_against_refs(nominal)
    # Alone or not, the nominal controller's crossings here equal the nominal times.
    assert M.avg_delay_s(nominal) == 0.0
    assert M.avg_extra_maneuvers(nominal) == pytest.approx(0.0)
    mvp = fly(MVPPolicy(), cfg, [0])[0]
    check_against_refs(mvp)
    assert M.crashes(mvp) == 0
    assert M.conflicts_solved_pct(mvp) == 100.0
    assert M.correct_exit_pct(mvp) == 100.0
    assert M.ipr(mvp) == 1.0
    twin = twins.get(0.0, 0)
    assert M.dep(mvp, twin) == pytest.approx(mvp.predicted_pairs / twin.predicted_pairs - 1)
    assert math.isfinite(M.avg_delay_s(mvp))
    assert M.avg_extra_maneuvers(mvp) > 0.0


def test_truncated_aircraft_treatment():
    """Step limit before anyone leaves: everyone truncated; pair metrics still defined,
    per-flight metrics NaN."""
    run = fly(NominalPolicy(), scenario_config(SCENARIO[2:4], step_limit=20), [0])[0]
    assert (run.records["outcome"] == OUTCOME_TRUNCATED).all()
    assert M.conflicts_solved_pct(run) == 100.0
    assert math.isnan(M.avg_delay_s(run))
    assert math.isnan(M.avg_extra_maneuvers(run))
    assert math.isnan(M.correct_exit_pct(run))
    assert run.present_counts.size == 20 and M.mean_aircraft(run) == 2.0


# ---------------------------------------------------------------------------- nominal times
ALONE = [
    aircraft(0, -150_000, 0, dh=30.0, dz=7300.0, ds=245.0),
    aircraft(150_000, 0, 270, z=6000, speed=215, dh=240.0, dz=10000.0, ds=250.0),
    aircraft(-106_066, -106_066, 60, dh=30.0),
    aircraft(0, 150_000, 175, speed=250, dh=205.0, ds=215.0),
    aircraft(-50_000, 141_421, 160, z=9900, dh=130.0, dz=6000.0),
    aircraft(10_000, -20_000, 350, dh=10.0),
]


def test_nominal_times_equal_core_alone_flights():
    """The vectorised alone-flight integrator against the core flying each aircraft alone
    (one scenario airspace per aircraft, a plain loop)."""
    expected = []
    for item in ALONE:
        sim = BatchedAirspace(scenario_config([item]), 1)
        sim.reset(seeds=[0])
        pol = NominalPolicy()
        while not sim.done.all():
            sim.step(pol.act(sim))
        rec = sim.finished_records(0)
        assert rec.size == 1 and rec["outcome"][0] == OUTCOME_EXIT
        expected.append(rec["end_time_s"][0] - rec["entry_time_s"][0])
    cols = {k: np.array([a[k] for a in ALONE], float) for k in ALONE[0]}
    got = nominal_crossing_times(cols["x_m"], cols["y_m"], cols["z_m"], cols["heading_deg"],
                                 cols["speed_mps"], cols["desired_alt_m"],
                                 cols["desired_speed_mps"], cols["desired_heading_deg"], AIR)
    np.testing.assert_array_equal(got, np.array(expected))


def test_nominal_delay_is_zero_on_poisson_day_for_separated_aircraft():
    """On real traffic, every nominal-controller aircraft that never met anyone (never in C2,
    never uncontrollable) crosses in exactly its nominal time."""
    run = fly(NominalPolicy(), day_config(1.0, 3600.0), [3])[0]
    rec = run.records
    clean = (rec["outcome"] == OUTCOME_EXIT) & ~rec["ever_in_c2"]
    assert clean.sum() > 5
    np.testing.assert_array_equal((rec["end_time_s"] - rec["entry_time_s"])[clean],
                                  run.nominal_time_s[clean])
    np.testing.assert_array_equal(nominal_times_for_records(rec, AIR), run.nominal_time_s)
    check_against_refs(run)


# ---------------------------------------------------------------------------- protocol
ENTRY_FIELDS = ("agent_id", "pair_id", "entry_time_s", "entry_x_m", "entry_y_m", "entry_z_m",
                "entry_heading_deg", "entry_speed_mps", "desired_alt_m", "desired_speed_mps",
                "desired_heading_deg")


def _entries(run):
    rec = np.sort(run.records, order="agent_id")
    return {k: rec[k] for k in ENTRY_FIELDS}


def test_identical_traffic_across_methods_and_batches():
    cfg = day_config(1.5, 1200.0)
    alone = fly(NoopPolicy(), cfg, [3])[0]
    batch = fly(NoopPolicy(), cfg, [1, 3, 4])
    mvp = fly(MVPPolicy(), cfg, [4, 3])
    # The same seed flies the same aircraft whatever the method and the batch around it.
    for other in (batch[1], mvp[1]):
        for k, v in _entries(alone).items():
            np.testing.assert_array_equal(v, _entries(other)[k], err_msg=k)
    # Same method, same seed, other batch: the whole run is identical.
    np.testing.assert_array_equal(alone.records, batch[1].records)
    np.testing.assert_array_equal(alone.present_counts, batch[1].present_counts)
    assert _entries(batch[0])["entry_x_m"].size != 0
    assert not np.array_equal(_entries(batch[0])["entry_x_m"][:4],
                              _entries(alone)["entry_x_m"][:4])


def test_nominal_cache_reuses_times_across_methods():
    from marl_atc.evaluation.protocol import NominalCache

    cfg = day_config(1.0, 1800.0)
    cache = NominalCache()
    fly(NoopPolicy(), cfg, [0, 1], nominal_cache=cache)
    runs = fly(MVPPolicy(), cfg, [1, 0, 1], nominal_cache=cache)
    for r in runs:
        np.testing.assert_array_equal(r.nominal_time_s, nominal_times_for_records(r.records, AIR))
    assert len(cache._by_key) == 2


def test_metric_registry_is_the_one_list_of_metrics():
    # Report order (= runs.csv / summary.csv column order), the first five Table I's.
    assert list(M.METRICS) == [
        "avg_delay_s", "avg_extra_maneuvers", "crashes", "conflicts_solved_pct",
        "correct_exit_pct", "solvable_conflicts_pct", "solved_of_solvable_pct",
        "conflicts_solved_pair_pct", "avg_extra_maneuvers_exited", "los_per_hour", "ipr", "dep",
        "dep_los", "mean_aircraft", "max_aircraft", "los_min_sep_median_m", "los_min_sep_min_m",
        "los_min_sep_norm_median", "los_min_sep_norm_min", "nmac_per_h"]
    for name, m in M.METRICS.items():
        assert m.name == name and getattr(M, name) is m.fn  # the decorator returns fn itself
        assert m.doc and m.title and m.axis and m.header
        assert M.METRIC_DOCS[name] is m.fn and M.METRIC_LABELS[name] == (m.title, m.axis)
        assert m.twin == (name in ("dep", "dep_los"))
    rec = np.zeros(0, RECORD_DTYPE)
    run = M.RunRecord(records=rec, duration_s=3600.0, predicted_pairs=20, los_events=7)
    twin = M.RunRecord(records=rec, duration_s=3600.0, predicted_pairs=40)
    assert M.METRICS["los_per_hour"](run, twin) == M.los_per_hour(run) == pytest.approx(7.0)
    assert M.METRICS["dep"](run, twin) == M.dep(run, twin) == pytest.approx(20 / 40 - 1)
    with pytest.raises(ValueError, match="registered twice"):
        M.metric(title="t", axis="a", header="h")(M.crashes)
