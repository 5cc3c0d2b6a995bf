"""Training traffic (docs/model.md §4, paper §V.C): pairs entering as a concurrency cap allows.

At reset and after every step as many pairs enter as keep the count ≤ ``max_concurrent``, until
``max_total // 2`` pairs have entered; ``step_limit`` truncates.
"""

from __future__ import annotations

import numpy as np

from ..settings import AirspaceConfig, TrafficConfig
from .base import SpawnQueue, TrafficMode
from .draws import draw_pairs


def training_queue(rng: np.random.Generator, air: AirspaceConfig,
                   traffic: TrafficConfig) -> SpawnQueue:
    """Pairs for one training episode: ``max_total // 2`` pairs, entering as the cap allows."""
    return SpawnQueue(draw_pairs(rng, traffic.max_total // 2, air, traffic))


class TrainingTraffic(TrafficMode):
    """``traffic.mode = "training"``: at most ``max_concurrent`` aircraft at once, in pairs,
    ``max_total // 2`` pairs per episode (their ``t_s`` is ignored)."""

    name = "training"
    scheduled = False

    def max_aircraft(self, air: AirspaceConfig) -> int:
        """Every pair of the episode: ``2 · (max_total // 2)``."""
        return 2 * (self.traffic.max_total // 2)

    def slot_capacity(self, air: AirspaceConfig) -> int:
        """``2 · max_concurrent``: at most ``max_concurrent`` aircraft fly at once, and in the
        worst step all of them leave (their slots are blocked for that step) while as many
        newcomers enter."""
        return 2 * self.traffic.max_concurrent

    def queue(self, rng: np.random.Generator, air: AirspaceConfig) -> SpawnQueue:
        """The episode's pairs (:func:`training_queue`)."""
        return training_queue(rng, air, self.traffic)

    def due(self, present: np.ndarray, queue_remaining: np.ndarray, spawn_step: np.ndarray,
            step_count: np.ndarray) -> np.ndarray:
        """``[B]`` bool: pairs are left and one more pair fits under the cap."""
        n_present = present.sum(axis=1)
        return (queue_remaining > 0) & (n_present + 2 <= self.traffic.max_concurrent)

    def n_entering(self, queue: SpawnQueue, present_row: np.ndarray, now_s: float) -> int:
        """As many whole pairs as fit under the cap (``now_s`` is ignored)."""
        n_pairs = max(0, (self.traffic.max_concurrent - int(np.count_nonzero(present_row))) // 2)
        return min(2 * n_pairs, queue.remaining)

    def n_fitting(self, n_free: int) -> int:
        """An even count: the members of a pair enter together."""
        return n_free - n_free % 2
