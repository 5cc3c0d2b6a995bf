"""One scenario per airspace (``TrafficConfig.scenario`` as a list of scenarios,
marl_atc/sim/traffic/scenario.py) against a plain reference: each airspace of the batched
simulator flies exactly as a one-airspace simulator of its scenario alone; and
``protocol.fly_sim`` (the loop of ``protocol.fly`` on a simulator the caller built) against
``fly``."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from tasked import TaskedSim

from marl_atc.baselines import make_policy
from marl_atc.evaluation.protocol import fly, fly_sim
from marl_atc.sim import AirspaceConfig, BatchedAirspace, SimConfig, TrafficConfig
from marl_atc.sim.traffic import SPAWN_FIELDS, load_scenario, scenario_sources, traffic_mode
from marl_atc.task import Task

STATE = ("x_m", "y_m", "z_m", "heading_deg", "speed_mps", "vz_mps", "alt_cmd_m",
         "heading_cmd_deg", "phi", "pair_id", "n_actions", "n_conflicts", "present",
         "controllable", "ever_in_c2", "ever_in_partner_c2", "nearest_c2_norm", "last_action")
PAIR_STATE = ("in_c1", "in_c2", "lock", "los_ever", "predicted_ever")  # [B, M, M]
COUNTERS = ("step_count", "n_spawned", "n_exited", "n_crashed", "crash_events", "los_events",
            "los_pairs", "predicted_pairs", "done")


def dense_scenario(n: int, seed: int) -> list[dict]:
    """``n`` aircraft near the centre (conflicts and some crashes), entering over 60 s, some
    between decision instants; pairs of consecutive aircraft share ``pair``."""
    rng = np.random.default_rng(seed)
    r = 40_000.0 * np.sqrt(rng.uniform(size=n))
    th = rng.uniform(0, 2 * np.pi, n)
    out = []
    for k in range(n):
        h = float(5 * rng.integers(0, 72))
        s = float(215 + 5 * rng.integers(0, 8))
        out.append({"t_s": float(rng.choice([0.0, 5.0, 12.5, 30.0, 60.0])),
                    "x_m": float(r[k] * np.sin(th[k])), "y_m": float(r[k] * np.cos(th[k])),
                    "z_m": float(7000 + 100 * rng.integers(0, 11)), "heading_deg": h,
                    "speed_mps": s, "desired_alt_m": float(6000 + 100 * rng.integers(0, 41)),
                    "desired_speed_mps": s, "desired_heading_deg": (h + 30.0) % 360.0,
                    "pair": k // 2})
    return out


def scenario_config(scenario, step_limit: int = 60, initial_slots: int = 16) -> SimConfig:
    cfg = SimConfig()
    cfg.traffic.mode = "scenario"
    cfg.traffic.scenario = scenario
    cfg.traffic.step_limit = step_limit
    cfg.initial_slots = initial_slots
    cfg.track_predicted_conflicts = True
    cfg.validate()
    return cfg


def actions_of(sim: BatchedAirspace) -> np.ndarray:
    """Actions ``[B, M]`` that depend only on each aircraft's id and the step count, not on the
    slot or the airspace's place in the batch."""
    return (sim.agent_id * 3 + sim.step_count[:, None]) % 7


def airspace_state(sim: BatchedAirspace, b: int) -> dict[str, np.ndarray]:
    """Airspace ``b``'s present aircraft, ordered by ``agent_id``, and its counters."""
    sel = np.flatnonzero(sim.present[b])
    order = sel[np.argsort(sim.agent_id[b, sel], kind="stable")]
    out = {name: getattr(sim, name)[b, order] for name in STATE}
    out.update({name: getattr(sim, name)[b][np.ix_(order, order)] for name in PAIR_STATE})
    out["agent_id"] = sim.agent_id[b, order]
    out.update({name: np.asarray(getattr(sim, name)[b]) for name in COUNTERS})
    out["queue_remaining"] = np.asarray(sim.queue_remaining[b])
    return out


def by_id(agent_id: np.ndarray, sel: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``[n, 2]`` (agent id, value) of the slots ``sel``, ordered by id; ``agent_id`` is of
    the step's start (slots added by the step were empty then)."""
    ids = np.pad(agent_id, (0, sel.size - agent_id.size), constant_values=-1)[sel]
    order = np.argsort(ids, kind="stable")
    return np.column_stack([ids[order], values[sel][order].astype(float)])


def assert_same(got: dict, want: dict, where: str) -> None:
    assert got.keys() == want.keys()
    for name in want:
        np.testing.assert_array_equal(got[name], want[name], err_msg=f"{where}: {name}")


def head_on(t_s: float, y_m: float) -> list[dict]:
    """Two aircraft 4 km apart head-on at one level (a crash within two steps)."""
    a = dict(t_s=t_s, x_m=0.0, y_m=y_m - 2000.0, z_m=9000.0, heading_deg=0.0, speed_mps=230.0,
             desired_alt_m=9000.0, desired_speed_mps=230.0, desired_heading_deg=0.0, pair=99)
    return [a, dict(a, y_m=y_m + 2000.0, heading_deg=180.0, desired_heading_deg=180.0)]


SCENARIOS = [dense_scenario(6, 1), dense_scenario(2, 2) + head_on(20.0, 0.0),
             dense_scenario(22, 3) + head_on(0.0, 50_000.0), dense_scenario(11, 4)]
SEEDS = [5, 17, 5, 99]


def test_each_airspace_flies_as_a_single_airspace_simulator_of_its_scenario():
    """The batch needs more than 16 slots (the 24-aircraft scenario), the others do not: slot
    growth of the batch must not change any airspace."""
    batched = TaskedSim(BatchedAirspace(scenario_config(SCENARIOS), len(SCENARIOS)))
    singles = [TaskedSim(BatchedAirspace(scenario_config(s), 1)) for s in SCENARIOS]
    batched.reset(seeds=SEEDS)
    for sim, seed in zip(singles, SEEDS, strict=True):
        sim.reset(seeds=[seed])
    for b, sim in enumerate(singles):
        assert_same(airspace_state(batched, b), airspace_state(sim, 0), f"reset b={b}")
    steps = 0
    while not batched.done.all():
        ids = batched.agent_id.copy()
        res = batched.step(actions_of(batched))
        single_ids = [sim.agent_id.copy() for sim in singles]
        single_res = [sim.step(actions_of(sim)) for sim in singles]
        steps += 1
        for b, (sim, r) in enumerate(zip(singles, single_res, strict=True)):
            where = f"step {steps} b={b}"
            assert_same(airspace_state(batched, b), airspace_state(sim, 0), where)
            for name in ("episode_terminated", "episode_truncated"):
                assert getattr(res, name)[b] == getattr(r, name)[0], f"{where}: {name}"
            # per-aircraft step results of the aircraft flown this step, by id (slots differ)
            for name in ("reward", "terminated", "truncated", "crashed", "exited",
                         "was_controllable"):
                got = by_id(ids[b], res.was_present[b], getattr(res, name)[b])
                want = by_id(single_ids[b][0], r.was_present[0], getattr(r, name)[0])
                np.testing.assert_array_equal(got, want, err_msg=f"{where}: {name}")
    assert steps == 60 and batched.n_slots > 16 and singles[1].n_slots == 16
    assert batched.crash_events.sum() > 0 and (batched.los_events > 0).all()
    for b, sim in enumerate(singles):
        got, want = batched.finished_records(b), sim.finished_records(0)
        assert got.dtype == want.dtype and got.size == want.size > 0
        for name in want.dtype.names:
            np.testing.assert_array_equal(got[name], want[name], err_msg=f"b={b}: {name}")


def test_partial_reset_replays_the_airspaces_own_scenario():
    cfg = scenario_config(SCENARIOS[:3], step_limit=5)
    sim = BatchedAirspace(cfg, 3)
    sim.reset(seeds=[1, 2, 3])
    while not sim.done.all():
        sim.step(actions_of(sim))
    air = cfg.airspace
    sim.reset(mask=np.array([False, True, False]))
    assert sim.done.tolist() == [True, False, True]
    table = load_scenario(SCENARIOS[1], air).table
    assert sim.n_spawned[1] + sim.queue_remaining[1] == table.shape[0]
    np.testing.assert_array_equal(sim.queues[1].table, table)


def test_fly_on_per_airspace_config_equals_single_fly_calls():
    policy = make_policy("nominal")
    cfg = scenario_config(SCENARIOS, step_limit=80)
    got = fly(policy, cfg, SEEDS)
    for b, (scenario, seed) in enumerate(zip(SCENARIOS, SEEDS, strict=True)):
        (want,) = fly(policy, scenario_config(scenario, step_limit=80), [seed])
        assert_runs_equal(got[b], want, f"b={b}")


def assert_runs_equal(got, want, where: str) -> None:
    for name in ("duration_s", "crash_events", "los_events", "los_pairs", "predicted_pairs",
                 "n_spawned"):
        assert getattr(got, name) == getattr(want, name), f"{where}: {name}"
    assert got.air == want.air
    np.testing.assert_array_equal(got.present_counts, want.present_counts)
    assert got.records.dtype == want.records.dtype
    for name in want.records.dtype.names:
        np.testing.assert_array_equal(got.records[name], want.records[name],
                                      err_msg=f"{where}: {name}")
    if want.nominal_time_s is None:
        assert got.nominal_time_s is None
    else:
        np.testing.assert_array_equal(got.nominal_time_s, want.nominal_time_s)
    assert (got.los_log is None) == (want.los_log is None)
    if want.los_log is not None:
        assert got.los_log.dtype == want.los_log.dtype
        for name in want.los_log.dtype.names:
            np.testing.assert_array_equal(got.los_log[name], want.los_log[name])


@pytest.mark.parametrize("compute_nominal", [True, False])
def test_fly_sim_on_a_caller_built_simulator_equals_fly(compute_nominal):
    cfg = SimConfig()
    cfg.traffic.step_limit = 40
    cfg.track_predicted_conflicts = True
    seeds = [3, 4, 3]
    steps_a, steps_b, prog_a, prog_b = [], [], [], []
    want = fly(make_policy("nominal"), cfg, seeds, compute_nominal=compute_nominal,
               on_step=lambda sim, res, r: steps_a.append(r.sum()),
               progress=prog_a.append, task=Task())
    sim = BatchedAirspace(cfg, len(seeds))
    got = fly_sim(make_policy("nominal"), sim, seeds, compute_nominal=compute_nominal,
                  on_step=lambda sim, res, r: steps_b.append(r.sum()),
                  progress=prog_b.append, task=Task())
    assert len(got) == len(want) == 3 and steps_a == steps_b and prog_a == prog_b == [1] * 40
    for k, (g, w) in enumerate(zip(got, want, strict=True)):
        assert_runs_equal(g, w, f"airspace {k}")
    assert (sim.step_count == 40).all()                   # the caller's simulator was flown
    with pytest.raises(ValueError, match="one seed per airspace: 2 seeds for 3 airspaces"):
        fly_sim(make_policy("nominal"), sim, [1, 2])


def test_scenario_sources_tells_one_scenario_from_one_per_airspace(tmp_path):
    one = SCENARIOS[0]
    assert scenario_sources(one) is None
    assert scenario_sources(tuple(one)) is None
    assert scenario_sources("a.yaml") is None and scenario_sources(Path("a.csv")) is None
    assert scenario_sources([]) is None
    assert scenario_sources([one, "b.csv", Path("c.yaml")]) == [one, "b.csv", Path("c.yaml")]
    with pytest.raises(ValueError, match=r"mixes aircraft mappings with other items \(item 1"):
        scenario_sources([one[0], one])
    with pytest.raises(ValueError, match="mixes aircraft mappings"):
        TrafficConfig(mode="scenario", scenario=[one, one[0]]).validate()


def test_per_airspace_capacity_files_and_errors(tmp_path):
    air = AirspaceConfig()
    path = tmp_path / "two.csv"
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(SCENARIOS[1][0]))
        writer.writeheader()
        writer.writerows(SCENARIOS[1])
    mode = traffic_mode(TrafficConfig(mode="scenario", scenario=[SCENARIOS[0], str(path),
                                                                  SCENARIOS[2]]))
    mode.prepare(air)
    assert mode.max_aircraft(air) == 24 == mode.slot_capacity(air)     # the largest
    for b, src in enumerate((SCENARIOS[0], SCENARIOS[1], SCENARIOS[2])):
        q = mode.airspace_queue(None, air, b, 3)
        np.testing.assert_array_equal(q.table, load_scenario(src, air).table)
        assert q.table is not mode.airspace_queue(None, air, b, 3).table    # a fresh copy
    with pytest.raises(ValueError, match="one scenario per airspace"):
        mode.queue(None, air)
    small = traffic_mode(TrafficConfig(mode="scenario", scenario=[SCENARIOS[1][:1]] * 2))
    assert small.max_aircraft(air) == 1 and small.slot_capacity(air) == 2
    # a single scenario: every airspace gets it, whatever its index
    single = traffic_mode(TrafficConfig(mode="scenario", scenario=SCENARIOS[0]))
    np.testing.assert_array_equal(single.airspace_queue(None, air, 4, 7).table,
                                  single.queue(None, air).table)
    # the length must equal the number of airspaces: a clear error at the first reset
    sim = BatchedAirspace(scenario_config(SCENARIOS[:3]), 2)
    with pytest.raises(ValueError, match="holds 3 scenarios, one per airspace, but the "
                                         "simulator has 2 airspaces"):
        sim.reset(seeds=[0, 1])
    # a bad aircraft names its airspace
    bad = [SCENARIOS[0], [dict(SCENARIOS[1][0], z_m=50.0)]]
    with pytest.raises(ValueError, match=r"traffic.scenario\[1\] \(airspace 1\): scenario "
                                         r"aircraft 0: z_m=50.0 outside"):
        BatchedAirspace(scenario_config(bad), 2)
    with pytest.raises(ValueError, match=r"traffic.scenario\[0\] \(airspace 0\): scenario "
                                         "holds no aircraft"):
        BatchedAirspace(scenario_config([[], SCENARIOS[0]]), 2)
    assert len(SPAWN_FIELDS) == load_scenario(SCENARIOS[0], air).table.shape[1]
