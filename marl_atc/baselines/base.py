"""The policy interface shared by baselines, learned actors and the evaluation protocol.

A policy acts on the batched simulation core directly: it reads the per-slot arrays of a
:class:`~marl_atc.sim.core.BatchedAirspace` (``[B, M]``) and returns one action index per slot.

Randomness: ``act(sim, rng)`` accepts

* ``None`` — use the policy's own per-airspace generators, made by :meth:`Policy.reset` from the
  airspaces' evaluation seeds (so run *b*'s random draws depend only on its own seed, never on
  which other runs share the batch);
* a ``numpy.random.Generator`` — one stream for the whole batch;
* a sequence of B generators — one per airspace.

Deterministic policies ignore it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from marl_atc.sim.core import BatchedAirspace

__all__ = ["Policy", "RngLike", "obs_noise_rngs", "per_airspace_rngs", "split_rng"]

RngLike = np.random.Generator | Sequence[np.random.Generator] | None

#: Stream tag mixed into policy seeds so policy randomness never shares a stream with traffic.
POLICY_STREAM = 7_001


@runtime_checkable
class Policy(Protocol):
    """What the evaluation protocol needs from a controller.

    Attributes:
        name: short label used in result tables (``"mvp"``, ``"GAT"`` ...).
    """

    name: str

    def reset(self, sim: BatchedAirspace, seeds: Sequence[int]) -> None:
        """Start of an evaluation batch: ``seeds[b]`` is airspace b's evaluation seed."""

    def act(self, sim: BatchedAirspace, rng: RngLike = None) -> np.ndarray:
        """Actions ``[B, M]`` int64 in 0–6 for the sim's current state (greedy by default).

        Entries of empty slots and uncontrollable aircraft are ignored by the core, but a
        policy should put 0 there (the action mask allows only 0 for uncontrollable ones).
        """


def per_airspace_rngs(seeds: Sequence[int], tag: int = 0) -> list[np.random.Generator]:
    """One generator per airspace, ``SeedSequence([seed, POLICY_STREAM, tag])``."""
    return [np.random.default_rng(np.random.SeedSequence([int(s), POLICY_STREAM, int(tag)]))
            for s in seeds]


def obs_noise_rngs(seeds: Sequence[int]) -> list[np.random.Generator]:
    """One observation-noise generator per run, ``SeedSequence([seed, POLICY_STREAM, 3])``:
    the stream from which a controller's surveillance picture is drawn (learned policies and
    rules alike, so neither shares a stream with traffic or with its own sampling)."""
    return [np.random.default_rng(np.random.SeedSequence([int(s), POLICY_STREAM, 3]))
            for s in seeds]


def split_rng(rng: RngLike, own: list[np.random.Generator] | None, n: int
              ) -> list[np.random.Generator] | np.random.Generator:
    """Resolve the ``rng`` argument of :meth:`Policy.act` (see the module docstring)."""
    if rng is None:
        if own is None or len(own) != n:
            # No reset with seeds: a fixed default stream keeps results reproducible.
            own = per_airspace_rngs(range(n))
        return own
    if isinstance(rng, np.random.Generator):
        return rng
    rngs = list(rng)
    if len(rngs) != n:
        raise ValueError(f"expected {n} generators (one per airspace), got {len(rngs)}")
    return rngs
