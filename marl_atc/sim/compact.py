"""Pairwise work on the present aircraft only: the present-first slot layout.

A core pads every airspace to ``M`` slots, and Poisson traffic leaves most of them empty (the
TorchRL training env gives ``poisson_mixed`` traffic 128 slots for 0–55 aircraft, 10 on
average), so a dense ``[B, M, M]`` pair computation is mostly spent on empty slots.
:func:`present_groups` moves each airspace's present slots to the front, in slot order (stable),
and cuts the slot axis to the largest present count ``P`` of the airspaces computed together;
pairwise blocks are then computed on ``[B_g, P, P]`` and the per-slot results scattered back
(:meth:`PresentSlots.scatter_into`).  Airspaces with very different counts (an episode's first
minutes beside a 2× busy hour) are computed in separate groups of similar counts
(:func:`count_groups`), each cut to its own ``P``.

This is exact, not an approximation, wherever the dense result of an empty slot or an empty pair
is a constant (0, +inf, "not valid"): every per-pair value is computed with the same element-wise
operations on the same numbers, airspaces never interact, and the stable order keeps the slot
order among the present aircraft, so stable sorts and ties come out the same.

This module is the one home of the present-first layout for numpy arrays: the slot order
(:func:`present_first_slots`), one airspace group's layout with its gathers and scatter
(:func:`present_slots`, :class:`PresentSlots`) and the grouping (:func:`count_groups`).
:mod:`marl_atc.models.compact` is its torch counterpart for tensors that live on a device; it
shares :func:`count_groups`, and its slot order equals :func:`present_first_slots`'s.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["PresentSlots", "count_groups", "present_first_slots", "present_groups",
           "present_slots"]

#: Cost model of :func:`present_groups`, in units of one pair entry's work: a group of ``B_g``
#: airspaces cut to ``P`` slots costs ``B_g·P² + GROUP_PAIRS`` (the observation's and the
#: reward's pair code is ≈ 100 NumPy calls, ≈ 0.3 µs of work per pair entry and a few µs of
#: overhead per call).
GROUP_PAIRS = 1500.0


def count_groups(counts: np.ndarray, cost: Callable[[int, int], float],
                 max_size: int | None = None) -> list[tuple[np.ndarray, int]]:
    """Split samples into groups of similar counts, each computed padded to its largest.

    Args:
        counts: ``[S]`` int, e.g. present aircraft per airspace.
        cost: ``cost(n_samples, n)``, the cost of computing ``n_samples`` samples padded to
            ``n`` together (``n_samples`` is an array: element-wise).
        max_size: if given, groups with ``n_samples·n`` above it are cut into equal parts.

    Returns:
        ``[(samples, n), ...]``: sample indices ``[S_g]`` (ascending) and their largest count
        ``n``; every sample with a count > 0 is in exactly one group, samples with count 0 in
        none.  The split minimises the total ``cost`` over splits of the sorted distinct counts
        into runs (dynamic programming over the ≤ M + 1 distinct counts, ≈ 30 in practice).
    """
    values, inverse, weights = np.unique(counts, return_inverse=True, return_counts=True)
    first = int(values[0] == 0) if values.size else 0    # samples without any count: none
    values = values[first:].tolist()
    cum = np.concatenate([[0], np.cumsum(weights[first:])])   # samples below each count
    u = len(values)
    # best[j]: least cost of the distinct counts values[:j]; back[j]: where its last run
    # starts.  One vectorised pass over the run starts per run end.
    best, back = np.zeros(u + 1), [0] * (u + 1)
    for j in range(1, u + 1):
        c = best[:j] + cost(cum[j] - cum[:j], values[j - 1])
        back[j] = int(c.argmin())
        best[j] = c[back[j]]
    groups = []
    j = u
    while j > 0:
        i = back[j]
        samples = np.flatnonzero((inverse >= i + first) & (inverse < j + first))
        n = values[j - 1]
        parts = 1 if max_size is None else -(-samples.size * n // max_size)
        groups += [(part, n) for part in np.array_split(samples, parts)]
        j = i
    return groups[::-1]


@dataclass(frozen=True)
class PresentSlots:
    """Some airspaces' present slots first, in slot order, cut to their largest count ``P``.

    Attributes:
        airspaces: ``[B_g]`` int, the airspaces of this group (ascending).
        slots: ``[B_g, P]`` int, the slot of each compact entry: row ``g`` lists airspace
            ``airspaces[g]``'s present slots in slot order, then (padding) some empty ones.
        valid: ``[B_g, P]`` bool, the entry holds a present aircraft (False on padding).
    """

    airspaces: np.ndarray
    slots: np.ndarray
    valid: np.ndarray

    @property
    def n(self) -> int:
        """``P``, the compact slot count."""
        return self.slots.shape[1]

    def gather(self, values: np.ndarray) -> np.ndarray:
        """``values [B, M, ...]`` in this group's compact layout ``[B_g, P, ...]`` (padding
        entries hold the values of empty slots: callers mask them with :attr:`valid`)."""
        return values[self.airspaces[:, None], self.slots]

    def gather_pairs(self, values: np.ndarray) -> np.ndarray:
        """Pair ``values [B, M, M, ...]`` in this group's compact layout ``[B_g, P, P, ...]``:
        entry ``[g, i, j]`` is the pair of compact entries ``i`` and ``j`` (padding rows and
        columns hold the values of empty slots)."""
        return values[self.airspaces[:, None, None], self.slots[:, :, None],
                      self.slots[:, None, :]]

    def scatter_into(self, out: np.ndarray, values: np.ndarray) -> None:
        """Write compact ``values [B_g, P, ...]`` into ``out [B, M, ...]``: each present
        aircraft's entry into its slot (other entries of ``out`` are left as they are)."""
        g, k = self.valid.nonzero()
        out[self.airspaces[g], self.slots[g, k]] = values[g, k]

    def pair_valid(self) -> np.ndarray:
        """``[B_g, P, P]`` bool: both entries hold present aircraft and they differ (the
        compact layout of "pair of present aircraft, no self-pair")."""
        v = self.valid
        pair = v[:, :, None] & v[:, None, :]
        diag = np.arange(self.n)
        pair[:, diag, diag] = False
        return pair


def _group_cost(n_airspaces: int, n: int) -> float:
    return n_airspaces * n * n + GROUP_PAIRS


def present_first_slots(present: np.ndarray, n: int | None = None) -> np.ndarray:
    """Every airspace's slots with its present ones first, cut to ``n`` columns.

    Args:
        present: ``[B, M]`` bool.
        n: the compact slot count ``P``; default ``max(1, largest present count)`` (at least
            one column, so that a batch without aircraft still has a layout).

    Returns:
        ``[B, P]`` int: row ``b`` lists ``b``'s present slots in slot order, then its empty
        slots in slot order.
    """
    if n is None:
        n = max(1, int(present.sum(axis=1).max(initial=0)))
    # A stable sort on "absent" keeps slot order among the present (and absent) slots, so
    # stable sorts and ties over the compact layout come out as over the slots.
    return np.argsort(~present, axis=1, kind="stable")[:, :n]


def present_slots(present: np.ndarray, airspaces: np.ndarray | None = None,
                  n: int | None = None) -> PresentSlots:
    """The present-first layout (:func:`present_first_slots`) of ``airspaces`` (``[B_g]`` int,
    default all) of ``present [B, M]`` (bool), cut to ``n`` (default ``max(1, their largest
    present count)``)."""
    if airspaces is None:
        airspaces = np.arange(present.shape[0])
    sub = present[airspaces]
    slots = present_first_slots(sub, n)
    return PresentSlots(airspaces, slots, np.take_along_axis(sub, slots, axis=1))


def present_groups(present: np.ndarray) -> list[PresentSlots]:
    """The present-first layout of ``present [B, M]`` (bool), in groups of airspaces with
    similar present counts (:func:`count_groups` with the cost model ``GROUP_PAIRS``); airspaces
    without aircraft are in no group."""
    return [present_slots(present, airspaces, n)
            for airspaces, n in count_groups(present.sum(axis=1), _group_cost)]
