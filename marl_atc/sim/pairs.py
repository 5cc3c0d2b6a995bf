"""Pair bookkeeping of the core: the neighbour list and the pairwise geometry at one instant.

:func:`update_pairs` (step 6 of :meth:`~marl_atc.sim.core.BatchedAirspace.step`, and every
reset) evaluates the pair geometry of the current state on a neighbour list (:class:`Neighbours`:
the pairs within C1 or crash reach plus a :data:`NEIGHBOUR_SKIN_M` skin, maintained across
steps by :func:`neighbours`) with the same per-pair arithmetic as the dense formulas, scatters
the ``[B, M, M]`` boolean matrices (``in_c1``, ``in_c2``, ``los_ever``) from it, counts new
conflicts and applies the uncontrollable rule, and (optionally) the CPA prediction.  The dense
``[B, M, M]`` views (:func:`~marl_atc.sim.kinematics.dense_geometry`) and the CPA of the
present pairs (:func:`cpa_present`) are computed only on demand.

The functions take the :class:`~marl_atc.sim.state.SimState` (its arrays, read and updated in
place; what this module keeps between steps is its ``pair_state``, a :class:`PairState`: the
neighbour list, its age and the airspaces to rebuild, the nearest-C2 norm, the caches of the
dense views and of the CPA), the config and the step's
:class:`~marl_atc.sim.constants.StepConstants`, all passed in by the core that owns them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .compact import present_groups
from .constants import NEIGHBOUR_SKIN_M, StepConstants
from .kinematics import (
    cpa_time_and_distance,
    horizontal_velocity,
    pair_delta,
    pairwise_delta,
)
from .pair_state import Neighbours, PairState

if TYPE_CHECKING:
    from .config import SimConfig
    from .observation import PresentView
    from .state import SimState

__all__ = ["NEIGHBOUR_SKIN_M", "Neighbours", "PairState", "PresentCPA", "cpa_present",
           "neighbours", "offdiag", "present_pair_term", "triu", "update_pairs"]

_OFFDIAG: dict[int, np.ndarray] = {}
_TRIU: dict[int, np.ndarray] = {}


def offdiag(m: int) -> np.ndarray:
    """``[M, M]`` bool, True off the diagonal (cached per ``m``; do not modify)."""
    t = _OFFDIAG.get(m)
    if t is None:
        t = _OFFDIAG[m] = ~np.eye(m, dtype=bool)
    return t


def triu(m: int) -> np.ndarray:
    """``[M, M]`` bool, True strictly above the diagonal (cached per ``m``; do not modify)."""
    t = _TRIU.get(m)
    if t is None:
        t = _TRIU[m] = np.triu(np.ones((m, m), bool), k=1)
    return t


# ------------------------------------------------------------------ neighbour list
def neighbours(sim: SimState, state: PairState, c: StepConstants,
               spawned: np.ndarray | None, gone_any: bool) -> Neighbours:
    """The neighbour list of ``state``, made valid for the current positions: rebuilt in full
    every ``max_steps`` updates (or when slots or the config ``c`` changed), rebuilt for the
    airspaces that reset, purged of leavers and extended by the pairs of newcomers
    (``spawned`` ``[B, M]`` or None; ``gone_any``: somebody left since the last update)."""
    key = (sim.n_slots, c.list_radius, c.list_steps)
    nl = state.neighbours
    if nl is None or nl.key != key or state.age >= nl.max_steps:
        _rebuild_neighbours(sim, state, None, key)
        return state.neighbours
    state.age += 1
    if gone_any:
        pf = sim.present.reshape(-1)
        keep = pf[nl.row] & pf[nl.col]
        nl.row, nl.col, nl.f, nl.upper = nl.row[keep], nl.col[keep], nl.f[keep], \
            nl.upper[keep]
    if np.count_nonzero(state.dirty):
        need = state.dirty if spawned is None else state.dirty | spawned.any(axis=1)
        _rebuild_neighbours(sim, state, need, key)
    elif spawned is not None:
        _add_newcomers(sim, nl, spawned, key[1])
    return state.neighbours


def _add_newcomers(sim: SimState, nl: Neighbours, spawned: np.ndarray,
                   radius_m: float) -> None:
    """Append the pairs of newly spawned aircraft (``spawned`` ``[B, M]``) within ``radius_m``
    (their slots have no entries: leavers are purged when they leave, and a freed slot is not
    reused in the same step)."""
    m = sim.n_slots
    s = spawned.reshape(-1).nonzero()[0]          # b·M + i of each newcomer
    bs = s // m
    xy = sim.positions_m[:2]
    pos = xy.reshape(2, -1)
    others = xy[:, bs]                            # [2, S, M]: everybody in its airspace
    dx = others[0] - pos[0, s, None]
    dy = others[1] - pos[1, s, None]
    close = (dx * dx + dy * dy < radius_m * radius_m) & sim.present[bs]
    close[np.arange(s.size), s - bs * m] = False
    k, j = close.nonzero()
    own = s[k]
    other = bs[k] * m + j
    # newcomer → other always; other → newcomer only if the other is no newcomer itself
    back = ~spawned.reshape(-1)[other]
    i = own - bs[k] * m
    nl.row = np.concatenate([nl.row, own, other[back]])
    nl.col = np.concatenate([nl.col, other, own[back]])
    nl.f = np.concatenate([nl.f, own * m + j, (other * m + i)[back]])
    nl.upper = np.concatenate([nl.upper, i < j, (j < i)[back]])


def _rebuild_neighbours(sim: SimState, state: PairState, need: np.ndarray | None,
                        key: tuple) -> None:
    """Rebuild the list of the airspaces in ``need`` ``[B]`` (all of them, and reset the age,
    when None or all True) from the current positions; clears ``state.dirty``."""
    m = sim.n_slots
    radius = key[1]
    old = state.neighbours
    if need is None or need.all():
        bs = None
        x, y, p = sim.x_m, sim.y_m, sim.present
    else:
        bs = need.nonzero()[0]
        x, y, p = sim.x_m[bs], sim.y_m[bs], sim.present[bs]
    dx = pairwise_delta(x)
    dy = pairwise_delta(y)
    close = (dx * dx + dy * dy < radius * radius) & (p[:, :, None] & p[:, None, :]) \
        & offdiag(m)
    f = close.reshape(-1).nonzero()[0]
    i = (f // m) % m
    j = f % m
    if bs is None:
        row = f // m
        col = row - i + j
    else:
        bm = bs[f // (m * m)] * m
        row, col = bm + i, bm + j
        f = row * m + j
    upper = i < j
    if bs is not None:
        keep = ~need[old.row // m]
        row = np.concatenate([old.row[keep], row])
        col = np.concatenate([old.col[keep], col])
        f = np.concatenate([old.f[keep], f])
        upper = np.concatenate([old.upper[keep], upper])
        max_steps = old.max_steps
    else:
        state.age = 0
        max_steps = key[2]
    state.neighbours = Neighbours(key=key, max_steps=max_steps, row=row, col=col, f=f,
                                  upper=upper)
    state.dirty = np.zeros(sim.n_airspaces, bool)


# ------------------------------------------------------------------ geometry of one instant
def update_pairs(sim: SimState, config: SimConfig, c: StepConstants,
                 spawned: np.ndarray | None, gone_any: bool = False) -> SimState:
    """Pairwise geometry at the current instant; new conflicts and the uncontrollable rule.

    Evaluated on the neighbour list of ``state`` (``spawned``, ``gone_any``: see
    :func:`neighbours`; ``c``: the step's constants); the ``[B, M, M]`` boolean matrices are
    scattered from it (a pair outside the list is not in C1, hence not in C2).  Replaces
    ``sim.in_c1``, ``any_c1``, ``in_c2``, ``controllable`` and ``state.near`` /
    ``state.any_c2``, updates ``lock``, ``los_ever`` and the conflict counters in place and
    drops what ``state`` (``sim.pair_state``) derived from the previous positions.  Returns
    ``sim``."""
    state = sim.pair_state
    state.forget_derived()
    nl = neighbours(sim, state, c, spawned, gone_any)
    hd, dz = _list_geometry(sim, nl)
    _scatter_c1(sim, nl, c, hd, dz)
    in_c2, k2 = _scatter_c2(sim, config, nl, c, hd, dz)
    locked = _locked_rows(sim, config, nl, in_c2, k2)
    sim.in_c2 = in_c2
    _set_controllable(sim, locked)
    if config.track_predicted_conflicts:
        _predict_conflicts(sim, state, config)
    return sim


def _list_geometry(sim: SimState, nl: Neighbours) -> tuple[np.ndarray, np.ndarray]:
    """``(hd, dz)`` ``[E]``: horizontal distance and absolute altitude difference (m) of each
    entry of the neighbour list ``nl``, also kept on ``nl`` (the crash check of the next step
    reads them there instead of recomputing)."""
    pos = sim.positions_m.reshape(3, -1)
    d = pair_delta(pos, nl.row, nl.col)        # [x, y, z]_j − [x, y, z]_i
    sq = d[:2] * d[:2]                         # rows of the XYZ stack: x, y | z
    hd = np.sqrt(sq[0] + sq[1])
    dz = np.abs(d[2])
    nl.hd, nl.dz = hd, dz
    return hd, dz


def _scatter_c1(sim: SimState, nl: Neighbours, c: StepConstants, hd: np.ndarray,
                dz: np.ndarray) -> None:
    """Replace ``sim.in_c1`` ``[B, M, M]`` and ``sim.any_c1`` ``[B, M]`` from the list
    entries' geometry ``hd, dz`` ``[E]`` (every C1 pair is on the list, so the rest is
    False)."""
    b, m = sim.n_airspaces, sim.n_slots
    c1 = hd < c.c1_r
    c1 &= dz < c.c1_h
    in_c1 = np.zeros((b, m, m), bool)
    any_c1 = np.zeros(b * m, bool)
    in_c1.reshape(-1)[nl.f[c1]] = True
    any_c1[nl.row[c1]] = True
    sim.in_c1 = in_c1
    sim.any_c1 = any_c1.reshape(b, m)


def _scatter_c2(sim: SimState, config: SimConfig, nl: Neighbours, c: StepConstants,
                hd: np.ndarray, dz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The C2 pairs of the list entries' geometry ``hd, dz`` ``[E]``: returns the new
    ``in_c2`` ``[B, M, M]`` (not yet stored: ``sim.in_c2`` still holds the previous step's,
    which tells the new conflicts apart) and the C2 entries ``k2`` ``[K]``.  Counts the new
    conflicts, marks ``los_ever`` and sets ``state.near`` / ``state.any_c2``."""
    air = config.airspace
    state = sim.pair_state
    b, m = sim.n_airspaces, sim.n_slots
    # norm = max(d/R, |dz|/H) < 1  ⇔  d < R and |dz| < H  (exact for a correctly rounded /)
    c2 = hd < c.c2_r
    c2 &= dz < c.c2_h
    k2 = c2.nonzero()[0]
    in_c2 = np.zeros((b, m, m), bool)
    near = c.inf_bm.copy()
    if k2.size:
        f2 = nl.f[k2]
        np.minimum.at(near, nl.row[k2], np.maximum(hd[k2] / air.c2_radius_m,
                                                   dz[k2] / air.c2_half_height_m))
        new = k2[~sim.in_c2.reshape(-1)[f2] & nl.upper[k2]]
        if new.size:
            # before los_ever is marked: it tells a pair's first loss of separation ever
            # (los_pairs) from a repeated one
            _new_conflicts(sim, nl, new)
        in_c2.reshape(-1)[f2] = True
        sim.los_ever.reshape(-1)[f2] = True
    # Internal nearest-C2 norm: exact where a neighbour is inside C2 (the only place the
    # reward reads it), +inf elsewhere.
    state.near = near.reshape(b, m)
    state.any_c2 = k2.size > 0
    return in_c2, k2


def _locked_rows(sim: SimState, config: SimConfig, nl: Neighbours, in_c2: np.ndarray,
                 k2: np.ndarray):
    """Flat slot indices (``b·M + i``, with repeats; ``()`` when none) of the aircraft that
    the uncontrollable rule locks now.  Unless locks are permanent, ``sim.lock`` ``[B, M, M]``
    is first released on the pairs that left C2 (``in_c2``, the new C2 matrix)."""
    m = sim.n_slots
    if not config.airspace.uncontrollable_permanent:
        sim.lock &= in_c2
        # every lock now sits on a C2 pair, i.e. on an entry of k2: look only at those
        return nl.row[k2[sim.lock.reshape(-1)[nl.f[k2]]]] if k2.size else ()
    return sim.lock.reshape(-1).nonzero()[0] // m if np.count_nonzero(sim.lock) else ()


def _set_controllable(sim: SimState, locked) -> None:
    """Replace ``sim.controllable`` ``[B, M]``: present and not among the flat slot indices
    ``locked`` (of :func:`_locked_rows`)."""
    b, m = sim.n_airspaces, sim.n_slots
    if len(locked):
        lock_any = np.zeros(b * m, bool)
        lock_any[locked] = True
        sim.controllable = sim.present & ~lock_any.reshape(b, m)
    else:
        sim.controllable = sim.present.copy()


def _new_conflicts(sim: SimState, nl: Neighbours, new: np.ndarray) -> None:
    """Count new C2 entries (``new``: list entries with i < j) and make one member of each
    new pair uncontrollable."""
    m = sim.n_slots
    new = new[np.argsort(nl.f[new], kind="stable")]     # (b, i, j) order, as np.nonzero
    fi, fj = nl.row[new], nl.col[new]
    bs = fi // m
    is_, js = fi - bs * m, fj - bs * m
    n_conf = sim.n_conflicts.reshape(-1)
    np.add.at(n_conf, fi, 1)
    np.add.at(n_conf, fj, 1)
    ever = sim.ever_in_c2.reshape(-1)
    ever[fi] = True
    ever[fj] = True
    pid = sim.pair_id.reshape(-1)
    same = pid[fi] == pid[fj]
    if same.any():
        partner = sim.ever_in_partner_c2.reshape(-1)
        partner[fi[same]] = True
        partner[fj[same]] = True
    first = ~sim.los_ever.reshape(-1)[nl.f[new]]
    np.add.at(sim.los_pairs, bs[first], 1)
    np.add.at(sim.los_events, bs, 1)
    # The seeded choice of who loses control comes from each airspace's own generator,
    # airspaces in order, pairs in (i, j) order.
    cuts = np.flatnonzero(bs[1:] != bs[:-1]) + 1
    for lo, hi in zip([0, *cuts], [*cuts, bs.size], strict=True):
        bb = int(bs[lo])
        pick_first = sim.rngs[bb].random(hi - lo) < 0.5
        own = np.where(pick_first, is_[lo:hi], js[lo:hi])
        other = np.where(pick_first, js[lo:hi], is_[lo:hi])
        sim.lock[bb, own, other] = True


def _predict_conflicts(sim: SimState, state: PairState, config: SimConfig) -> None:
    """State-based CPA (lookahead ``cpa_lookahead_s``) of every pair of present aircraft;
    counts new pairs whose predicted miss falls inside C2 (the IPR denominator).  The pair
    indices are cached per presence mask in ``state.present_pairs``."""
    air = config.airspace
    b, m = sim.n_airspaces, sim.n_slots
    pairs = state.present_pairs
    p = sim.present
    if pairs is None or pairs[0].shape != p.shape or not np.array_equal(pairs[0], p):
        f = (p[:, :, None] & p[:, None, :] & triu(m)).reshape(-1).nonzero()[0]
        fi = f // m
        bs = f // (m * m)
        fj = bs * m + (f - fi * m)
        pairs = state.present_pairs = (p.copy(), f, fi, fj, bs, fj * m + fi % m)
    _, f, fi, fj, bs, fji = pairs
    if f.size == 0:
        return
    vel = np.empty((3,) + p.shape)
    horizontal_velocity(sim.speed_mps, sim.heading_deg, out=vel[:2])
    vel[2] = sim.vz_mps
    vel = vel.reshape(3, -1)
    pos = sim.positions_m.reshape(3, -1)
    # [P, 3] C-contiguous, as the dense original's last axis (einsum sums the same way)
    rel_p = np.ascontiguousarray(pair_delta(pos, fi, fj).T)
    rel_v = np.ascontiguousarray(pair_delta(vel, fi, fj).T)
    _, miss = cpa_time_and_distance(rel_p, rel_v, config.cpa_lookahead_s)
    pred = np.hypot(miss[:, 0], miss[:, 1]) < air.c2_radius_m
    pred &= np.abs(miss[:, 2]) < air.c2_half_height_m
    if not np.count_nonzero(pred):
        return
    ever = sim.predicted_ever.reshape(-1)
    new = pred & ~ever[f]
    sim.predicted_pairs += np.bincount(bs[new], minlength=b)
    ever[f[pred]] = True
    ever[fji[pred]] = True


# ------------------------------------------------------------------ present-pair CPA, on demand
class PresentCPA(NamedTuple):
    """The straight-line CPA of one group of airspaces' present pairs (:func:`cpa_present`):
    ``observation.cpa_blocks`` of the group's :class:`~marl_atc.sim.observation.PresentView`
    (``view.slots``: its present-first layout), each ``[B_g, P, P]``."""

    view: PresentView
    t_cpa_s: np.ndarray
    miss_h_m: np.ndarray
    miss_z_m: np.ndarray
    predicted: np.ndarray


def cpa_present(sim: SimState, config: SimConfig,
                lookahead_s: float | None = None) -> list[PresentCPA]:
    """The CPA (lookahead ``lookahead_s``, default ``cpa_lookahead_s``) of every pair of
    present aircraft of the current state, one :class:`PresentCPA` per group of airspaces of
    ``compact.present_groups``.

    Each pair's numbers are those of the dense ``[B, M, M]`` blocks (the same element-wise
    operations); empty slots and empty airspaces, whose dense entries every caller masks out,
    are left out.  Computed once per state and lookahead and cached in ``state.cpa``: the
    predicted-separation potential, the predicted-intrusion cost and the observation's CPA
    features share it; :func:`update_pairs` drops it."""
    state = sim.pair_state
    if lookahead_s is None:
        lookahead_s = config.cpa_lookahead_s
    if state.cpa is None:
        state.cpa = {}
    blocks = state.cpa.get(lookahead_s)
    if blocks is None:
        from .observation import PresentView, cpa_blocks

        blocks = []
        for group in present_groups(sim.present):
            view = PresentView(sim, group)
            with np.errstate(invalid="ignore", divide="ignore"):   # padding: empty slots
                blocks.append(PresentCPA(view, *cpa_blocks(view, config.airspace,
                                                           lookahead_s)))
        state.cpa[lookahead_s] = blocks
    return blocks


def present_pair_term(sim: SimState, config: SimConfig, term) -> np.ndarray:
    """``[B, M]``: ``term(t_cpa_s, miss_h_m, miss_z_m, valid) -> [B_g, P]`` of every group of
    :func:`cpa_present` (``valid``: ``PresentSlots.pair_valid``) scattered into its slots, 0
    in empty slots (which have no pair)."""
    out = np.zeros(sim.present.shape)
    for cpa in cpa_present(sim, config):
        group = cpa.view.slots
        with np.errstate(invalid="ignore", divide="ignore"):   # padding holds stale values
            group.scatter_into(out, term(cpa.t_cpa_s, cpa.miss_h_m, cpa.miss_z_m,
                                         group.pair_valid()))
    return out
