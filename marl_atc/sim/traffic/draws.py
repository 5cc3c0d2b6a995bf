"""Pair geometry draws shared by the traffic modes (model.md §4): pairs on guaranteed
collision courses.

Every draw comes from the airspace's own ``numpy.random.Generator``, so an airspace's traffic
does not depend on how many airspaces are simulated beside it.  Draws are vectorised: a block of
candidate pairs is drawn at once and the rejected ones discarded.
"""

from __future__ import annotations

import numpy as np

from ..geometry import wrap_deg_360
from ..kinematics import circle_exit_time_s
from ..settings import AirspaceConfig, TrafficConfig
from .base import SPAWN_FIELDS


def _grid(rng: np.random.Generator, low: float, high: float, step: float, n: int) -> np.ndarray:
    """``[n]`` values drawn uniformly from the grid ``low, low + step, …, high``."""
    count = int(round((high - low) / step)) + 1
    return low + step * rng.integers(0, count, size=n)


def draw_pairs(rng: np.random.Generator, n_pairs: int, air: AirspaceConfig,
               traffic: TrafficConfig) -> np.ndarray:
    """Draw ``n_pairs`` pairs on collision courses; returns ``[2·n_pairs, len(SPAWN_FIELDS)]``.

    Both members enter at the same instant on the border (``t_s`` = 0 here) and, flying straight
    at their initial speeds, meet at a point P inside the circle after ``t* ≥ min_warning_time_s``.
    Rows ``2k`` and ``2k+1`` form pair ``k``.
    """
    radius = air.radius_m
    rows: list[np.ndarray] = []
    have = 0
    while have < n_pairs:
        n = max(64, 4 * (n_pairs - have))
        theta = rng.uniform(0.0, 2.0 * np.pi, size=n)
        e1 = radius * np.stack([np.sin(theta), np.cos(theta)], axis=-1)
        h1 = _grid(rng, 0.0, 355.0, air.heading_step_deg, n)
        h2 = _grid(rng, 0.0, 355.0, air.heading_step_deg, n)
        v1 = _grid(rng, air.speed_min_mps, air.speed_max_mps, air.speed_step_mps, n)
        v2 = _grid(rng, air.speed_min_mps, air.speed_max_mps, air.speed_step_mps, n)
        alt = _grid(rng, air.alt_min_m, air.alt_max_m, air.alt_step_m, n)
        off = traffic.desired_heading_offset_max_deg
        d_h = _grid(rng, -off, off, air.heading_step_deg, 2 * n).reshape(n, 2)
        d_s = _grid(rng, air.speed_min_mps, air.speed_max_mps, air.speed_step_mps,
                    2 * n).reshape(n, 2)
        d_z = _grid(rng, air.alt_min_m, air.alt_max_m, air.alt_step_m, 2 * n).reshape(n, 2)
        u1 = np.stack([np.sin(np.deg2rad(h1)), np.cos(np.deg2rad(h1))], axis=-1)
        u2 = np.stack([np.sin(np.deg2rad(h2)), np.cos(np.deg2rad(h2))], axis=-1)
        w = v1[:, None] * u1 - v2[:, None] * u2
        e1w = np.einsum("nk,nk->n", e1, w)
        ww = np.einsum("nk,nk->n", w, w)
        t_star = -2.0 * e1w / np.where(ww > 0, ww, 1.0)
        p = e1 + (v1 * t_star)[:, None] * u1
        e2 = p - (v2 * t_star)[:, None] * u2
        ok = ((h1 != h2) & (ww > 0) & (e1w < 0) & (t_star >= max(traffic.min_warning_time_s,
                                                                    1e-9))
              & (np.einsum("nk,nk->n", e1, u1) < 0) & (np.einsum("nk,nk->n", e2, u2) < 0)
              & (np.einsum("nk,nk->n", p, p) < radius * radius))
        idx = np.flatnonzero(ok)[: n_pairs - have]
        k = idx.size
        if k == 0:
            continue
        pair_rows = np.zeros((k, 2, len(SPAWN_FIELDS)))
        pair_rows[:, 0, 1:3] = e1[idx]
        pair_rows[:, 1, 1:3] = e2[idx]
        pair_rows[:, :, 3] = alt[idx, None]
        pair_rows[:, 0, 4] = h1[idx]
        pair_rows[:, 1, 4] = h2[idx]
        pair_rows[:, 0, 5] = v1[idx]
        pair_rows[:, 1, 5] = v2[idx]
        pair_rows[:, :, 6] = d_z[idx]
        pair_rows[:, :, 7] = d_s[idx]
        pair_rows[:, :, 8] = wrap_deg_360(pair_rows[:, :, 4] + d_h[idx])
        rows.append(pair_rows)
        have += k
    table = np.concatenate(rows, axis=0).reshape(2 * n_pairs, len(SPAWN_FIELDS)) if rows else \
        np.zeros((0, len(SPAWN_FIELDS)))
    table[:, 9] = np.repeat(np.arange(n_pairs), 2)
    return table


def draw_groups(rng: np.random.Generator, n_groups: int, air: AirspaceConfig,
                traffic: TrafficConfig) -> tuple[np.ndarray, np.ndarray]:
    """Draw ``n_groups`` groups of 3 to ``traffic.group_size_max`` aircraft converging on one
    point; returns ``(table, group)``: ``table`` ``[K, len(SPAWN_FIELDS)]`` (``t_s`` = each
    member's entry offset from its group's first entry, ≥ 0; ``pair`` unset) and ``group``
    ``[K]`` int, the group index of each row (rows of a group are contiguous).

    Per group: a meeting point P uniform in the disc of 0.6·radius (so that every member flies
    a good part of the sector before it), one flight level, distinct headings on the heading
    grid; member i enters on the border straight upstream of P and, flying straight at its
    initial speed, passes P at the group's meeting time + δ_i, δ_i uniform in
    ``[-group_time_spread_s, group_time_spread_s]``.  A group whose earliest member would reach P
    sooner than ``min_warning_time_s`` after entering is drawn again.  Desired states are drawn
    as for pairs (:func:`draw_pairs`).  A loop over groups is fine here: it runs once per
    episode, not per step.
    """
    radius = air.radius_m
    off = traffic.desired_heading_offset_max_deg
    n_headings = int(round(360.0 / air.heading_step_deg))
    tables, groups = [], []
    g = 0
    while g < n_groups:
        k = int(rng.integers(3, traffic.group_size_max + 1))
        r = 0.6 * radius * np.sqrt(rng.random())
        ang = rng.uniform(0.0, 2.0 * np.pi)
        p = r * np.array([np.sin(ang), np.cos(ang)])
        heading = air.heading_step_deg * rng.choice(n_headings, size=k, replace=False)
        speed = _grid(rng, air.speed_min_mps, air.speed_max_mps, air.speed_step_mps, k)
        alt = _grid(rng, air.alt_min_m, air.alt_max_m, air.alt_step_m, 1)[0]
        spread = traffic.group_time_spread_s
        delta = rng.uniform(-spread, spread, size=k) if spread > 0 else np.zeros(k)
        d_h = _grid(rng, -off, off, air.heading_step_deg, k)
        d_s = _grid(rng, air.speed_min_mps, air.speed_max_mps, air.speed_step_mps, k)
        d_z = _grid(rng, air.alt_min_m, air.alt_max_m, air.alt_step_m, k)
        u = np.stack([np.sin(np.deg2rad(heading)), np.cos(np.deg2rad(heading))], axis=-1)
        # flying P's track backwards, the time to the border is the time from entry to P
        to_p_s = circle_exit_time_s(p[0], p[1], -speed * u[:, 0], -speed * u[:, 1], radius)
        upstream_m = speed * to_p_s
        if to_p_s.min() < max(traffic.min_warning_time_s, 1e-9):
            continue
        entry_s = (to_p_s - delta).max() - (to_p_s - delta)   # passes P at meet + δ_i
        rows = np.zeros((k, len(SPAWN_FIELDS)))
        rows[:, 0] = entry_s
        rows[:, 1:3] = p - upstream_m[:, None] * u
        rows[:, 3] = alt
        rows[:, 4] = heading
        rows[:, 5] = speed
        rows[:, 6] = d_z
        rows[:, 7] = d_s
        rows[:, 8] = wrap_deg_360(heading + d_h)
        tables.append(rows)
        groups.append(np.full(k, g))
        g += 1
    if not tables:
        return np.zeros((0, len(SPAWN_FIELDS))), np.zeros(0, np.int64)
    return np.concatenate(tables), np.concatenate(groups)
