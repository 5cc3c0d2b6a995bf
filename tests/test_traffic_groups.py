"""Group arrivals of Poisson traffic (``TrafficConfig.group_fraction``): 3+ aircraft converging on
one point, against a plain loop that flies each member straight, and in the core."""

import math

import numpy as np
import pytest

from marl_atc.sim import AirspaceConfig, BatchedAirspace, SimConfig, TrafficConfig
from marl_atc.sim.traffic import SPAWN_FIELDS, PoissonTraffic, poisson_queue
from marl_atc.sim.traffic.draws import draw_groups

COL = {name: k for k, name in enumerate(SPAWN_FIELDS)}


def fly_straight(row, t_s):
    """Where a spawn row is ``t_s`` seconds after its entry, flying straight (plain formula)."""
    h = math.radians(row[COL["heading_deg"]])
    v = row[COL["speed_mps"]]
    return row[COL["x_m"]] + v * t_s * math.sin(h), row[COL["y_m"]] + v * t_s * math.cos(h)


@pytest.mark.parametrize("spread_s", [0.0, 30.0])
def test_group_members_pass_one_point_at_the_meeting_time(spread_s):
    """Every member enters on the border flying inward, all at one level with distinct
    headings; sampled every 0.5 s on the group's clock, each passes (< 150 m) one common point
    inside 0.6·radius, at the meeting time ± spread, no sooner than the warning time after its
    entry."""
    air = AirspaceConfig()
    traffic = TrafficConfig(group_size_max=5, group_time_spread_s=spread_s)
    table, group = draw_groups(np.random.default_rng(3), 40, air, traffic)
    assert set(np.unique(group)) == set(range(40))
    for g in range(40):
        rows = table[group == g]
        assert 3 <= len(rows) <= 5 and rows[:, COL["t_s"]].min() == 0.0
        assert len(set(rows[:, COL["z_m"]])) == 1
        assert len(set(rows[:, COL["heading_deg"]])) == len(rows)
        for r in rows:
            assert abs(math.hypot(r[COL["x_m"]], r[COL["y_m"]]) - air.radius_m) < 1e-6
            h = math.radians(r[COL["heading_deg"]])
            assert r[COL["x_m"]] * math.sin(h) + r[COL["y_m"]] * math.cos(h) < 0   # inward
        # reference meeting point: the intersection of the two least parallel tracks
        best_det, point = 0.0, None
        for i in range(len(rows)):
            for j in range(i + 1, len(rows)):
                a, b = rows[i], rows[j]
                ha, hb = math.radians(a[COL["heading_deg"]]), math.radians(b[COL["heading_deg"]])
                ua, ub = (math.sin(ha), math.cos(ha)), (math.sin(hb), math.cos(hb))
                det = -ua[0] * ub[1] + ua[1] * ub[0]
                if abs(det) > best_det:
                    rx, ry = b[COL["x_m"]] - a[COL["x_m"]], b[COL["y_m"]] - a[COL["y_m"]]
                    la = (-rx * ub[1] + ry * ub[0]) / det
                    best_det = abs(det)
                    point = (a[COL["x_m"]] + la * ua[0], a[COL["y_m"]] + la * ua[1])
        assert math.hypot(*point) <= 0.6 * air.radius_m + 1.0
        meets = []
        for r in rows:
            d_min, t_min = math.inf, None
            for t in np.arange(0.0, 3000.0, 0.5):
                x, y = fly_straight(r, t)
                d = math.hypot(x - point[0], y - point[1])
                if d < d_min:
                    d_min, t_min = d, t
            assert d_min < 150.0                       # 0.5 s sampling at ≤ 300 m/s
            assert t_min >= traffic.min_warning_time_s - 1.0
            meets.append(r[COL["t_s"]] + t_min)       # on the group's clock
        assert max(meets) - min(meets) <= 2 * spread_s + 1.0


def test_default_poisson_day_draws_no_group_and_keeps_pairs():
    """group_fraction 0 (the default) draws the same queue as before: pairs sharing an entry
    time and a pair id 0, 1, 2 …"""
    air = AirspaceConfig()
    q = poisson_queue(np.random.default_rng(5), air, TrafficConfig(duration_s=7200.0))
    pairs = q.table[:, COL["pair"]]
    np.testing.assert_array_equal(pairs, np.repeat(np.arange(pairs.size // 2), 2))


def test_mixed_queue_is_sorted_deterministic_and_holds_groups():
    air = AirspaceConfig()
    traffic = TrafficConfig(duration_s=6 * 3600.0, density=2.0, group_fraction=0.4,
                            group_size_max=4, group_time_spread_s=20.0)
    t1 = poisson_queue(np.random.default_rng(7), air, traffic).table
    t2 = poisson_queue(np.random.default_rng(7), air, traffic).table
    np.testing.assert_array_equal(t1, t2)
    assert np.all(np.diff(t1[:, COL["t_s"]]) >= 0)
    _, sizes = np.unique(t1[:, COL["pair"]], return_counts=True)
    assert set(sizes) <= {2, 3, 4} and (sizes == 2).any() and (sizes >= 3).any()
    share = np.mean(sizes >= 3)
    assert 0.3 < share < 0.5, share
    mode = PoissonTraffic(traffic)
    assert mode.max_aircraft(air) == 4 * (mode.max_aircraft(air) // 4)
    assert mode.slot_capacity(air) >= PoissonTraffic(
        TrafficConfig(density=2.0)).slot_capacity(air)


def test_groups_lose_separation_without_resolution():
    """In the core under no action, most groups (spread 0) lose separation: their members were
    drawn to meet."""
    cfg = SimConfig()
    cfg.traffic.mode, cfg.traffic.duration_s = "poisson", 3 * 3600.0
    cfg.traffic.group_fraction, cfg.traffic.density = 1.0, 0.5
    sim = BatchedAirspace(cfg, n_airspaces=2)
    sim.reset(seed=1)
    los_groups, all_groups = set(), set()
    for _ in range(int(3 * 3600 / 10)):
        sim.step(np.zeros((2, sim.n_slots), np.int64))
        for b in range(2):
            for i in np.flatnonzero(sim.present[b]):
                key = (b, int(sim.pair_id[b, i]))
                all_groups.add(key)
                if sim.n_conflicts[b, i] > 0:
                    los_groups.add(key)
    assert len(all_groups) > 10
    assert len(los_groups) >= 0.8 * len(all_groups), (len(los_groups), len(all_groups))


@pytest.mark.parametrize("field, value", [("group_fraction", 1.5), ("group_fraction", math.nan),
                                          ("group_size_max", 2), ("group_time_spread_s", -1.0)])
def test_bad_group_settings_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        TrafficConfig(**{field: value}).validate()
