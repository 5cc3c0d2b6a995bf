"""Percentile-bootstrap confidence interval of a median (summary.csv's ``<metric>_ci_lo`` /
``<metric>_ci_hi``).

A (method, density) cell holds few runs (5 seeds for a baseline, 25 for a learned method), so
its median comes with a wide sampling uncertainty that the interquartile range does not state.
:func:`median_ci` resamples the runs of a cell with replacement ``n_resamples`` times, takes the
median of every resample and returns the ``(1 − level)/2`` and ``(1 + level)/2`` percentiles of
those medians (numpy's linear percentiles): the percentile bootstrap.

Determinism: the resamples are drawn from a fresh ``numpy.random.default_rng(seed)`` per call
(never the global generator), after sorting the values, so an interval is a function of the
multiset of values alone: the same runs give the same CSV whatever their order (a merged job
equals one job) and whatever else was computed before.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["BOOTSTRAP_LEVEL", "BOOTSTRAP_RESAMPLES", "BOOTSTRAP_SEED", "median_ci"]

#: Resamples per interval: the percentile's Monte-Carlo error is then well below the interval.
BOOTSTRAP_RESAMPLES = 2000
#: Coverage of the interval.
BOOTSTRAP_LEVEL = 0.95
#: Seed of the generator every interval draws its resamples from.
BOOTSTRAP_SEED = 20_240_528


def median_ci(values: Sequence[float] | np.ndarray, n_resamples: int = BOOTSTRAP_RESAMPLES,
              level: float = BOOTSTRAP_LEVEL, seed: int = BOOTSTRAP_SEED
              ) -> tuple[float, float]:
    """``(lo, hi)``: the percentile-bootstrap ``level`` interval of the median of ``values``.

    Args:
        values: ``[N]`` numbers; NaN entries are ignored (as in the summary's median and IQR).
        n_resamples: number of resamples (each of the size of the non-NaN values), ``>= 1``.
        level: coverage, in (0, 1).
        seed: seed of the ``numpy.random.default_rng`` the resample indices come from.

    Returns:
        ``(nan, nan)`` when no value is left; ``(v, v)`` for a single value ``v``.

    Raises:
        ValueError: ``values`` is not one-dimensional, ``n_resamples`` is not a positive
            integer, or ``level`` is not in (0, 1).
    """
    v = np.asarray(values, dtype=float)
    if v.ndim != 1:
        raise ValueError(f"median_ci needs a one-dimensional sequence of values, got shape "
                         f"{v.shape}")
    if isinstance(n_resamples, bool) or not isinstance(n_resamples, (int, np.integer)) \
            or n_resamples < 1:
        raise ValueError(f"n_resamples must be a positive integer, got {n_resamples!r}")
    if not (isinstance(level, (int, float, np.floating)) and math.isfinite(level)
            and 0.0 < level < 1.0):
        raise ValueError(f"level must be in (0, 1), got {level!r}")
    # sorted: the draws then index the same values whatever order the runs came in
    v = np.sort(v[~np.isnan(v)])
    if v.size == 0:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, v.size, size=(int(n_resamples), v.size))
    medians = np.median(v[idx], axis=1)
    tail = 50.0 * (1.0 - level)
    lo, hi = np.percentile(medians, [tail, 100.0 - tail])
    return float(lo), float(hi)
