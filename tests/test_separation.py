"""LoS severity and NMAC events (marl_atc.evaluation.severity, .nmac, .separation, .flown_track):
hand-placed encounters with known answers, and randomised encounters against the plain-loop
reference of tests/reference.py (one pair and one step at a time)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference import loop_separation, record_history, reference_fly

from marl_atc.baselines import NoopPolicy, RandomPolicy
from marl_atc.evaluation import metrics as M
from marl_atc.evaluation.flown_track import FlownTrack, tick_times_s
from marl_atc.evaluation.nmac import (
    NMAC_HALF_HEIGHT_M,
    NMAC_RADIUS_M,
    inside_nmac,
    nmac_reach_inside_c2,
    segments_enter,
)
from marl_atc.evaluation.protocol import fly, fly_sim
from marl_atc.evaluation.severity import LOS_SEVERITY_DTYPE
from marl_atc.sim import AirspaceConfig, BatchedAirspace, SimConfig

AIR = AirspaceConfig()
MEET_S = 62.53


def scenario_config(scenario, steps: int, air: AirspaceConfig | None = None) -> SimConfig:
    cfg = SimConfig()
    cfg.traffic.mode = "scenario"
    cfg.traffic.scenario = scenario
    cfg.traffic.step_limit = steps
    if air is not None:
        cfg.airspace = air
    return cfg


def aircraft(x, y, z, heading, speed=230.0, pair=0, t_s=0.0):
    return dict(t_s=t_s, x_m=x, y_m=y, z_m=z, heading_deg=heading, speed_mps=speed,
                desired_alt_m=z, desired_speed_mps=speed, desired_heading_deg=heading, pair=pair)


def head_on(centre_x, offset_m, dz_m, pair, meet_s=MEET_S, speed=230.0):
    """Two aircraft flying north / south that pass ``offset_m`` apart (east-west) and
    ``dz_m`` apart in altitude ``meet_s`` after entry (between two decision instants and
    between two 0.1 s samples, so the closest approach is seen only by the flown track)."""
    d = speed * meet_s
    return [aircraft(centre_x, -d, 8000.0, 0.0, speed, pair),
            aircraft(centre_x + offset_m, d, 8000.0 + dz_m, 180.0, speed, pair)]


def converging(rng: np.random.Generator, n_pairs: int, spread_m: float = 150.0,
               spread_z_m: float = 40.0) -> list[dict]:
    """Pairs (some triples) meeting at random points, a few hundred metres and tens of metres
    apart, some entering later than others: many losses of separation, some NMACs."""
    out = []
    for k in range(n_pairs):
        px, py = rng.uniform(-40_000, 40_000, 2)
        meet = rng.uniform(60.0, 300.0)
        h0 = rng.uniform(0, 360)
        z0 = float(rng.uniform(7000, 9000))
        for n in range(3 if k % 4 == 0 else 2):
            h = (h0 + (0 if n == 0 else rng.uniform(60, 300))) % 360
            v = float(rng.uniform(215, 250))
            t_s = 5.0 * int(rng.integers(0, 6))
            lat = rng.uniform(-spread_m, spread_m) if n else 0.0
            r = v * (meet - t_s)
            hr = math.radians(h)
            x = px - r * math.sin(hr) + lat * math.cos(hr)
            y = py - r * math.cos(hr) - lat * math.sin(hr)
            z = z0 + (rng.uniform(-spread_z_m, spread_z_m) if n else 0.0)
            out.append(aircraft(float(x), float(y), float(z), float(h), v, pair=k, t_s=t_s))
    return out


class JitterPolicy:
    """No action, except a random one (turn, climb, speed) for an aircraft now and then: the
    encounters stay close, and their tracks curve inside steps."""

    name = "jitter"

    def reset(self, sim, seeds):
        self.rng = np.random.default_rng([int(s) for s in seeds])

    def act(self, sim, rng=None):
        act = self.rng.integers(1, 7, size=sim.present.shape)
        return np.where(sim.present & (self.rng.random(sim.present.shape) < 0.08), act, 0)


def normalised(events: np.ndarray, b: int) -> list[tuple]:
    """Implementation events as the reference lists them: (b, id_lo, id_hi, ...)."""
    out = []
    for e in events:
        a, c = int(e["agent_i"]), int(e["agent_j"])
        out.append((b, min(a, c), max(a, c), *(float(e[f]) for f in events.dtype.names[2:])))
    return sorted(out)


# ---------------------------------------------------------------------------- volume geometry
def test_nmac_volume_is_the_standard_one_and_not_the_crash_volume():
    assert NMAC_RADIUS_M == pytest.approx(152.4) and NMAC_HALF_HEIGHT_M == pytest.approx(30.48)
    assert AIR.crash_distance_m == 100.0             # a sphere: a different volume
    assert nmac_reach_inside_c2(AIR)
    assert not nmac_reach_inside_c2(AirspaceConfig(c2_radius_m=2000.0, c2_half_height_m=200.0))
    assert inside_nmac(np.array([[150.0, 0.0, 30.0], [0.0, 0.0, 31.0], [153.0, 0.0, 0.0]])
                       ).tolist() == [True, False, False]


def test_segments_enter_against_dense_sampling():
    rng = np.random.default_rng(4)
    rel = np.concatenate([rng.uniform(-400, 400, (400, 2, 2)), rng.uniform(-80, 80, (400, 2, 1))],
                         axis=-1)
    rel[:20, 1] = rel[:20, 0]                        # standing still, inside or not
    rel[20:40, 1, 2] = rel[20:40, 0, 2]              # level
    hit, tau = segments_enter(rel)
    u = np.linspace(0.0, 1.0, 20001)
    pts = rel[:, :1] + u[None, :, None] * (rel[:, 1:] - rel[:, :1])
    ins = inside_nmac(pts)
    dense_hit = ins.any(axis=1)
    # segments that graze the volume for less than the sampling step are the only ones
    # allowed to disagree: none here
    np.testing.assert_array_equal(hit[:, 0], dense_hit)
    first = np.where(dense_hit, u[ins.argmax(axis=1)], np.nan)
    np.testing.assert_allclose(tau[:, 0], first, atol=1e-4)
    assert hit[:, 0].sum() > 20 and (~hit[:, 0]).sum() > 20
    with pytest.raises(ValueError, match=r"\[K, T, 3\]"):
        segments_enter(np.zeros((3, 3)))


# ---------------------------------------------------------------------------- the flown track
def test_flown_track_is_the_flight_of_the_literal_integrator():
    """The rebuilt relative track of a turning and a climbing aircraft matches the reference
    simulator's 0.1 s integrator (independent code) to well under a metre."""
    # 20 km apart: no loss of separation, so both stay controllable
    scen = [aircraft(0.0, 0.0, 8000.0, 0.0), aircraft(20_000.0, 0.0, 8000.0, 90.0)]
    sim = BatchedAirspace(scenario_config(scen, 20), 1)
    sim.reset(seeds=[0])
    track = FlownTrack(AIR)
    for act in ((6, 1), (6, 2), (5, 0)):
        s0 = [(float(sim.x_m[0, k]), float(sim.y_m[0, k]), float(sim.z_m[0, k]),
               float(sim.heading_deg[0, k]), float(sim.alt_cmd_m[0, k]),
               float(sim.speed_mps[0, k]), float(sim.heading_cmd_deg[0, k])) for k in (0, 1)]
        actions = np.zeros((1, sim.n_slots), np.int64)
        actions[0, :2] = act
        track.before_step(sim)
        res = sim.step(actions)
        rel = track.relative(sim, res, np.array([0]), np.array([0]), np.array([1]))[0]
        assert res.applied[0, :2].tolist() == list(act)
        refs = []
        for k, a in zip((0, 1), act, strict=True):
            x, y, z, h, alt, spd, hdg = s0[k]
            alt = alt + 100.0 * ((a == 1) - (a == 2))
            hdg = (hdg + 5.0 * ((a == 6) - (a == 5))) % 360.0
            refs.append(reference_fly(x, y, z, h, spd, alt, spd, hdg, 5.0))
        ref = np.array([[q[1] - p[1], q[2] - p[2], q[3] - p[3]]
                        for p, q in zip(*refs, strict=True)])
        assert ref.shape == rel.shape == (tick_times_s(AIR).size, 3)
        # the integrator's first climb tick averages the vertical rate from 0: 1.5 m lower
        assert np.abs(rel[..., :2] - ref[..., :2]).max() < 1.0
        assert np.abs(rel[..., 2] - ref[..., 2]).max() < 2.0


def test_separation_needs_the_core_flight_and_changes_nothing():
    cfg = scenario_config(head_on(0.0, 120.0, 0.0, 0), 40)
    plain = fly(NoopPolicy(), cfg, [0], compute_nominal=False)[0]
    seen = fly(NoopPolicy(), cfg, [0], compute_nominal=False, track_separation=True)[0]
    np.testing.assert_array_equal(plain.records, seen.records)
    assert plain.los_severity is None and plain.nmac_log is None
    assert math.isnan(M.nmac_per_h(plain)) and math.isnan(M.los_min_sep_min_m(plain))
    with pytest.raises(ValueError, match="ExternalFlight"):
        fly_sim(NoopPolicy(), BatchedAirspace(cfg, 1), [0], flight=object(),
                track_separation=True)


# ---------------------------------------------------------------------------- known encounters
@pytest.mark.parametrize("offset_m, dz_m, nmac, crash", [
    (120.0, 0.0, True, False),     # NMAC, no crash: wider than the crash sphere
    (100.0, 20.0, True, False),    # 3-D 102 m: no crash
    (0.0, 50.0, False, True),      # crash 50 m apart vertically: no NMAC (flatter volume)
    (40.0, 10.0, True, True),
    (200.0, 0.0, False, False),
    (600.0, 500.0, False, False),  # a loss of separation, far from an NMAC
])
def test_head_on_pass(offset_m, dz_m, nmac, crash):
    cfg = scenario_config(head_on(0.0, offset_m, dz_m, 0), 40)
    run = fly(NoopPolicy(), cfg, [0], compute_nominal=False, track_separation=True)[0]
    assert run.crash_events == int(crash)
    assert len(run.nmac_log) == int(nmac) and M.nmac_per_h(run) == pytest.approx(
        int(nmac) / (run.duration_s / 3600.0))
    assert run.los_events == 1 and len(run.los_severity) == 1
    ev = run.los_severity[0]
    # sampled every 0.1 s at a closing speed of 460 m/s, the closest sample 0.03 s off the pass
    assert offset_m <= ev["min_sep_m"] <= math.hypot(offset_m, 460.0 * 0.03) + 1e-6
    assert ev["min_sep_norm"] == pytest.approx(max(ev["min_sep_m"] / 10_000.0, dz_m / 600.0))
    # at the decision instants (60 s, 65 s) they are 1.1 km or more apart along track
    assert ev["onset_s"] < MEET_S < ev["end_s"]
    if nmac:
        # entered when the distance fell inside the volume: t = 62.53 − Δ/460 s
        along = math.sqrt(NMAC_RADIUS_M ** 2 - offset_m ** 2)
        assert run.nmac_log[0]["time_s"] == pytest.approx(MEET_S - along / 460.0, abs=1e-6)


def test_a_crossing_at_the_edge_of_c2_and_metrics_over_events():
    """Three passes in one run: the per-run median and minimum over its LoS events."""
    scen = (head_on(-60_000.0, 300.0, 0.0, 0) + head_on(0.0, 2000.0, 0.0, 1)
            + head_on(60_000.0, 5000.0, 590.0, 2))
    run = fly(NoopPolicy(), scenario_config(scen, 40), [0], compute_nominal=False,
              track_separation=True)[0]
    sep = sorted(run.los_severity["min_sep_m"])
    assert len(sep) == 3 and run.los_events == 3 and run.nmac_log.size == 0
    for got, want in zip(sep, (300.0, 2000.0, 5000.0), strict=True):
        assert want <= got <= math.hypot(want, 460.0 * 0.03) + 1e-6
    assert M.los_min_sep_min_m(run) == sep[0] and M.los_min_sep_median_m(run) == sep[1]
    norms = sorted(run.los_severity["min_sep_norm"])
    assert norms[-1] == pytest.approx(590.0 / 600.0)            # vertically near the edge
    assert M.los_min_sep_norm_min(run) == norms[0]
    assert M.los_min_sep_norm_median(run) == pytest.approx(np.median(norms))
    assert np.all(run.los_severity["end_s"] > run.los_severity["onset_s"])


def test_metrics_of_no_events_are_nan_and_bad_logs_are_refused():
    run = M.RunRecord(records=np.zeros(0, M.RECORD_DTYPE), duration_s=7200.0,
                      los_severity=np.zeros(0, LOS_SEVERITY_DTYPE),
                      nmac_log=np.zeros(0, M.NMAC_EVENT_DTYPE))
    assert math.isnan(M.los_min_sep_median_m(run)) and math.isnan(M.los_min_sep_norm_min(run))
    assert M.nmac_per_h(run) == 0.0 and M.all_metrics(run)["nmac_events"] == 0.0
    with pytest.raises(ValueError, match="LOS_SEVERITY_DTYPE"):
        M.RunRecord(records=np.zeros(0, M.RECORD_DTYPE), duration_s=1.0,
                    los_severity=np.zeros(3))
    with pytest.raises(ValueError, match="NMAC_EVENT_DTYPE"):
        M.RunRecord(records=np.zeros(0, M.RECORD_DTYPE), duration_s=1.0, nmac_log=[1, 2])


# ---------------------------------------------------------------------------- against the loop
@pytest.mark.parametrize("policy, air, min_los, min_nmac", [
    (NoopPolicy(), None, 40, 20),
    (JitterPolicy(), None, 80, 4),
    (RandomPolicy(), None, 80, 1),
    # a small C2 that does not contain the NMAC reach: candidates come from the distances
    (JitterPolicy(), AirspaceConfig(c2_radius_m=2000.0, c2_half_height_m=200.0), 20, 4),
])
def test_against_the_plain_loop_reference(policy, air, min_los, min_nmac):
    rng = np.random.default_rng(11)
    scen = [converging(rng, 12), converging(rng, 12)]
    cfg = scenario_config(scen, 90, air)
    air = cfg.airspace
    runs = fly(policy, cfg, [3, 4], compute_nominal=False, track_separation=True)
    hist = record_history(BatchedAirspace(scenario_config(scen, 90, air), 2), policy, [3, 4], 90)
    sev, nmac = loop_separation(hist, air, list(tick_times_s(air)), NMAC_RADIUS_M,
                                NMAC_HALF_HEIGHT_M)
    got_sev = [e for b, r in enumerate(runs) for e in normalised(r.los_severity, b)]
    got_nmac = [e for b, r in enumerate(runs) for e in normalised(r.nmac_log, b)]
    assert sum(r.los_events for r in runs) == len(got_sev) == len(sev) >= min_los
    assert len(got_nmac) == len(nmac) >= min_nmac
    for g, w in zip(sorted(got_sev), sev, strict=True):
        assert g[:3] == w[:3] and g[3] == w[3]
        assert (math.isnan(g[4]) and math.isnan(w[4])) or g[4] == w[4]
        np.testing.assert_allclose(g[5:], w[5:], rtol=1e-9, atol=1e-9)
    for g, w in zip(sorted(got_nmac), nmac, strict=True):
        assert g[:3] == w[:3] and g[3] == pytest.approx(w[3], abs=2e-3)


@pytest.mark.parametrize("world", [
    {"command_delay_steps": 2}, {"noncompliant_fraction": 0.5},
    {"response_accel_mps2": 0.71, "response_climb_mps": 7.6, "response_turn_dps": 1.13},
    {"wind_east_mps": 20.0, "wind_gust_std_mps": 3.0},
])
def test_separation_follows_the_flight_of_every_world(world):
    """The measured track is the core's own motion (``BatchedAirspace.last_motion``), so under
    each world option its end matches the core's state (no RuntimeError) and every loss of
    separation has its severity event."""
    rng = np.random.default_rng(5)
    cfg = scenario_config([converging(rng, 10)], 90)
    for name, value in world.items():
        setattr(cfg.world, name, value)
    run = fly(JitterPolicy(), cfg, [2], compute_nominal=False, track_separation=True)[0]
    assert run.los_events > 0 and len(run.los_severity) == run.los_events
