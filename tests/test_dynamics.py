"""The closed-form step against the literal 0.1 s reference integrator (docs/model.md §1)."""

import numpy as np
import pytest
from reference import reference_fly

from marl_atc.sim import AirspaceConfig
from marl_atc.sim.dynamics import apply_actions, plan_step, position_at

AIR = AirspaceConfig()


def _core_fly(x, y, z, h, s, alt_cmd, spd_cmd, hdg_cmd, t):
    a = lambda v: np.array([float(v)])  # noqa: E731
    m = plan_step(a(x), a(y), a(z), a(h), a(alt_cmd), a(spd_cmd), a(hdg_cmd), AIR)
    px, py, pz, ph = position_at(m, t, AIR)
    return px[0], py[0], pz[0], ph[0]


def test_climb_100m_settles_like_the_reference_sim():
    ref = reference_fly(0, 0, 8000, 0, 230, 8100, 230, 0, 5.0)
    z = {round(t, 1): zz for t, _, _, zz, _ in ref}
    assert abs(z[3.4] - 8100) < 1.5          # at target 3.4 s after the command
    assert max(zz for _, _, _, zz, _ in ref) - 8100 <= 1.5   # ≤ 1.5 m overshoot
    assert all(abs(z[round(t, 1)] - 8100) < 1.0 for t in np.arange(3.7, 5.0, 0.1))
    assert abs(_core_fly(0, 0, 8000, 0, 230, 8100, 230, 0, 5.0)[2] - 8100) < 1e-9
    # the closed form reaches the target at 100 / (230 sin 7.5°) ≈ 3.33 s
    assert abs(_core_fly(0, 0, 8000, 0, 230, 8100, 230, 0, 3.4)[2] - 8100) < 1e-9


def test_5deg_turn_takes_3_4s():
    ref = reference_fly(0, 0, 8000, 0, 230, 8000, 230, 5, 5.0)
    h = {round(t, 1): hh for t, _, _, _, hh in ref}
    assert h[3.3] < 5.0 - 1e-6 and abs(h[3.4] - 5.0) < 1e-9
    assert abs(_core_fly(0, 0, 8000, 0, 230, 8000, 230, 5, 3.4)[3] - 5.0) < 1e-9


@pytest.mark.parametrize("seed", range(5))
def test_closed_form_matches_reference_over_many_steps(seed):
    """Random action sequences: after every 5 s step the positions agree within a few metres."""
    rng = np.random.default_rng(seed)
    x, y, z, h, s = 1000.0, -2000.0, 8000.0, float(rng.integers(0, 72) * 5), 230.0
    alt_c, spd_c, hdg_c = z, s, h
    rx, ry, rz, rh = x, y, z, h
    for _ in range(40):
        act = np.array([int(rng.integers(0, 7))])
        alt_c, spd_c, hdg_c = (float(v[0]) for v in apply_actions(
            act, np.array([alt_c]), np.array([spd_c]), np.array([hdg_c]), AIR))
        x, y, z, h = _core_fly(x, y, z, h, s, alt_c, spd_c, hdg_c, AIR.decision_dt_s)
        s = spd_c
        ref = reference_fly(rx, ry, rz, rh, s, alt_c, spd_c, hdg_c, AIR.decision_dt_s)
        _, rx, ry, rz, rh = ref[-1]
        assert np.hypot(x - rx, y - ry) < 3.0
        assert abs(z - rz) < 1.5
        assert abs((h - rh + 180) % 360 - 180) < 1e-6
        # keep integrating both from their own states, so errors would accumulate if biased
    assert np.hypot(x - rx, y - ry) < 5.0


def test_sub_step_positions_match_reference():
    """Mid-step positions (used by crash detection) follow the reference within a metre."""
    ref = reference_fly(0, 0, 8000, 90, 240, 7900, 240, 85, 5.0)
    for t, rx, ry, rz, _ in ref[::7]:
        x, y, z, _ = _core_fly(0, 0, 8000, 90, 240, 7900, 240, 85, t)
        assert np.hypot(x - rx, y - ry) < 1.0 and abs(z - rz) < 1.6


def test_clamps_hold():
    alt, spd, hdg = apply_actions(np.array([1, 3, 6, 2, 4, 5]),
                                  np.array([10000.0, 8000, 8000, 6000, 8000, 8000]),
                                  np.array([230.0, 250, 230, 230, 215, 230]),
                                  np.array([0.0, 0, 357.5, 0, 0, 2.5]), AIR)
    assert alt[0] == 10000 and alt[3] == 6000
    assert spd[1] == 250 and spd[4] == 215
    assert 0 <= hdg[2] < 360 and abs(hdg[2] - 2.5) < 1e-9
    assert abs(hdg[5] - 357.5) < 1e-9


@pytest.mark.parametrize("seed", range(3))
def test_fast_step_equals_general_closed_form(seed):
    """``fly_step`` (the core's hot path) gives exactly what the general closed form gives
    (``plan_step`` + ``position_at`` at dt, finished phases snapped onto their commands,
    ``vertical_rate_at_end``), which the tests above check against the 0.1 s reference —
    including turns and climbs in the same step, unfinished phases and 0°/360° wraps."""
    from marl_atc.sim.dynamics import fly_step, vertical_rate_at_end

    rng = np.random.default_rng(seed)
    n = 500
    x, y = rng.uniform(-1e5, 1e5, n), rng.uniform(-1e5, 1e5, n)
    z = 6000.0 + 100.0 * rng.integers(0, 41, n) + rng.choice([0.0, 37.5], n)
    h = rng.choice([0.0, 5.0, 355.0, 180.0, 92.5], n)
    alt_c = np.clip(z + rng.choice([-300.0, -100.0, 0.0, 100.0, 250.0], n), 6000, 10000)
    spd_c = rng.choice([215.0, 230.0, 250.0], n)
    hdg_c = (h + rng.choice([-10.0, -5.0, 0.0, 5.0, 12.5], n)) % 360.0
    dt = AIR.decision_dt_s
    m = plan_step(x, y, z, h, alt_c, spd_c, hdg_c, AIR)
    gx, gy, gz, gh = position_at(m, dt, AIR)
    gh = np.where(m.turn_time_s < dt, hdg_c, gh)
    gz = np.where(m.climb_time_s < dt, alt_c, gz)
    _, fx, fy, fz, fh, fvz = fly_step(x, y, z, h, alt_c, spd_c, hdg_c, AIR)
    np.testing.assert_allclose(fx, gx, rtol=0, atol=1e-6)
    np.testing.assert_allclose(fy, gy, rtol=0, atol=1e-6)
    np.testing.assert_allclose(fz, gz, rtol=0, atol=1e-9)
    np.testing.assert_allclose((fh - gh + 180) % 360 - 180, 0.0, atol=1e-9)
    np.testing.assert_array_equal(fvz, vertical_rate_at_end(m, AIR))


# ----------------------------------------------------------------- the stages of fly_step
def _batch(path: str, n: int, seed: int = 0):
    """Start states and commands whose batch takes ``fly_phases``' path ``path``."""
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(-1e5, 1e5, n), rng.uniform(-1e5, 1e5, n)
    z = 6000.0 + 100.0 * rng.integers(5, 36, n) + rng.choice([0.0, 37.5], n)
    h = rng.choice([0.0, 5.0, 355.0, 180.0, 92.5], n)
    dz = rng.choice([-300.0, -100.0, 0.0, 100.0, 250.0], n)
    dh = rng.choice([-10.0, -5.0, 5.0, 12.5], n)
    spd_c = rng.choice([215.0, 230.0, 250.0], n)
    turns = np.ones(n, bool) if path == "turn_and_climb" else (
        np.zeros(n, bool) if path == "straight" else rng.random(n) < 0.5)
    climbs = np.ones(n, bool) if path == "turn_and_climb" else ~turns
    alt_c = z + np.where(climbs, dz, 0.0)
    hdg_c = (h + np.where(turns, dh, 0.0)) % 360.0
    return x, y, z, h, alt_c, spd_c, hdg_c


PATHS = [("turn_and_climb", 40), ("straight", 40), ("one_at_a_time", 40),
         ("one_at_a_time", 600)]   # 600 >= WRAP_SHIFT_MIN_SIZE: the large-array branch


def test_plan_phases_is_plan_step_stacked():
    """Stage 1: the stacked plan is :func:`plan_step` (checked against the 0.1 s reference
    above) to the bit, and its ``times`` rows are the motion's phase durations."""
    from marl_atc.sim.dynamics import CLIMB, TURN, plan_phases

    for path, n in PATHS:
        x, y, z, h, alt_c, spd_c, hdg_c = _batch(path, n)
        motion, times = plan_phases(x, y, z, h, alt_c, spd_c, hdg_c, AIR)
        ref = plan_step(x, y, z, h, alt_c, spd_c, hdg_c, AIR)
        for name in ref.__dataclass_fields__:
            np.testing.assert_array_equal(getattr(motion, name), getattr(ref, name), name)
        np.testing.assert_array_equal(times[TURN], motion.turn_time_s)
        np.testing.assert_array_equal(times[CLIMB], motion.climb_time_s)


@pytest.mark.parametrize("path, n", PATHS)
def test_each_phase_path_flies_the_general_closed_form_and_the_reference(path, n):
    """Stage 2: each path of ``fly_phases`` ends the phases (at t2) where the general closed
    form does, with the heading after the turn, and picks that path for its batch; the whole
    step then ends within the tolerance above of the literal 0.1 s integrator."""
    from marl_atc.sim import dynamics as D

    x, y, z, h, alt_c, spd_c, hdg_c = _batch(path, n)
    m, _ = D.plan_phases(x, y, z, h, alt_c, spd_c, hdg_c, AIR)
    max_rate = np.array(AIR.max_turn_rate_dps)
    rt = m.turn_dir * max_rate * m.turn_time_s
    t2 = np.maximum(m.turn_time_s, m.climb_time_s)
    own = {"turn_and_climb": lambda: D.phases_turn_and_climb(m, rt, t2, max_rate),
           "straight": lambda: D.phases_straight(m, t2, np.stack([x, y])),
           "one_at_a_time": lambda: D.phases_one_at_a_time(m, rt, t2, np.stack([x, y]))}
    xy, unit = own[path]()
    chosen, chosen_unit = D.fly_phases(m, rt, t2, np.stack([x, y]), max_rate)
    np.testing.assert_array_equal(chosen, xy)
    np.testing.assert_array_equal(chosen_unit, unit)
    gx, gy, _, gh = position_at(m, t2, AIR)
    np.testing.assert_allclose(xy, np.stack([gx, gy]), rtol=0, atol=1e-6)
    ang = np.deg2rad(gh)
    np.testing.assert_allclose(unit, np.stack([np.sin(ang), np.cos(ang)]), rtol=0, atol=1e-12)
    _, fx, fy, fz, fh, _ = D.fly_step(x, y, z, h, alt_c, spd_c, hdg_c, AIR)
    for k in range(0, n, max(1, n // 8)):
        _, rx, ry, rz, rh = reference_fly(x[k], y[k], z[k], h[k], spd_c[k], alt_c[k], spd_c[k],
                                          hdg_c[k], AIR.decision_dt_s)[-1]
        assert np.hypot(fx[k] - rx, fy[k] - ry) < 3.0
        # mid-climb the reference lags by its trapezoid's half tick at the full vertical rate
        lag_m = 0.5 * AIR.tick_s * m.vz_max_mps[k] + 0.1
        assert abs(fz[k] - rz) < lag_m and abs((fh[k] - rh + 180) % 360 - 180) < 1e-6


def test_snap_to_commands_lands_finished_phases_and_keeps_unfinished_ones():
    """Stage 4: a phase finished inside the step ends exactly on its command (as the 0.1 s
    reference settles on it); an unfinished one (a 300 m climb, a 12.5° turn take longer than
    5 s) ends where the general closed form is, still climbing at vertical_rate_at_end."""
    from marl_atc.sim import dynamics as D

    x = y = np.zeros(4)
    z, h = np.full(4, 8000.0), np.full(4, 90.0)
    alt_c = z + np.array([100.0, 300.0, 0.0, 0.0])
    hdg_c = h + np.array([0.0, 0.0, 5.0, 12.5])
    spd_c = np.full(4, 230.0)
    m, times = D.plan_phases(x, y, z, h, alt_c, spd_c, hdg_c, AIR)
    rt = m.turn_dir * np.array(AIR.max_turn_rate_dps) * m.turn_time_s
    z1, h1, vz1 = D.snap_to_commands(m, times, rt, alt_c, hdg_c,
                                     np.array(AIR.decision_dt_s), None)
    _, _, gz, gh = position_at(m, AIR.decision_dt_s, AIR)
    assert z1[0] == alt_c[0] and h1[2] == hdg_c[2]                  # finished: on command
    np.testing.assert_allclose([z1[1], h1[3]], [gz[1], gh[3]], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(vz1, D.vertical_rate_at_end(m, AIR))
    for k in (0, 2):
        _, _, _, rz, rh = reference_fly(0, 0, 8000, 90, 230, alt_c[k], 230, hdg_c[k],
                                        AIR.decision_dt_s)[-1]
        assert abs(z1[k] - rz) < 1.0 and abs(h1[k] - rh) < 1e-9
    # nobody unfinished: the commands themselves come back (the core copies them in one pass)
    z1, h1, vz1 = D.snap_to_commands(m, times, rt, alt_c, hdg_c, np.array(AIR.decision_dt_s),
                                     np.array([True, False, True, False]))
    assert z1 is alt_c and h1 is hdg_c and vz1.ndim == 0 and vz1 == 0.0
