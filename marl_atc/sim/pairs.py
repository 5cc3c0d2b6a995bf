"""Pair bookkeeping of the core: the neighbour list and the pairwise geometry at one instant.

:func:`update_pairs` (step 6 of :meth:`~marl_atc.sim.core.BatchedAirspace.step`, and every
reset) evaluates the pair geometry of the current state on a neighbour list (:class:`Neighbours`:
the pairs within C1 or crash reach plus a :data:`NEIGHBOUR_SKIN_M` skin, maintained across
steps by :func:`neighbours`) with the same per-pair arithmetic as the dense formulas, scatters
the ``[B, M, M]`` boolean matrices (``in_c1``, ``in_c2``, ``los_ever``) from it, counts new
conflicts and applies the uncontrollable rule, and (optionally) the CPA prediction.  The dense
``[B, M, M]`` views (:func:`dense_geometry`) and the CPA of the present pairs (:func:`cpa_present`)
are computed only on demand.

The functions take the :class:`~marl_atc.sim.core.BatchedAirspace` and read and write its
arrays in place; its neighbour-list state is ``_nl`` (the list, or None), ``_nl_age`` (updates
since the last full rebuild) and ``_nl_dirty`` (``[B]``: airspaces whose list must be rebuilt).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .compact import present_groups
from .kinematics import cpa_time_and_distance, horizontal_velocity, pair_delta, pairwise_delta
from .layout import XY, XYZ

if TYPE_CHECKING:
    from .core import BatchedAirspace
    from .observation import PresentView

#: Extra horizontal margin of the neighbour list beyond the largest distance a step looks at
#: (C1 or the crash reach).  Aircraft move at most ``speed_max·dt`` per step, so a list stays
#: complete for ``(skin/2)/(speed_max·dt)`` steps (7 at 250 m/s); an airspace's list is also
#: rebuilt when aircraft spawn there or it is reset.
NEIGHBOUR_SKIN_M = 20_000.0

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


# ------------------------------------------------------------------ neighbour list
def neighbours(sim: BatchedAirspace, spawned: np.ndarray | None, gone_any: bool) -> Neighbours:
    """The neighbour list, valid for the current positions: rebuilt in full every
    ``max_steps`` updates (or when slots or the config changed), rebuilt for the airspaces
    that reset, purged of leavers and extended by the pairs of newcomers (``spawned``
    ``[B, M]`` or None; ``gone_any``: somebody left since the last update)."""
    c = sim._c
    key = (sim.n_slots, c.list_radius, c.list_steps)
    nl = sim._nl
    if nl is None or nl.key != key or sim._nl_age >= nl.max_steps:
        _rebuild_neighbours(sim, None, key)
        return sim._nl
    sim._nl_age += 1
    if gone_any:
        pf = sim.present.reshape(-1)
        keep = pf[nl.row] & pf[nl.col]
        nl.row, nl.col, nl.f, nl.upper = nl.row[keep], nl.col[keep], nl.f[keep], \
            nl.upper[keep]
    if np.count_nonzero(sim._nl_dirty):
        need = sim._nl_dirty if spawned is None else sim._nl_dirty | spawned.any(axis=1)
        _rebuild_neighbours(sim, need, key)
    elif spawned is not None:
        _add_newcomers(sim, spawned, key[1])
    return sim._nl


def _add_newcomers(sim: BatchedAirspace, spawned: np.ndarray, radius_m: float) -> None:
    """Append the pairs of newly spawned aircraft (``spawned`` ``[B, M]``) within ``radius_m``
    (their slots have no entries: leavers are purged when they leave, and a freed slot is not
    reused in the same step)."""
    nl = sim._nl
    m = sim.n_slots
    s = spawned.reshape(-1).nonzero()[0]          # b·M + i of each newcomer
    bs = s // m
    pos = sim._fbuf[XY].reshape(2, -1)
    others = sim._fbuf[XY, bs]                    # [2, S, M]: everybody in its airspace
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


def _rebuild_neighbours(sim: BatchedAirspace, need: np.ndarray | None, key: tuple) -> None:
    """Rebuild the list of the airspaces in ``need`` ``[B]`` (all of them, and reset the age,
    when None or all True) from the current positions; clears ``_nl_dirty``."""
    m = sim.n_slots
    radius = key[1]
    old = sim._nl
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
        sim._nl_age = 0
        max_steps = key[2]
    sim._nl = Neighbours(key=key, max_steps=max_steps, row=row, col=col, f=f, upper=upper)
    sim._nl_dirty = np.zeros(sim.n_airspaces, bool)


# ------------------------------------------------------------------ geometry of one instant
def update_pairs(sim: BatchedAirspace, spawned: np.ndarray | None,
                 gone_any: bool = False) -> None:
    """Pairwise geometry at the current instant; new conflicts and the uncontrollable rule.

    Evaluated on the neighbour list (``spawned``, ``gone_any``: see :func:`neighbours`); the
    ``[B, M, M]`` boolean matrices are scattered from it (a pair outside the list is not in
    C1, hence not in C2).  Replaces ``in_c1``, ``any_c1``, ``in_c2``, ``controllable`` and the
    internal nearest-C2 norm, updates ``lock`` and ``los_ever`` in place and drops the dense
    caches of the previous state."""
    air = sim.config.airspace
    c = sim._c
    b, m = sim.n_airspaces, sim.n_slots
    sim._hd_cache = sim._dz_cache = sim._near_cache = sim._cpa_cache = None
    nl = neighbours(sim, spawned, gone_any)
    pos = sim._fbuf[XYZ].reshape(3, -1)
    d = pair_delta(pos, nl.row, nl.col)        # [x, y, z]_j − [x, y, z]_i
    sq = d[:2] * d[:2]                         # rows of the XYZ stack: x, y | z
    hd = np.sqrt(sq[0] + sq[1])
    dz = np.abs(d[2])
    nl.hd, nl.dz = hd, dz
    c1 = hd < c.c1_r
    c1 &= dz < c.c1_h
    in_c1 = np.zeros((b, m, m), bool)
    any_c1 = np.zeros(b * m, bool)
    in_c1.reshape(-1)[nl.f[c1]] = True
    any_c1[nl.row[c1]] = True
    sim.in_c1 = in_c1
    sim.any_c1 = any_c1.reshape(b, m)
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
            _new_conflicts(sim, nl, new)
        in_c2.reshape(-1)[f2] = True
        sim.los_ever.reshape(-1)[f2] = True
    # Internal nearest-C2 norm: exact where a neighbour is inside C2 (the only place the
    # reward reads it), +inf elsewhere.
    sim._near = near.reshape(b, m)
    sim._any_c2 = k2.size > 0
    if not air.uncontrollable_permanent:
        sim.lock &= in_c2
        # every lock now sits on a C2 pair, i.e. on an entry of k2
        locked = nl.row[k2[sim.lock.reshape(-1)[nl.f[k2]]]] if k2.size else ()
    else:
        locked = sim.lock.reshape(-1).nonzero()[0] // m if np.count_nonzero(sim.lock) \
            else ()
    sim.in_c2 = in_c2
    if len(locked):
        lock_any = np.zeros(b * m, bool)
        lock_any[locked] = True
        sim.controllable = sim.present & ~lock_any.reshape(b, m)
    else:
        sim.controllable = sim.present.copy()
    if sim.config.track_predicted_conflicts:
        _predict_conflicts(sim)


def _new_conflicts(sim: BatchedAirspace, nl: Neighbours, new: np.ndarray) -> None:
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


def _predict_conflicts(sim: BatchedAirspace) -> None:
    """State-based CPA (lookahead ``cpa_lookahead_s``) of every pair of present aircraft;
    counts new pairs whose predicted miss falls inside C2 (the IPR denominator).  The pair
    indices are cached per presence mask in ``sim._pp_cache``."""
    air = sim.config.airspace
    b, m = sim.n_airspaces, sim.n_slots
    pairs = sim._pp_cache
    p = sim.present
    if pairs is None or pairs[0].shape != p.shape or not np.array_equal(pairs[0], p):
        f = (p[:, :, None] & p[:, None, :] & triu(m)).reshape(-1).nonzero()[0]
        fi = f // m
        bs = f // (m * m)
        fj = bs * m + (f - fi * m)
        pairs = sim._pp_cache = (p.copy(), f, fi, fj, bs, fj * m + fi % m)
    _, f, fi, fj, bs, fji = pairs
    if f.size == 0:
        return
    vel = np.empty((3,) + p.shape)
    horizontal_velocity(sim.speed_mps, sim.heading_deg, out=vel[:2])
    vel[2] = sim.vz_mps
    vel = vel.reshape(3, -1)
    pos = sim._fbuf[XYZ].reshape(3, -1)
    # [P, 3] C-contiguous, as the dense original's last axis (einsum sums the same way)
    rel_p = np.ascontiguousarray(pair_delta(pos, fi, fj).T)
    rel_v = np.ascontiguousarray(pair_delta(vel, fi, fj).T)
    _, miss = cpa_time_and_distance(rel_p, rel_v, sim.config.cpa_lookahead_s)
    pred = np.hypot(miss[:, 0], miss[:, 1]) < air.c2_radius_m
    pred &= np.abs(miss[:, 2]) < air.c2_half_height_m
    if not np.count_nonzero(pred):
        return
    ever = sim.predicted_ever.reshape(-1)
    new = pred & ~ever[f]
    sim.predicted_pairs += np.bincount(bs[new], minlength=b)
    ever[f[pred]] = True
    ever[fji[pred]] = True


# ------------------------------------------------------------------ dense views, on demand
def dense_hdist(x_m: np.ndarray, y_m: np.ndarray, present: np.ndarray) -> np.ndarray:
    """``[B, M, M]`` horizontal distance of each pair of present aircraft (+inf otherwise and
    on the diagonal) from the positions ``[B, M]`` (the dense formula)."""
    dx = pairwise_delta(x_m)
    dy = pairwise_delta(y_m)
    hd = np.sqrt(dx * dx + dy * dy)
    valid = present[:, :, None] & present[:, None, :]
    diag = np.arange(present.shape[1])
    valid[:, diag, diag] = False
    return np.where(valid, hd, np.inf)


def dense_geometry(x_m: np.ndarray, y_m: np.ndarray, z_m: np.ndarray,
                   present: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(hdist_m, dz_abs_m)`` ``[B, M, M]`` of the positions ``[B, M]``: :func:`dense_hdist`
    and the absolute altitude difference of each slot pair (the dense formulas)."""
    return dense_hdist(x_m, y_m, present), np.abs(pairwise_delta(z_m))


class PresentCPA(NamedTuple):
    """The straight-line CPA of one group of airspaces' present pairs (:func:`cpa_present`):
    ``observation.cpa_blocks`` of the group's :class:`~marl_atc.sim.observation.PresentView`
    (``view.slots``: its present-first layout), each ``[B_g, P, P]``."""

    view: PresentView
    t_cpa_s: np.ndarray
    miss_h_m: np.ndarray
    miss_z_m: np.ndarray
    predicted: np.ndarray


def cpa_present(sim: BatchedAirspace, lookahead_s: float | None = None) -> list[PresentCPA]:
    """The CPA (lookahead ``lookahead_s``, default ``cpa_lookahead_s``) of every pair of
    present aircraft of the current state, one :class:`PresentCPA` per group of airspaces of
    ``compact.present_groups``.

    Each pair's numbers are those of the dense ``[B, M, M]`` blocks (the same element-wise
    operations); empty slots and empty airspaces, whose dense entries every caller masks out,
    are left out.  Computed once per state and lookahead and cached in ``sim._cpa_cache``: the
    predicted-separation potential, the predicted-intrusion cost and the observation's CPA
    features share it; :func:`update_pairs` drops it."""
    if lookahead_s is None:
        lookahead_s = sim.config.cpa_lookahead_s
    if sim._cpa_cache is None:
        sim._cpa_cache = {}
    blocks = sim._cpa_cache.get(lookahead_s)
    if blocks is None:
        from .observation import PresentView, cpa_blocks

        blocks = []
        for group in present_groups(sim.present):
            view = PresentView(sim, group)
            with np.errstate(invalid="ignore", divide="ignore"):   # padding: empty slots
                blocks.append(PresentCPA(view, *cpa_blocks(view, sim.config.airspace,
                                                           lookahead_s)))
        sim._cpa_cache[lookahead_s] = blocks
    return blocks


def present_pair_term(sim: BatchedAirspace, term) -> np.ndarray:
    """``[B, M]``: ``term(t_cpa_s, miss_h_m, miss_z_m, valid) -> [B_g, P]`` of every group of
    :func:`cpa_present` (``valid``: ``PresentSlots.pair_valid``) scattered into its slots, 0
    in empty slots (which have no pair)."""
    out = np.zeros(sim.present.shape)
    for cpa in cpa_present(sim):
        group = cpa.view.slots
        with np.errstate(invalid="ignore", divide="ignore"):   # padding holds stale values
            group.scatter_into(out, term(cpa.t_cpa_s, cpa.miss_h_m, cpa.miss_z_m,
                                         group.pair_valid()))
    return out
