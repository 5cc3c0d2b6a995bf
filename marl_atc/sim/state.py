"""The named state the core's parts work on, without importing the core.

:mod:`~marl_atc.sim.pairs` and :mod:`~marl_atc.sim.crashes` are steps of
:meth:`~marl_atc.sim.core.BatchedAirspace.step`; they take the airspace as an
:class:`AirspaceState` (the public arrays they read and update, a structural type that
:class:`~marl_atc.sim.core.BatchedAirspace` satisfies) plus the state they own, passed in
explicitly (:class:`~marl_atc.sim.pairs.PairState`), so none of them reaches into the core's
private attributes and the core is the only module that imports the others.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .config import SimConfig


class AirspaceState(Protocol):
    """The public state of ``B`` batched airspaces with ``M`` slots each (shapes ``[B, M]``
    per slot, ``[B, M, M]`` per ordered pair ``[b, i, j]`` = aircraft i with respect to j).

    Positions and motion are read; the pair bookkeeping of :func:`~.pairs.update_pairs`
    replaces ``in_c1``, ``any_c1``, ``in_c2`` and ``controllable`` and updates the counters
    and the pair flags (``lock``, ``los_ever``, ``predicted_ever``, ...) in place.
    """

    config: SimConfig
    n_airspaces: int
    n_slots: int
    rngs: list[np.random.Generator]     # one per airspace (who loses control in a new LoS)
    present: np.ndarray                 # [B, M] bool
    x_m: np.ndarray                     # [B, M], as the rows of positions_m
    y_m: np.ndarray
    z_m: np.ndarray
    heading_deg: np.ndarray             # [B, M]
    speed_mps: np.ndarray
    vz_mps: np.ndarray
    agent_id: np.ndarray                # [B, M] int64
    pair_id: np.ndarray
    n_conflicts: np.ndarray             # [B, M] int64, updated in place
    ever_in_c2: np.ndarray              # [B, M] bool, updated in place
    ever_in_partner_c2: np.ndarray
    controllable: np.ndarray            # [B, M] bool, replaced by update_pairs
    any_c1: np.ndarray
    in_c1: np.ndarray                   # [B, M, M] bool, replaced by update_pairs
    in_c2: np.ndarray
    lock: np.ndarray                    # [B, M, M] bool, updated in place
    los_ever: np.ndarray
    predicted_ever: np.ndarray
    los_pairs: np.ndarray               # [B] int64 counters, updated in place
    los_events: np.ndarray
    predicted_pairs: np.ndarray

    @property
    def positions_m(self) -> np.ndarray:
        """``[3, B, M]`` the stacked ``x_m, y_m, z_m`` (views of the same memory)."""

    @property
    def hdist_m(self) -> np.ndarray:
        """``[B, M, M]`` dense horizontal distances (+inf off present pairs)."""

    @property
    def dz_abs_m(self) -> np.ndarray:
        """``[B, M, M]`` dense absolute altitude differences."""
