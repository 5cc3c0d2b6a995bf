"""Pair geometry draws shared by the traffic modes (model.md §4): pairs on guaranteed
collision courses.

Every draw comes from the airspace's own ``numpy.random.Generator``, so an airspace's traffic
does not depend on how many airspaces are simulated beside it.  Draws are vectorised: a block of
candidate pairs is drawn at once and the rejected ones discarded.
"""

from __future__ import annotations

import numpy as np

from ..geometry import wrap_deg_360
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
