"""Poisson traffic (docs/model.md §4, paper §IV.A): the evaluation day, pairs arriving as a Poisson
process over ``duration_s`` at ``density · pairs_per_day_at_1x`` pairs a day.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..settings import AirspaceConfig, TrafficConfig
from .base import SpawnQueue, TrafficMode, empty_queue
from .draws import draw_groups, draw_pairs

DAY_S = 86_400.0
#: Slots per 1× of Poisson density.  Measured on 24-hour days under a random policy (grown
#: core): at most 39 aircraft at once at 1×, 52 at 1.5× (34 under no-action).
POISSON_SLOTS_PER_DENSITY = 64


def pairs_per_day(traffic: TrafficConfig) -> float:
    """Mean number of pairs per 24 h at the configured density."""
    return traffic.density * traffic.pairs_per_day_at_1x


def arrival_rate_per_s(traffic: TrafficConfig) -> float:
    """Mean pair arrivals per second at ``traffic.density``."""
    return pairs_per_day(traffic) / DAY_S


def arrival_draw_size(traffic: TrafficConfig) -> int:
    """Inter-arrival gaps :func:`poisson_queue` draws at once at ``traffic.density``:
    ``⌊E + 10·√E + 20⌋`` with ``E`` the expected pair arrivals over ``duration_s`` (0 without
    traffic).  More arrivals than that would need a ~10-sigma excess."""
    rate_per_s = arrival_rate_per_s(traffic)
    if rate_per_s <= 0:
        return 0
    expected = rate_per_s * traffic.duration_s
    return int(expected + 10 * math.sqrt(expected) + 20)


def poisson_queue(rng: np.random.Generator, air: AirspaceConfig,
                  traffic: TrafficConfig) -> SpawnQueue:
    """The evaluation day: pairs arriving as a Poisson process over ``duration_s``.

    With ``traffic.density_max`` set, the episode's density is first drawn uniformly from
    ``[density, density_max]`` (mixed-density training traffic).
    """
    if traffic.density_max is not None:
        traffic = dataclasses.replace(
            traffic, density=float(rng.uniform(traffic.density, traffic.density_max)))
    rate_per_s = arrival_rate_per_s(traffic)
    if rate_per_s <= 0:
        return empty_queue()
    gaps = rng.exponential(1.0 / rate_per_s, size=arrival_draw_size(traffic))
    times = np.cumsum(gaps)
    while times[-1] < traffic.duration_s:  # vanishingly rare: extend the arrival stream
        times = np.concatenate([times, times[-1] + np.cumsum(
            rng.exponential(1.0 / rate_per_s, size=times.size))])
    times = times[times < traffic.duration_s]
    if traffic.group_fraction > 0:
        return SpawnQueue(_mixed_table(rng, times, air, traffic))
    table = draw_pairs(rng, times.size, air, traffic)
    table[:, 0] = np.repeat(times, 2)
    return SpawnQueue(table)


def _mixed_table(rng: np.random.Generator, times: np.ndarray, air: AirspaceConfig,
                 traffic: TrafficConfig) -> np.ndarray:
    """The queue table of arrivals at ``times`` ``[A]`` when each is a group
    (:func:`draw_groups`) with probability ``group_fraction``, else a pair; ``pair`` = the
    arrival's index, rows sorted by entry time (stable: arrival order breaks ties)."""
    is_group = rng.random(times.size) < traffic.group_fraction
    pairs = draw_pairs(rng, int(np.count_nonzero(~is_group)), air, traffic)
    pair_arrival = np.flatnonzero(~is_group)
    pairs[:, 0] = np.repeat(times[pair_arrival], 2)
    pairs[:, 9] = np.repeat(pair_arrival, 2)
    groups, member_of = draw_groups(rng, int(np.count_nonzero(is_group)), air, traffic)
    group_arrival = np.flatnonzero(is_group)[member_of]
    groups[:, 0] += times[group_arrival]
    groups[:, 9] = group_arrival
    table = np.concatenate([pairs, groups])
    return table[np.lexsort((table[:, 9], table[:, 0]))]


def _members_max(traffic: TrafficConfig) -> int:
    """The most aircraft one arrival brings: 2 (a pair), or ``group_size_max`` with groups."""
    return traffic.group_size_max if traffic.group_fraction > 0 else 2


def _members_mean(traffic: TrafficConfig) -> float:
    """The mean aircraft per arrival (group sizes uniform in [3, ``group_size_max``])."""
    group_mean = (3 + traffic.group_size_max) / 2
    return 2 + traffic.group_fraction * (group_mean - 2)


class PoissonTraffic(TrafficMode):
    """``traffic.mode = "poisson"``: :func:`poisson_queue` days, truncated at ``duration_s``."""

    name = "poisson"
    step_limit_from = "duration_s"

    def max_aircraft(self, air: AirspaceConfig) -> int:
        """Both members of every drawn arrival, ``2 · arrival_draw_size``, at the densest day
        this traffic can draw (``density_max`` when set: :func:`poisson_queue` draws each
        day's density up to it, so a bound at ``density`` could be exceeded)."""
        densest = max(self.traffic.density, self.traffic.density_max or 0.0)
        return _members_max(self.traffic) * arrival_draw_size(
            dataclasses.replace(self.traffic, density=densest))

    def slot_capacity(self, air: AirspaceConfig) -> int:
        """``64 · ceil(density)`` (≥ 64, at ``density_max`` when set): Poisson traffic has no
        cap, and this leaves headroom over the measured maxima (:data:`POISSON_SLOTS_PER_DENSITY`).
        A pair that finds no slot waits, which changes the traffic; denser days need more."""
        density = max(self.traffic.density, self.traffic.density_max or 0.0)
        return POISSON_SLOTS_PER_DENSITY * max(1, math.ceil(density * _members_mean(
            self.traffic) / 2))

    def queue(self, rng: np.random.Generator, air: AirspaceConfig) -> SpawnQueue:
        """One day's arrivals (:func:`poisson_queue`)."""
        return poisson_queue(rng, air, self.traffic)

    def step_limit(self, air: AirspaceConfig) -> int:
        """``duration_s / decision_dt_s`` (17 280 steps for the 24-hour day)."""
        return int(round(self.traffic.duration_s / air.decision_dt_s))
