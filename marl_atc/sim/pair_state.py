"""What the pair module (:mod:`~marl_atc.sim.pairs`) keeps from one step to the next: the
neighbour list and the nearest-C2 norm, with the caches derived from them.  A module of its own
so that the simulator's state (:mod:`~marl_atc.sim.state`), which holds one, and the pair
functions, which take that state, import it without importing each other."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

__all__ = ["Neighbours", "PairState"]


@dataclass
class Neighbours:
    """Candidate pairs of present aircraft, in both orientations (flat indices): every pair
    whose horizontal distance was below ``radius_m`` when its airspace's list was built.  Pairs
    in C1, in C2 or within crash reach are always in it, so the per-step geometry runs on these
    few pairs instead of all ``M²`` slot pairs (with exactly the same arithmetic per pair)."""

    key: tuple          # (M, list radius m, max_steps) it was built for
    max_steps: int
    row: np.ndarray     # b·M + i   (own aircraft)
    col: np.ndarray     # b·M + j   (the other)
    f: np.ndarray       # (b·M + i)·M + j
    upper: np.ndarray   # i < j: one entry per unordered pair
    hd: np.ndarray | None = None   # geometry of the last update, aligned with the entries
    dz: np.ndarray | None = None


@dataclass
class PairState:
    """What this module keeps between steps for ``B`` airspaces of ``M`` slots (the core holds
    one as ``BatchedAirspace.pair_state`` and makes a fresh one when its slots change).

    Attributes:
        dirty: ``[B]`` bool, airspaces whose neighbour list must be rebuilt (reset, spawns).
        near: ``[B, M]`` nearest-C2 norm max(d_h/R_C2, |dz|/H_C2): exact where a neighbour is
            inside C2 (the only place the reward reads it), +inf elsewhere.
        any_c2: whether any pair is inside C2 (else ``near`` is all +inf).
        neighbours: the neighbour list (:func:`neighbours`), None before the first update.
        age: updates since the list's last full rebuild.
        present_pairs: the CPA prediction's pair indices, for one presence mask (a cache).
        cpa: the CPA of the present pairs per lookahead (:func:`cpa_present`; a cache).
        hdist_m, dz_abs_m: ``[B, M, M]`` dense views of the current state, None until asked
            for (``BatchedAirspace.hdist_m``); ``nearest_c2_norm``: ``[B, M]``, the same.
    """

    #: fields derived from the state on demand: not state (a snapshot leaves them out)
    CACHES: ClassVar[tuple[str, ...]] = ("present_pairs", "cpa", "hdist_m", "dz_abs_m",
                                         "nearest_c2_norm")

    dirty: np.ndarray
    near: np.ndarray
    any_c2: bool = False
    neighbours: Neighbours | None = None
    age: int = 0
    present_pairs: tuple | None = None
    cpa: dict | None = None
    hdist_m: np.ndarray | None = None
    dz_abs_m: np.ndarray | None = None
    nearest_c2_norm: np.ndarray | None = None

    @classmethod
    def empty(cls, b: int, m: int) -> PairState:
        """The state of ``b`` empty airspaces of ``m`` slots: no pairs, every list to build."""
        return cls(dirty=np.ones(b, bool), near=np.full((b, m), np.inf),
                   hdist_m=np.full((b, m, m), np.inf), dz_abs_m=np.full((b, m, m), np.inf),
                   nearest_c2_norm=np.full((b, m), np.inf))

    def forget_derived(self) -> None:
        """Drop what was derived from the previous positions (the dense views and the CPA);
        they are recomputed from the current state on first access."""
        self.hdist_m = self.dz_abs_m = self.nearest_c2_norm = self.cpa = None
