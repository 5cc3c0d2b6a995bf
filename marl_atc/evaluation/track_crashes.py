"""Crashes along sampled tracks: the core's crash rule applied to positions another simulator
flew (``marl_atc.evaluation.bluesky_loop`` reads BlueSky's positions after each of its time
steps).

A pair crashes when its 3-D distance drops below ``crash_distance_m`` (docs/model.md §3) at the
closest approach of some interval between two samples, each aircraft moving on a straight line
within an interval (segment CPA, ``marl_atc.sim.kinematics.segment_min_distance``), as the core
does on its 0.1 s ticks.  Losses of separation need no such module: they are judged at the
decision instants (the pair geometry of the core, fed with the other simulator's positions).
"""

from __future__ import annotations

import numpy as np

from marl_atc.sim.kinematics import segment_min_distance

__all__ = ["track_crashes"]


def track_crashes(track_m: np.ndarray, crash_distance_m: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The pairs of aircraft whose sampled tracks come closer than ``crash_distance_m``.

    ``track_m``: float ``[S + 1, N, 3]``, the ``(x, y, z)`` metres of N aircraft at S + 1
    sample instants (the step's start and the end of each of its S sub-steps).  Returns
    ``(i, j)``, int ``[K]`` each, the crashed pairs with ``i < j`` in ``(i, j)`` order.
    """
    track_m = np.asarray(track_m, dtype=float)
    if track_m.ndim != 3 or track_m.shape[2] != 3 or track_m.shape[0] < 1:
        raise ValueError(f"track_m must have shape [S + 1, N, 3], got {track_m.shape}")
    n = track_m.shape[1]
    i, j = np.triu_indices(n, k=1)
    if i.size == 0:
        return i, j
    # A pair's distance changes by at most its closing travel over the track, so pairs that
    # start farther apart than that plus the crash distance cannot crash: skip them.
    step_m = np.linalg.norm(np.diff(track_m, axis=0), axis=2).sum(axis=0)       # [N]
    start = np.linalg.norm(track_m[0, j] - track_m[0, i], axis=1)
    near = start < step_m[i] + step_m[j] + crash_distance_m
    i, j = i[near], j[near]
    rel = track_m[:, j] - track_m[:, i]                                          # [S + 1, K, 3]
    if track_m.shape[0] == 1:
        d_min = np.linalg.norm(rel[0], axis=1)
    else:
        d_min = segment_min_distance(rel[:-1], rel[1:]).min(axis=0)
    hit = d_min < crash_distance_m
    return i[hit], j[hit]
