"""The percentile bootstrap of the median (marl_atc.evaluation.bootstrap): determinism, known
cases, and a plain-loop reference drawing the same resamples."""

from __future__ import annotations

import math
import statistics

import numpy as np
import pytest

from marl_atc.evaluation.bootstrap import BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED, median_ci


def ref_percentile(sorted_values: list[float], q: float) -> float:
    """numpy's default ("linear") percentile, written out."""
    pos = (len(sorted_values) - 1) * q / 100.0
    lo = math.floor(pos)
    hi = min(lo + 1, len(sorted_values) - 1)
    return sorted_values[lo] + (pos - lo) * (sorted_values[hi] - sorted_values[lo])


def ref_median_ci(values, n_resamples, level, seed):
    """Resample by hand: the same index draws, a median and a percentile per plain loop."""
    v = sorted(x for x in values if not math.isnan(x))
    idx = np.random.default_rng(seed).integers(0, len(v), size=(n_resamples, len(v)))
    medians = sorted(statistics.median(v[int(k)] for k in row) for row in idx)
    tail = 50.0 * (1.0 - level)
    return ref_percentile(medians, tail), ref_percentile(medians, 100.0 - tail)


def test_against_the_loop_reference():
    rng = np.random.default_rng(0)
    for n in (2, 5, 6, 25):
        values = list(rng.gamma(2.0, 3.0, n))
        values[0] = float("nan")                  # ignored, as by the summary's median
        for level in (0.95, 0.5):
            got = median_ci(values, n_resamples=500, level=level, seed=7)
            want = ref_median_ci(values, 500, level, 7)
            assert got == pytest.approx(want, rel=1e-12, abs=1e-12)


def test_deterministic_and_order_free():
    rng = np.random.default_rng(1)
    values = rng.normal(10.0, 2.0, 25)
    a = median_ci(values)
    assert a == median_ci(values.copy())                      # same runs, same interval
    assert a == median_ci(values[::-1])                       # whatever their order
    assert a == median_ci(list(rng.permutation(values)))
    np.random.seed(123)                                       # the global generator: unused
    assert a == median_ci(values)
    assert a == median_ci(values, seed=BOOTSTRAP_SEED)
    lo, hi = a
    assert lo <= float(np.median(values)) <= hi


def test_known_cases():
    assert median_ci([3.5]) == (3.5, 3.5)
    assert median_ci([2.0] * 7) == (2.0, 2.0)
    nan = median_ci([])
    assert math.isnan(nan[0]) and math.isnan(nan[1])
    assert all(math.isnan(x) for x in median_ci([float("nan")] * 3))
    # two values: resampled medians are 0 (p = 1/4), 0.5 (1/2) or 1 (1/4)
    assert median_ci([0.0, 1.0]) == (0.0, 1.0)
    # five values: the median of 5 draws is one of them, the smallest with p ≈ 0.058 > 2.5 %
    assert median_ci([1.0, 2.0, 3.0, 4.0, 5.0]) == (1.0, 5.0)
    # large normal samples: the half-width is 1.96 standard errors of the median,
    # 1.2533·σ/√n (averaged over samples: a single bootstrap of a median is noisy)
    halves = []
    for seed in range(6):
        values = np.random.default_rng(seed).normal(0.0, 1.0, 801)
        lo, hi = median_ci(values)
        assert lo < np.median(values) < hi
        halves.append((hi - lo) / 2)
    assert np.mean(halves) == pytest.approx(1.96 * 1.2533 / math.sqrt(801), rel=0.1)
    assert BOOTSTRAP_RESAMPLES == 2000


@pytest.mark.parametrize("kwargs, message", [
    (dict(values=np.zeros((2, 3))), "one-dimensional"),
    (dict(values=[1.0], n_resamples=0), "positive integer"),
    (dict(values=[1.0], n_resamples=2.5), "positive integer"),
    (dict(values=[1.0], n_resamples=True), "positive integer"),
    (dict(values=[1.0], level=1.0), r"level must be in \(0, 1\)"),
    (dict(values=[1.0], level=0.0), r"level must be in \(0, 1\)"),
    (dict(values=[1.0], level=float("nan")), r"level must be in \(0, 1\)"),
])
def test_bad_inputs(kwargs, message):
    with pytest.raises(ValueError, match=message):
        median_ci(**kwargs)
