"""``marl_atc.sim.kinematics`` against slow, obviously-right plain-Python loops: per element or per
pair, with ``math``; closest approaches by the closed form written out per pair and by brute-force
sampling of time on a fine grid, including the degenerate cases (zero relative velocity, a CPA in
the past, a CPA beyond the lookahead)."""

import math

import numpy as np
import pytest

from marl_atc.sim.kinematics import (
    cpa_time_and_distance,
    extrapolate,
    horizontal_cpa,
    horizontal_speed,
    horizontal_tcpa,
    horizontal_velocity,
    pair_delta,
    pairwise_delta,
    segment_min_distance,
    velocity_3d,
)

LOOKAHEAD_S = 300.0
GRID_N = 4001                     # sample times of the brute-force CPA
DT_GRID = LOOKAHEAD_S / (GRID_N - 1)


def _rng():
    return np.random.default_rng(0)


def _loop_cpa(rel_pos, rel_vel, lookahead_s):
    """Closed form for one pair in Python floats: t = clip(−(r·v)/|v|², 0, L) (0 for v = 0)."""
    vv = sum(v * v for v in rel_vel)
    t = 0.0 if vv == 0 else -sum(r * v for r, v in zip(rel_pos, rel_vel, strict=True)) / vv
    t = min(max(t, 0.0), lookahead_s)
    return t, [r + t * v for r, v in zip(rel_pos, rel_vel, strict=True)]


def _grid_min(rel_pos, rel_vel, lookahead_s, n=GRID_N):
    """Brute force: the smallest distance over ``n`` sample times in [0, L], and its time."""
    best = (math.inf, 0.0)
    for k in range(n):
        t = lookahead_s * k / (n - 1)
        d = math.sqrt(sum((r + t * v) ** 2 for r, v in zip(rel_pos, rel_vel, strict=True)))
        best = min(best, (d, t))
    return best


def _pairs(d):
    """Random relative states [P, d] plus the degenerate ones: zero relative velocity, CPA in
    the past (diverging), CPA beyond the lookahead (slow and far), and a dead-centre hit."""
    rng = _rng()
    pos = list(rng.normal(0, 20_000, (12, d)))
    vel = list(rng.normal(0, 200, (12, d)))
    e = np.eye(d)[0]
    pos += [e * 5000.0, e * 5000.0, -e * 100_000.0, -e * 30_000.0]
    vel += [np.zeros(d), e * 100.0, e * 100.0, e * 300.0]
    return np.array(pos), np.array(vel)


# --------------------------------------------------------------------------- velocities
def test_horizontal_velocity_against_math():
    rng = _rng()
    speed = rng.uniform(215, 250, (3, 5))
    heading = rng.uniform(0, 360, (3, 5))
    vx, vy = horizontal_velocity(speed, heading)
    out = np.empty((2, 3, 5))
    ox, oy = horizontal_velocity(speed, heading, out=out)
    assert ox.base is out and oy.base is out
    np.testing.assert_array_equal(out, np.stack([vx, vy]))
    for idx in np.ndindex(speed.shape):
        h = math.radians(heading[idx])
        assert vx[idx] == pytest.approx(speed[idx] * math.sin(h), rel=1e-13, abs=1e-9)
        assert vy[idx] == pytest.approx(speed[idx] * math.cos(h), rel=1e-13, abs=1e-9)


def test_velocity_3d_against_math_and_level_flight():
    rng = _rng()
    speed = rng.uniform(215, 250, 40)
    heading = rng.uniform(0, 360, 40)
    vz = np.where(rng.random(40) < 0.5, 0.0, rng.uniform(-40, 40, 40))
    vz[0] = 300.0                                   # |vz| > speed: horizontal speed 0
    vx, vy, vz_out = velocity_3d(speed, heading, vz)
    assert vz_out is vz
    vh = horizontal_speed(speed, vz)
    for k in range(40):
        ref = math.sqrt(max(speed[k] ** 2 - vz[k] ** 2, 0.0))
        assert vh[k] == pytest.approx(ref, rel=1e-15)
        h = math.radians(heading[k])
        assert vx[k] == pytest.approx(ref * math.sin(h), rel=1e-13, abs=1e-9)
        assert vy[k] == pytest.approx(ref * math.cos(h), rel=1e-13, abs=1e-9)
    assert vh[0] == 0.0
    # Level flight: the two conventions agree bit for bit (sqrt(v·v) = v exactly); climbing,
    # the 3-D one is slower horizontally.
    level = vz == 0.0
    hx, hy = horizontal_velocity(speed, heading)
    np.testing.assert_array_equal(vx[level], hx[level])
    np.testing.assert_array_equal(vy[level], hy[level])
    assert np.all(np.hypot(vx, vy)[~level] < np.hypot(hx, hy)[~level])


# --------------------------------------------------------------------------- pairs
def test_pairwise_and_pair_delta_against_loops():
    rng = _rng()
    a = rng.normal(size=(2, 4))
    own = rng.normal(size=(2, 4))
    d, d_own = pairwise_delta(a), pairwise_delta(a, own)
    assert d.shape == (2, 4, 4)
    for b in range(2):
        for i in range(4):
            for j in range(4):
                assert d[b, i, j] == a[b, j] - a[b, i]
                assert d_own[b, i, j] == a[b, j] - own[b, i]
    b, i, j = np.array([0, 1, 1]), np.array([0, 2, 3]), np.array([3, 0, 1])
    got = pair_delta(a, (b, i), (b, j))
    flat = pair_delta(np.stack([a, 2 * a]).reshape(2, -1), b * 4 + i, b * 4 + j)
    for k in range(3):
        assert got[k] == a[b[k], j[k]] - a[b[k], i[k]]
        assert flat[0, k] == got[k] and flat[1, k] == 2 * got[k]
    assert extrapolate(np.array(1.0), np.array(2.0), np.array(3.0)) == 7.0


# --------------------------------------------------------------------------- closest approach
@pytest.mark.parametrize("d", [2, 3])
def test_cpa_time_and_distance_against_loop_and_grid(d):
    pos, vel = _pairs(d)
    t, miss = cpa_time_and_distance(pos, vel, LOOKAHEAD_S)
    assert t.shape == (len(pos),) and miss.shape == pos.shape
    dt_grid = DT_GRID
    for k in range(len(pos)):
        t_ref, miss_ref = _loop_cpa(pos[k], vel[k], LOOKAHEAD_S)
        assert t[k] == pytest.approx(t_ref, rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(miss[k], miss_ref, rtol=1e-12, atol=1e-6)
        d_grid, _ = _grid_min(pos[k], vel[k], LOOKAHEAD_S)
        d_cpa = float(np.linalg.norm(miss[k]))
        # never worse than any sample, and within half a grid step's travel of the best one
        assert d_grid - np.linalg.norm(vel[k]) * dt_grid / 2 - 1e-6 <= d_cpa <= d_grid + 1e-6
    # degenerate cases (the last four pairs of _pairs)
    n = len(pos)
    assert t[n - 4] == 0.0 and np.array_equal(miss[n - 4], pos[n - 4])     # no relative motion
    assert t[n - 3] == 0.0 and np.array_equal(miss[n - 3], pos[n - 3])     # CPA in the past
    assert t[n - 2] == LOOKAHEAD_S                                          # beyond lookahead
    assert t[n - 1] == pytest.approx(100.0) and np.abs(miss[n - 1]).max() < 1e-9   # hit


def test_horizontal_tcpa_unclipped_against_loop():
    pos, vel = _pairs(2)
    vel[0] = [1e-6, 0.0]                        # |v|² = 1e-12: below a 1e-9 threshold
    t, vv = horizontal_tcpa(pos[:, 0], pos[:, 1], vel[:, 0], vel[:, 1])
    t9, _ = horizontal_tcpa(pos[:, 0], pos[:, 1], vel[:, 0], vel[:, 1], 1e-9)
    for k in range(len(pos)):
        vv_ref = vel[k, 0] ** 2 + vel[k, 1] ** 2
        assert vv[k] == pytest.approx(vv_ref, rel=1e-15)
        ref = 0.0 if vv_ref == 0 else -(pos[k, 0] * vel[k, 0] + pos[k, 1] * vel[k, 1]) / vv_ref
        assert t[k] == pytest.approx(ref, rel=1e-12)
        assert t9[k] == (0.0 if vv_ref <= 1e-9 else t[k])
    n = len(pos)
    assert t[n - 3] == pytest.approx(-50.0)     # diverging: the CPA was 50 s ago
    assert t[n - 2] == pytest.approx(1000.0)    # not clipped to any lookahead
    assert t[n - 4] == 0.0 and t9[0] == 0.0 and t[0] != 0.0


def test_horizontal_cpa_against_grid_and_cpa_time_and_distance():
    pos, vel = _pairs(2)
    t, miss_h = horizontal_cpa(pos[:, 0], pos[:, 1], vel[:, 0], vel[:, 1], LOOKAHEAD_S)
    t2, miss2 = cpa_time_and_distance(pos, vel, LOOKAHEAD_S)
    np.testing.assert_allclose(t, t2, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(miss_h, np.hypot(miss2[:, 0], miss2[:, 1]), rtol=1e-12,
                               atol=1e-6)
    dt_grid = DT_GRID
    for k in range(len(pos)):
        d_grid, t_grid = _grid_min(pos[k], vel[k], LOOKAHEAD_S)
        speed = math.hypot(*vel[k])
        assert d_grid - speed * dt_grid / 2 - 1e-6 <= miss_h[k] <= d_grid + 1e-6
        if speed > 0 and d_grid > 1.0:
            # the grid's best time lies within a grid step of the solve (convex distance)
            assert abs(t[k] - t_grid) <= dt_grid + 1e-9 or miss_h[k] == pytest.approx(d_grid)
    n = len(pos)
    assert (t[n - 4], t[n - 3], t[n - 2]) == (0.0, 0.0, LOOKAHEAD_S)
    assert miss_h[n - 4] == miss_h[n - 3] == 5000.0
    assert miss_h[n - 2] == pytest.approx(70_000.0)


def test_horizontal_cpa_broadcasts_pair_blocks():
    """The dense ``[B, M, M]`` use: every pair equals the per-pair solve."""
    rng = _rng()
    x, y = rng.normal(0, 30_000, (2, 1, 5))
    vx, vy = rng.normal(0, 230, (2, 1, 5))
    t, miss = horizontal_cpa(pairwise_delta(x), pairwise_delta(y), pairwise_delta(vx),
                             pairwise_delta(vy), LOOKAHEAD_S)
    for i in range(5):
        for j in range(5):
            t_ref, m_ref = _loop_cpa([x[0, j] - x[0, i], y[0, j] - y[0, i]],
                                     [vx[0, j] - vx[0, i], vy[0, j] - vy[0, i]], LOOKAHEAD_S)
            assert t[0, i, j] == pytest.approx(t_ref, rel=1e-12, abs=1e-12)
            assert miss[0, i, j] == pytest.approx(math.hypot(*m_ref), rel=1e-12, abs=1e-6)
    assert np.all(t[0, np.arange(5), np.arange(5)] == 0.0)   # the diagonal: no relative motion


def test_segment_min_distance_against_sampling():
    rng = _rng()
    r0 = rng.normal(0, 500, (30, 3))
    r1 = r0 + rng.normal(0, 500, (30, 3))
    r1[0] = r0[0]                                   # no relative motion in the interval
    r1[1] = 3 * r0[1]                               # moving apart: the start is closest
    r1[2] = -r0[2]                                  # passes through 0 at u = 1/2
    got = segment_min_distance(r0, r1)
    n = 2001
    for k in range(30):
        best = min(math.dist([0, 0, 0], r0[k] + (u / (n - 1)) * (r1[k] - r0[k]))
                   for u in range(n))
        chord = math.dist(r0[k], r1[k]) / (n - 1)
        assert best - chord / 2 - 1e-9 <= got[k] <= best + 1e-9
    assert got[0] == pytest.approx(np.linalg.norm(r0[0]), rel=1e-15)
    assert got[1] == pytest.approx(np.linalg.norm(r0[1]), rel=1e-15)
    assert got[2] < 1e-9
