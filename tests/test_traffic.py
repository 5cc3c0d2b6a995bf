"""Traffic generation: the mode objects (capacity, draw size, step limit, entry rule), pair
geometry, 24-hour soak invariants, calibration against the paper."""

import numpy as np
import pytest

from marl_atc.sim import AirspaceConfig, BatchedAirspace, SimConfig, TrafficConfig
from marl_atc.sim.traffic import (
    SPAWN_FIELDS,
    TRAFFIC_MODES,
    PoissonTraffic,
    ScenarioTraffic,
    SpawnQueue,
    TrainingTraffic,
    arrival_draw_size,
    draw_pairs,
    poisson_queue,
    traffic_mode,
)
from marl_atc.task import Task

COL = {name: k for k, name in enumerate(SPAWN_FIELDS)}
HEAD_ON = [
    {"t_s": 0.0, "x_m": 0.0, "y_m": -15_000.0, "z_m": 8000.0, "heading_deg": 0.0,
     "speed_mps": 230.0, "desired_alt_m": 8500.0, "desired_speed_mps": 230.0,
     "desired_heading_deg": 10.0},
    {"t_s": 10.0, "x_m": 0.0, "y_m": 15_000.0, "z_m": 8000.0, "heading_deg": 180.0,
     "speed_mps": 230.0, "desired_alt_m": 7000.0, "desired_speed_mps": 240.0,
     "desired_heading_deg": 180.0},
]


def test_traffic_mode_looks_up_the_class_of_each_mode():
    assert tuple(TRAFFIC_MODES) == ("training", "poisson", "scenario")
    for name, cls in (("training", TrainingTraffic), ("poisson", PoissonTraffic),
                      ("scenario", ScenarioTraffic)):
        traffic = TrafficConfig(mode=name, scenario=HEAD_ON)
        mode = traffic_mode(traffic)
        assert type(mode) is cls and mode.name == name and mode.traffic is traffic
    # the core keeps one, reading the config's fields live
    cfg = SimConfig()
    sim = BatchedAirspace(cfg)
    assert isinstance(sim.traffic_mode, TrainingTraffic) and sim.traffic_mode.traffic is cfg.traffic


@pytest.mark.parametrize("bad", ["bogus", "Poisson", None, ["training"]])
def test_unknown_mode_raises_listing_the_choices(bad):
    choices = r"traffic.mode must be one of \('training', 'poisson', 'scenario'\), got "
    with pytest.raises(ValueError, match=choices):
        traffic_mode(TrafficConfig(mode=bad))
    with pytest.raises(ValueError, match=choices):
        TrafficConfig(mode=bad).validate()


def test_training_mode_capacity_step_limit_and_entry_rule():
    air = AirspaceConfig()
    mode = traffic_mode(TrafficConfig(max_total=7, max_concurrent=6, step_limit=321))
    assert mode.max_aircraft(air) == 6               # whole pairs only: 3 pairs of 7 aircraft
    assert mode.slot_capacity(air) == 12             # 2 · max_concurrent
    assert mode.step_limit(air) == 321 == SimConfig(traffic=mode.traffic).step_limit
    assert not mode.scheduled and mode.ends_when_empty and mode.trainable
    queue = mode.queue(np.random.default_rng(0), air)
    assert queue.table.shape == (6, len(SPAWN_FIELDS))
    present = np.zeros((3, 8), bool)
    present[0, :5] = True                            # 5 + 2 > 6: no pair fits
    present[1, :3] = True                            # one pair fits
    remaining = np.array([6, 6, 0])                  # airspace 2 has drawn all its pairs
    never = np.full(3, np.iinfo(np.int64).max)       # scheduled times play no part
    assert mode.due(present, remaining, never, np.zeros(3, np.int64)).tolist() == [
        False, True, False]
    assert mode.n_entering(queue, present[1], 0.0) == 2
    assert mode.n_entering(queue, present[2], 0.0) == 6
    assert [mode.n_fitting(n) for n in range(5)] == [0, 0, 2, 2, 4]   # pairs stay together


def test_poisson_draw_size_bounds_the_agents_and_is_what_the_queue_draws():
    air = AirspaceConfig()
    traffic = TrafficConfig(mode="poisson", density=1.5, duration_s=7200.0)
    expected = 1.5 * 650.0 * 7200.0 / 86_400.0
    n_draw = arrival_draw_size(traffic)
    assert n_draw == int(expected + 10 * np.sqrt(expected) + 20) == 191
    mode = traffic_mode(traffic)
    assert mode.max_aircraft(air) == 2 * n_draw
    # the queue is n_draw gaps, then the pairs of the arrivals before duration_s, from one stream
    table = poisson_queue(np.random.default_rng(3), air, traffic).table
    rng = np.random.default_rng(3)
    times = np.cumsum(rng.exponential(86_400.0 / (1.5 * 650.0), size=n_draw))
    times = times[times < traffic.duration_s]
    ref = draw_pairs(rng, times.size, air, traffic)
    ref[:, 0] = np.repeat(times, 2)
    np.testing.assert_array_equal(table, ref)
    assert table.shape[0] <= mode.max_aircraft(air)
    empty = TrafficConfig(mode="poisson", density=0.0)
    assert arrival_draw_size(empty) == 0 == traffic_mode(empty).max_aircraft(air)
    assert poisson_queue(np.random.default_rng(0), air, empty).remaining == 0


def test_poisson_step_limit_and_slot_capacity():
    air = AirspaceConfig()
    mode = traffic_mode(TrafficConfig(mode="poisson", duration_s=7200.0, step_limit=3))
    assert mode.step_limit(air) == 1440              # duration_s / decision_dt_s, not step_limit
    assert SimConfig(traffic=mode.traffic).step_limit == 1440
    assert mode.step_limit_from == "duration_s" and mode.scheduled and mode.trainable
    assert traffic_mode(TrafficConfig(mode="poisson")).step_limit(air) == 17_280
    for density, density_max, slots in ((0.3, None, 64), (1.0, None, 64), (1.5, None, 128),
                                         (1.0, 2.5, 192)):
        traffic = TrafficConfig(mode="poisson", density=density, density_max=density_max)
        assert traffic_mode(traffic).slot_capacity(air) == slots


def test_scenario_mode_capacity_queue_and_entry_times():
    air = AirspaceConfig()
    mode = traffic_mode(TrafficConfig(mode="scenario", scenario=HEAD_ON, step_limit=50))
    mode.prepare(air)
    assert mode.max_aircraft(air) == 2 == mode.slot_capacity(air)
    assert mode.step_limit(air) == 50 and mode.scheduled and not mode.trainable
    first, second = mode.queue(None, air), mode.queue(None, air)
    assert first.table is not second.table                   # each episode its own copy
    np.testing.assert_array_equal(first.table, second.table)
    assert first.table[:, COL["t_s"]].tolist() == [0.0, 10.0]
    assert [mode.n_entering(first, np.zeros(4, bool), t) for t in (0.0, 5.0, 10.0 - 1e-10)] == [
        1, 1, 2]                                              # entry times up to rounding
    assert mode.n_fitting(3) == 3                             # scheduled aircraft enter singly
    single = traffic_mode(TrafficConfig(mode="scenario", scenario=HEAD_ON[:1]))
    assert single.max_aircraft(air) == 1 and single.slot_capacity(air) == 2
    with pytest.raises(ValueError, match="needs traffic.scenario"):
        TrafficConfig(mode="scenario").validate()
    with pytest.raises(ValueError, match="missing field"):
        BatchedAirspace(SimConfig(traffic=TrafficConfig(mode="scenario", scenario=[{"x_m": 0}])))


def test_scheduled_due_is_the_first_due_step():
    mode = traffic_mode(TrafficConfig(mode="poisson"))
    spawn_step = np.array([0, 4, 5])
    due = mode.due(np.zeros((3, 2), bool), np.ones(3, np.int64), spawn_step, np.full(3, 4))
    assert due.tolist() == [True, True, False]
    assert isinstance(mode.queue(np.random.default_rng(0), AirspaceConfig()), SpawnQueue)


def test_pairs_meet_inside_after_warning_time():
    """Plain-loop reference: flying straight, the two members of every pair meet (< 1 m) at a
    point inside the circle, no sooner than the minimum warning time."""
    air, traffic = AirspaceConfig(), TrafficConfig()
    table = draw_pairs(np.random.default_rng(0), 200, air, traffic)
    for k in range(200):
        a, b = table[2 * k], table[2 * k + 1]
        assert a[COL["pair"]] == b[COL["pair"]] == k
        assert a[COL["z_m"]] == b[COL["z_m"]]
        for r in (a, b):
            assert abs(np.hypot(r[COL["x_m"]], r[COL["y_m"]]) - air.radius_m) < 1e-6
            assert r[COL["heading_deg"]] % 5 == 0 and r[COL["speed_mps"]] % 5 == 0
            assert r[COL["desired_alt_m"]] % 100 == 0
            off = (r[COL["desired_heading_deg"]] - r[COL["heading_deg"]] + 180) % 360 - 180
            assert abs(off) <= 30 + 1e-9
        best = np.inf
        for t in np.arange(0.0, 3000.0, 0.5):
            pos = []
            for r in (a, b):
                h = np.deg2rad(r[COL["heading_deg"]])
                v = r[COL["speed_mps"]]
                pos.append((r[COL["x_m"]] + v * t * np.sin(h), r[COL["y_m"]] + v * t * np.cos(h)))
            d = np.hypot(pos[0][0] - pos[1][0], pos[0][1] - pos[1][1])
            if d < best:
                best, t_best, p_best = d, t, pos[0]
        assert best < 300.0          # 0.5 s sampling of a ≤ 500 m/s closure
        assert t_best >= traffic.min_warning_time_s - 1.0
        assert np.hypot(*p_best) < air.radius_m


@pytest.mark.slow
def test_24h_soak_at_3x_density_keeps_invariants():
    cfg = SimConfig()
    cfg.traffic.mode = "poisson"
    cfg.traffic.density = 3.0
    sim = BatchedAirspace(cfg, n_airspaces=1)
    sim.reset(seed=7)
    task = Task()
    task.sync(sim)
    rng = np.random.default_rng(7)
    air = cfg.airspace
    while not sim.done.all():
        task.begin_step(sim)
        res = sim.step(rng.integers(0, 7, size=(1, sim.n_slots)))
        assert sim.n_spawned[0] == sim.present.sum() + sim.n_exited[0] + sim.n_crashed[0]
        p = sim.present[0]
        for name in ("x_m", "y_m", "z_m", "heading_deg", "speed_mps"):
            assert np.isfinite(getattr(sim, name)[0, p]).all(), name
        assert np.isfinite(task.rewards(sim, res)).all()
        z, s, h = sim.z_m[0, p], sim.speed_mps[0, p], sim.heading_deg[0, p]
        assert (z >= air.alt_min_m - 1e-6).all() and (z <= air.alt_max_m + 1e-6).all()
        assert (s >= air.speed_min_mps).all() and (s <= air.speed_max_mps).all()
        assert ((h >= 0) & (h < 360)).all()
        assert (np.hypot(sim.x_m[0, p], sim.y_m[0, p]) <= air.radius_m + 1e-6).all()
    assert sim.step_count[0] == 17_280
    assert sim.n_spawned[0] > 3 * 1300 * 0.9


PAPER_COUNTS = {1.0: (11, 25), 1.5: (16, 35)}
# Little's law with ≈ 1080 s mean crossings (docs/model.md §4): 1300/day → ≈ 16 aircraft on average.
EXPECTED_MEAN_BAND = {1.0: (13.0, 19.0), 1.5: (20.0, 28.5)}


def random_day_counts(n_airspaces: int, seed: int, **traffic) -> np.ndarray:
    """Aircraft counts ``[steps, B]`` of Poisson days flown with random actions (few crashes,
    so crossings keep their natural length)."""
    cfg = SimConfig()
    cfg.traffic.mode = "poisson"
    for name, value in traffic.items():
        setattr(cfg.traffic, name, value)
    sim = BatchedAirspace(cfg, n_airspaces=n_airspaces)
    sim.reset(seed=seed)
    rng = np.random.default_rng(seed)
    counts = []
    while not sim.done.all():
        sim.step(rng.integers(0, 7, size=(n_airspaces, sim.n_slots)))
        counts.append(sim.present.sum(axis=1))
    return np.array(counts)


@pytest.mark.slow
@pytest.mark.parametrize("density", [1.0, 1.5])
def test_traffic_calibration(density, capsys):
    """Mean/max aircraft count over a 24-hour day, printed beside the paper's figures."""
    counts = random_day_counts(2, 0, density=density)
    mean, peak = counts.mean(), counts.max()
    with capsys.disabled():
        print(f"\n[calibration] density {density}x: mean {mean:.1f} / max {peak} aircraft "
              f"(paper: {PAPER_COUNTS[density][0]} / {PAPER_COUNTS[density][1]})")
    low, high = EXPECTED_MEAN_BAND[density]
    assert low <= mean <= high


@pytest.mark.slow
def test_paper_count_calibrated_rate():
    """The 'paper_count' setting (0.68× of the rate) brings the mean near the paper's 11."""
    counts = random_day_counts(4, 1, pairs_per_day_at_1x=650.0 * 0.68, duration_s=6 * 3600.0)
    assert 8.5 <= np.mean(counts[len(counts) // 6:]) <= 13.5


def test_poisson_agent_bound_covers_the_densest_mixed_day():
    from marl_atc.sim.traffic import traffic_mode
    from marl_atc.sim.traffic.poisson import arrival_draw_size

    mixed = TrafficConfig(mode="poisson", density=0.5, density_max=2.0, duration_s=3600.0)
    densest = TrafficConfig(mode="poisson", density=2.0, duration_s=3600.0)
    bound = traffic_mode(mixed).max_aircraft(AirspaceConfig())
    assert bound == 2 * arrival_draw_size(densest) > 2 * arrival_draw_size(
        TrafficConfig(mode="poisson", density=0.5, duration_s=3600.0))
