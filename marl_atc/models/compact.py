"""Run a per-slot graph network on the present aircraft only.

The environments pad every airspace to a fixed number of slots ``M`` (training traffic: 20 slots
for at most 10 aircraft; a Poisson day: 64 slots for ~16 aircraft on average; ``poisson_mixed``
training traffic: 128 slots for 0–55 aircraft), and a dense graph layer costs ``O(M)`` in its
projections and ``O(M²)`` in its attention.  :func:`compacted` moves the present aircraft of
every sample to the front (stable order, so slot order is kept), cuts the slot axis to the
largest present count ``n`` of the samples it runs together, runs the network on
``[S, n, ...]`` and scatters the outputs back to their slots (absent slots get exactly 0).

Samples whose present counts differ widely (Poisson traffic of mixed density, an episode's
first steps beside its busy hour) are run in groups of similar counts (:func:`slot_groups`),
each padded to its own largest count, instead of all padded to the batch's largest: a batch
of 2048 airspace-steps with 0–28 aircraft (mean 7) is otherwise ~75 % padding.  Samples without
any aircraft are not run at all (their outputs are 0).

This is exact, not an approximation: the networks here are per sample, permutation equivariant
and ignore absent slots, so dropping absent slots, reordering the present ones and running
samples in separate groups changes nothing but float rounding.  ``n`` depends on the data, so
this cannot run under ``torch.vmap``; callers fall back to the padded layout there.

This module is the torch home of the present-first layout (:mod:`marl_atc.sim.compact` is the
numpy one): :func:`present_first` is the slot order of
:func:`marl_atc.sim.compact.present_first_slots` computed where the mask lives (a GPU batch
is not copied to the host for it), and :class:`SlotRows` gathers tensors into that layout.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from marl_atc.sim.compact import count_groups

__all__ = ["SlotRows", "compacted", "present_first", "slot_groups"]

#: Cost model of :func:`slot_groups`, in units of one padded slot's work: a forward on ``S``
#: samples padded to ``n`` slots costs ``S·n·(1 + n/PAIR_SLOTS) + CALL_SLOTS``.  Measured on the
#: GAT net (CPU, one thread): a call's fixed cost (≈ 60 small ops) is that of ≈ 100 slots, and
#: the attention's per-pair work adds little below n ≈ 100.
CALL_SLOTS = 96.0
PAIR_SLOTS = 128.0
#: Padded slots per forward call at most: larger calls (a whole ``[2048, 30]`` batch) run out of
#: cache and cost more per slot than a few calls of this size.
MAX_CALL_SLOTS = 8192


def present_first(mask: Tensor, n: int | None = None) -> tuple[Tensor, int]:
    """Slot indices with the present slots first, and the compact slot count.

    Args:
        mask: ``[S, M]`` bool presence.
        n: the compact slot count; default ``max(1, max_s count_s)``.

    Returns:
        ``(idx, n)``: ``idx [S, n]`` long, row ``s`` lists ``s``'s present slots in slot order,
        then absent ones: :func:`marl_atc.sim.compact.present_first_slots` of the same mask.
    """
    if n is None:
        n = max(1, int(mask.sum(dim=-1).max())) if mask.numel() else 1
    # A stable sort on "absent" keeps slot order among the present (and the absent) slots: the
    # same order as the numpy home's stable argsort, so both layouts agree entry for entry.
    idx = torch.sort((~mask).to(torch.uint8), dim=-1, stable=True).indices[:, :n]
    return idx, n


@dataclass(frozen=True)
class SlotRows:
    """Some samples' present-first layout as rows of their flattened ``[S·M, ...]`` slots.

    Every gather is one ``index_select`` of the ``n`` needed slot rows per sample (and of each
    ``[M, M]`` pair block only those rows' ``n`` columns), so that none of the ``M`` slots'
    data beyond them is copied (M = 128 on Poisson training traffic).

    Attributes:
        slots: ``[S_g, n]`` long, the slot of each compact entry (:func:`present_first`).
        rows: ``[S_g·n]`` long, the flat row ``sample·M + slot`` of each compact entry.
    """

    slots: Tensor
    rows: Tensor

    @classmethod
    def of(cls, slots: Tensor, n_slots: int, samples: Tensor | None = None) -> SlotRows:
        """The layout of ``slots [S_g, n]`` (long) of the ``samples [S_g]`` (long; default all,
        ``S_g = S``) of a batch with ``n_slots`` (``M``) slots per sample."""
        base = torch.arange(slots.shape[0], device=slots.device) if samples is None else samples
        return cls(slots, (base.unsqueeze(-1) * n_slots + slots).reshape(-1))

    def gather(self, values: Tensor) -> Tensor:
        """Per-slot ``values [S, M, ...]`` in the compact layout ``[S_g, n, ...]``."""
        s, m, *rest = values.shape
        return values.reshape(s * m, *rest).index_select(0, self.rows).view(*self.slots.shape,
                                                                            *rest)

    def gather_pairs(self, values: Tensor) -> Tensor:
        """Pair ``values [S, M, M, ...]`` in the compact layout ``[S_g, n, n, ...]``: entry
        ``[g, i, j]`` is the pair of compact entries ``i`` and ``j``."""
        s, m, _, *rest = values.shape
        s_g, n = self.slots.shape
        by_row = values.reshape(s * m, m, *rest).index_select(0, self.rows).view(s_g, n, m, *rest)
        cols = self.slots.view(s_g, 1, n, *[1] * len(rest)).expand(s_g, n, n, *rest)
        return by_row.gather(2, cols)


def _call_cost(n_samples: int, n_slots: int) -> float:
    return n_samples * n_slots * (1.0 + n_slots / PAIR_SLOTS) + CALL_SLOTS


def slot_groups(counts: np.ndarray) -> list[tuple[np.ndarray, int]]:
    """Split samples into groups of similar present counts, each run padded to its largest.

    Args:
        counts: ``[S]`` int, present aircraft per sample.

    Returns:
        ``[(samples, n), ...]``: sample indices ``[S_g]`` (ascending) and their largest count
        ``n``; every sample with a count > 0 is in exactly one group, samples with count 0 in
        none.  The grouping minimises the cost model (``CALL_SLOTS``, ``PAIR_SLOTS``) with
        :func:`marl_atc.sim.compact.count_groups`, groups larger than ``MAX_CALL_SLOTS``
        padded slots cut into equal parts.
    """
    return count_groups(counts, _call_cost, MAX_CALL_SLOTS)


def _run_group(forward, obs: Tensor, mask: Tensor, adjs: tuple[Tensor, ...],
               samples: Tensor | None, n: int) -> tuple[Tensor, Tensor]:
    """``forward`` on the ``samples`` (all when None) of ``obs [S, M, F]`` ..., compacted to
    ``n`` slots; returns the flat row indices ``[S_g·n]`` into ``S·M`` and the outputs
    ``[S_g·n, out]`` for them (0 on padding rows)."""
    idx, _ = present_first(mask if samples is None else mask.index_select(0, samples), n)
    layout = SlotRows.of(idx, obs.shape[1], samples)
    out_c = forward(layout.gather(obs), layout.gather(mask),
                    tuple(layout.gather_pairs(a) for a in adjs))                # [S_g, n, out]
    return layout.rows, out_c.reshape(idx.numel(), -1)


def compacted(forward: Callable[[Tensor, Tensor, tuple[Tensor, ...]], Tensor],
              observation: Tensor, mask: Tensor, adjs: tuple[Tensor, ...],
              out_dim: int) -> Tensor:
    """``forward(observation, mask, adjs)`` evaluated on the present slots only, in groups of
    samples with similar present counts (:func:`slot_groups`).

    Args:
        forward: a per-slot network ``(obs [S, n, F], mask [S, n], adjs) -> [S, n, out_dim]``
            whose absent-slot outputs are 0, each sample computed on its own.
        observation: ``[..., M, F]``.
        mask: ``[..., M]`` bool.
        adjs: adjacencies ``[..., M, M]``.
        out_dim: width of ``forward``'s output.

    Returns:
        ``[..., M, out_dim]``, equal to ``forward`` on the padded input up to float rounding.
    """
    lead, m, f = observation.shape[:-2], observation.shape[-2], observation.shape[-1]
    if m <= 1 or observation.numel() == 0:
        return forward(observation, mask, adjs)
    obs = observation.reshape(-1, m, f)
    flat_mask = mask.reshape(-1, m)
    flat_adjs = tuple(a.reshape(-1, m, m) for a in adjs)
    s = obs.shape[0]
    groups = slot_groups(flat_mask.sum(dim=-1).cpu().numpy())
    if len(groups) <= 1 and (not groups or groups[0][0].size == s):
        # One group of every sample (or nobody present: one padded slot, so that a loss on it
        # still has a graph): the plain present-first layout.
        n = groups[0][1] if groups else 1
        if n == m:
            return forward(observation, mask, adjs)
        calls = [_run_group(forward, obs, flat_mask, flat_adjs, None, n)]
    else:
        calls = [_run_group(forward, obs, flat_mask, flat_adjs,
                            torch.from_numpy(samples).to(obs.device), n)
                 for samples, n in groups]
    rows = torch.cat([r for r, _ in calls]) if len(calls) > 1 else calls[0][0]
    values = torch.cat([v for _, v in calls]) if len(calls) > 1 else calls[0][1]
    # Each flat row b·M + slot appears at most once (a sample is in one group, its slots
    # distinct); rows never written are absent slots and stay 0.
    out = values.new_zeros(s * m, out_dim).index_copy(0, rows, values)
    return out.view(*lead, m, out_dim)
