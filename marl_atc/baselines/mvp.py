"""The Modified Voltage Potential (MVP) resolver of BlueSky, mapped onto the 7 discrete actions.

model.md §9.  Every decision step, for every ordered pair (own i, intruder j) of present aircraft:

**Detection** (BlueSky's state-based detector, vectorised over ``[B, M, M]``): straight-line
extrapolation of the current velocities; the horizontal intrusion interval
``[t_in_h, t_out_h]`` (miss distance below ``R_C2``) is intersected with the vertical one
(|Δz| below ``H_C2``); a conflict exists when the intersection is non-empty, ends after now and
starts within the lookahead (``MVPConfig.lookahead_s``, default ``CPA_LOOKAHEAD_S``, 300 s).
Pairs already in loss of separation are conflicts too.  ``t_LOS`` = start of the intersection.

**Resolution** (BlueSky ``MVP.MVP``), with d = p_j − p_i, v_r = v_j − v_i, horizontal
t_cpa = −(d·v_r)/|v_r|², miss vector d_c = d + v_r·t_cpa of horizontal norm m,
R' = 1.05·R_C2, H' = 1.05·H_C2:

* head-on (m ≤ 10 m): m := 10 m and d_c := 10 m · (d_y, −d_x)/|d| (BlueSky's perpendicular);
* horizontal Δv_h = (R'/E − m)·d̂_c/|t_cpa| with E = cos(asin(R'/|d|) − asin(m/|d|)) when
  |d| > R' and m < |d|, else (R' − m)·d̂_c/|t_cpa|;
* vertical Δv_z = (i_V/t_V)·dir: with a vertical relative speed vz_r ≠ 0, i_V = H',
  t_V = |Δz/vz_r| (if that exceeds the lookahead: t_V = t_LOS, i_V = H'), dir = −sign(vz_r);
  with vz_r = 0, i_V = H' − |Δz|, t_V = t_LOS.
* own velocity change: −(Δv_h, ½·Δv_z), summed over all its conflicts (the full horizontal
  correction, half the vertical, as BlueSky's cooperative default without priority rules).

*Choices* (documented deviations/completions): |t_cpa| and t_V are floored at one decision step
(5 s), so a pair already at or past CPA inside C2 does not divide by ~0.  With vz_r = 0 BlueSky
sets dir = +1 for *both* aircraft (both descend, which never separates them); here
dir = sign(Δz), so each moves away from the other, and for Δz = 0 the lower slot index descends
and the other climbs.  In our dynamics every climb finishes inside its 5 s step, so vz_r is
(almost) always 0 at decision instants and this branch is the common one.

**Mapping to an action**: each of the 7 actions is given the velocity change it produces over
one step — climb/descend ±100 m per 5 s = ±20 m/s vertical; speed ±5 m/s along track; turn ±5°
= v_h·(u(h±5°) − u(h)); no action = 0 — and the aircraft takes the action whose velocity change
is nearest (Euclidean, m/s) to its MVP Δv.  Actions that the envelope would clamp to nothing
(climb at the ceiling ...) are excluded.  The resolver re-runs every step, so consecutive steps
accumulate the manoeuvre until the predicted miss reaches R'.

**Resume**: a conflict pair stays "in resolution" until it is past CPA (horizontal
d·v_r > 0) and out of C2.  An aircraft with a current conflict takes its MVP action; one whose
pairs are all resolved but not yet past CPA holds its commands (action 0); otherwise it flies
the nominal controller (:mod:`marl_atc.baselines.simple`) toward its desired state.
Uncontrollable aircraft get 0.  Nothing loops over aircraft or pairs in Python.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from marl_atc.sim.config import CPA_LOOKAHEAD_S
from marl_atc.sim.core import BatchedAirspace
from marl_atc.sim.dynamics import N_ACTIONS
from marl_atc.sim.kinematics import (
    circle_exit_time_s,
    extrapolate,
    horizontal_speed,
    horizontal_tcpa,
    pair_delta,
    velocity_3d,
)
from marl_atc.sim.observation import SurveillanceNoise, SurveillancePicture, draw_surveillance

from .base import RngLike, obs_noise_rngs
from .simple import sim_nominal_actions

__all__ = ["MVP_MODES", "MVPConfig", "MVPPolicy", "conflict_matrix", "detect_conflicts",
           "mvp_velocity_change", "nearest_action", "seen_pairs"]

MVP_MODES = ("both", "horizontal", "vertical")
#: How a level pair (Δz = 0, no vertical relative speed) picks who climbs: ``"slot"`` (the lower
#: slot index descends, module docstring) or ``"position"`` (the western aircraft descends; on
#: equal x the southern one; only an exact tie of both falls back to the slot).  Slot indices
#: are invisible to a permutation-equivariant policy, positions are not: the memoryless
#: teachers (:mod:`.mvp_hold`) use ``"position"``.
TIE_BREAKS = ("slot", "position")
_BIG = 1e9
#: |v_r|² (m²/s²) at or below which a pair counts as keeping its horizontal distance (t_cpa = 0).
_MIN_REL_SPEED_SQ = 1e-9


@dataclass
class MVPConfig:
    """MVP settings (docs/model.md §9)."""

    lookahead_s: float = CPA_LOOKAHEAD_S
    # R' = margin·R_C2, H' = margin·H_C2 (BlueSky resofach / resofacv).
    margin: float = 1.05
    # "both" (model.md: horizontal + half vertical), or BlueSky's horizontal-only / vertical-only.
    mode: str = "both"
    headon_miss_m: float = 10.0
    # Who climbs in a level pair (TIE_BREAKS).
    tie_break: str = "slot"
    # Detection's vertical buffer (m): a conflict needs |Δz| < H_C2 + this at the predicted
    # loss of separation (0: the C2 box itself, BlueSky's).  On the 100 m altitude grid a pair
    # exactly H_C2 apart is no conflict yet is one altitude step from a loss of separation.
    detect_buffer_z_m: float = 0.0
    # Resolve only conflicts that begin while both aircraft are still inside the sector (each
    # flying straight on); off in the MVP of the paper's comparison.  A loss of separation
    # counts only between aircraft in the airspace, so resolving a conflict predicted to start
    # after one of the pair has left avoids nothing and makes it leave off its desired state.
    inside_only: bool = False

    def validate(self) -> None:
        if self.mode not in MVP_MODES:
            raise ValueError(f"mvp.mode must be one of {MVP_MODES}, got {self.mode!r}")
        if self.tie_break not in TIE_BREAKS:
            raise ValueError(f"mvp.tie_break must be one of {TIE_BREAKS}, got "
                             f"{self.tie_break!r}")
        if not self.lookahead_s > 0:
            raise ValueError(f"mvp.lookahead_s must be positive, got {self.lookahead_s!r}")
        if not self.margin >= 1.0:
            raise ValueError(f"mvp.margin must be >= 1, got {self.margin!r}")
        if not (np.isfinite(self.detect_buffer_z_m) and self.detect_buffer_z_m >= 0):
            raise ValueError(f"mvp.detect_buffer_z_m must be a finite number >= 0, got "
                             f"{self.detect_buffer_z_m!r}")


@dataclass
class PairGeometry:
    """Relative state of the present pairs, as flat arrays over K unordered pairs (i < j)
    listed by ``(b, i, j)``; relative quantities are j relative to i (d = p_j − p_i ...)."""

    b: np.ndarray
    i: np.ndarray
    j: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    dz: np.ndarray
    dvx: np.ndarray
    dvy: np.ndarray
    dvz: np.ndarray
    tcpa: np.ndarray
    tlos: np.ndarray
    conflict: np.ndarray
    #: True when the K pairs are *ordered* (own i, intruder j), each as i observes it (the
    #: surveillance picture: j's broadcast state against i's own); then (j, i) is a pair of
    #: its own, with its own numbers, and :meth:`oriented` is not needed.
    ordered: bool = False

    def select(self, mask: np.ndarray) -> PairGeometry:
        return PairGeometry(**{k: getattr(self, k)[mask] for k in self.__dataclass_fields__
                               if k != "ordered"}, ordered=self.ordered)

    def oriented(self) -> PairGeometry:
        """Both orientations: the K pairs as (own i, intruder j) followed by (own j, intruder i);
        ordered pairs are returned as they are."""
        if self.ordered:
            return self
        cat = np.concatenate
        return PairGeometry(b=cat([self.b, self.b]), i=cat([self.i, self.j]),
                            j=cat([self.j, self.i]), dx=cat([self.dx, -self.dx]),
                            dy=cat([self.dy, -self.dy]), dz=cat([self.dz, -self.dz]),
                            dvx=cat([self.dvx, -self.dvx]), dvy=cat([self.dvy, -self.dvy]),
                            dvz=cat([self.dvz, -self.dvz]), tcpa=cat([self.tcpa, self.tcpa]),
                            tlos=cat([self.tlos, self.tlos]),
                            conflict=cat([self.conflict, self.conflict]))


def velocities(sim: BatchedAirspace) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """East, north, up velocity ``[B, M]`` (speed is the 3-D magnitude, docs/model.md §1):
    ``kinematics.velocity_3d``, BlueSky's convention (horizontal speed √(v² − v_z²))."""
    return velocity_3d(sim.speed_mps, sim.heading_deg, sim.vz_mps)


def present_pairs(sim: BatchedAirspace) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(b, i, j)`` of every unordered pair i < j of present aircraft."""
    m = sim.n_slots
    upper = np.triu(np.ones((m, m), bool), k=1)
    return np.nonzero(sim.present[:, :, None] & sim.present[:, None, :] & upper)


def seen_pairs(sim: BatchedAirspace, picture: SurveillancePicture
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(b, i, j)`` of every *ordered* pair i ≠ j of present aircraft in which i receives j's
    broadcast (``picture.dropped[b, i, j]`` False)."""
    seen = sim.present[:, :, None] & sim.present[:, None, :]
    np.einsum("bii->bi", seen)[...] = False
    if picture.dropped is not None:
        seen &= ~picture.dropped
    return np.nonzero(seen)


def detect_conflicts(sim: BatchedAirspace, lookahead_s: float = CPA_LOOKAHEAD_S,
                     inside_only: bool = False, picture: SurveillancePicture | None = None,
                     buffer_z_m: float = 0.0) -> PairGeometry:
    """BlueSky-style state-based conflict detection over all present pairs (module docstring).

    ``inside_only``: a conflict also needs its predicted loss of separation to begin before
    either aircraft, flying straight on, crosses the sector's circle (``MVPConfig.inside_only``).

    ``picture`` (optional): surveillance noise drawn for this state
    (:func:`~marl_atc.sim.observation.draw_surveillance`).  Each aircraft then sees its
    intruders as the noisy observation does: its own state exact, the intruder's as broadcast
    (true + ``picture.error``), and not at all where it misses the broadcast; the pairs are
    ordered (``PairGeometry.ordered``), one per observer.  None: the truth, unordered pairs.

    ``buffer_z_m``: the vertical extent of the predicted intrusion is H_C2 + this
    (``MVPConfig.detect_buffer_z_m``).

    Vectorised over the K present pairs (not the M² slot pairs)."""
    air = sim.config.airspace
    r, hh = air.c2_radius_m, air.c2_half_height_m + buffer_z_m
    vx, vy, vz = velocities(sim)
    true = (sim.x_m, sim.y_m, sim.z_m, vx, vy, vz)
    if picture is None:
        b, i, j = present_pairs(sim)
        own, other = (b, i), (b, j)
        dx, dy, dz, dvx, dvy, dvz = (pair_delta(q, own, other) for q in true)
        seen = true
    else:
        b, i, j = seen_pairs(sim, picture)
        # the broadcast state of every aircraft; the own side of each pair stays exact
        seen = tuple(q + picture.error[..., c] for c, q in enumerate(true))
        dx, dy, dz, dvx, dvy, dvz = (q_seen[b, j] - q[b, i]
                                     for q_seen, q in zip(seen, true, strict=True))
    # Horizontal interval: BlueSky's t_cpa is not clipped (a CPA in the past is negative), and
    # the squared miss distance comes from |d|² − t_cpa²·|v_r|².
    tcpa, vr2 = horizontal_tcpa(dx, dy, dvx, dvy, _MIN_REL_SPEED_SQ)
    moving = vr2 > _MIN_REL_SPEED_SQ
    vr2s = np.where(moving, vr2, 1.0)
    dist2 = dx * dx + dy * dy
    dcpa2 = np.maximum(dist2 - tcpa * tcpa * vr2, 0.0)
    hor = np.where(moving, dcpa2 < r * r, dist2 < r * r)
    half = np.sqrt(np.maximum(r * r - dcpa2, 0.0) / vr2s)
    tin_h = np.where(moving, tcpa - half, -_BIG)
    tout_h = np.where(moving, tcpa + half, _BIG)
    # Vertical interval.
    vmove = np.abs(dvz) > 1e-6
    dvzs = np.where(vmove, dvz, 1.0)
    t1, t2 = (-hh - dz) / dvzs, (hh - dz) / dvzs
    ver = np.where(vmove, True, np.abs(dz) < hh)
    tin_v = np.where(vmove, np.minimum(t1, t2), -_BIG)
    tout_v = np.where(vmove, np.maximum(t1, t2), _BIG)
    tin = np.maximum(tin_h, tin_v)
    tout = np.minimum(tout_h, tout_v)
    conflict = hor & ver & (tin <= tout) & (tout > 0.0) & (tin < lookahead_s)
    if inside_only:
        t_exit = circle_exit_time_s(sim.x_m, sim.y_m, vx, vy, air.radius_m)
        t_exit_seen = t_exit if picture is None else circle_exit_time_s(
            seen[0], seen[1], seen[3], seen[4], air.radius_m)
        conflict &= tin < np.minimum(t_exit[b, i], t_exit_seen[b, j])
    return PairGeometry(b=b, i=i, j=j, dx=dx, dy=dy, dz=dz, dvx=dvx, dvy=dvy, dvz=dvz,
                        tcpa=tcpa, tlos=tin, conflict=conflict, ordered=picture is not None)


def conflict_matrix(sim: BatchedAirspace, lookahead_s: float = CPA_LOOKAHEAD_S) -> np.ndarray:
    """Dense symmetric ``[B, M, M]`` bool of :func:`detect_conflicts` (for inspection/tests)."""
    geo = detect_conflicts(sim, lookahead_s)
    out = np.zeros((sim.n_airspaces, sim.n_slots, sim.n_slots), bool)
    c = geo.conflict
    out[geo.b[c], geo.i[c], geo.j[c]] = True
    out[geo.b[c], geo.j[c], geo.i[c]] = True
    return out


def mvp_velocity_change(sim: BatchedAirspace, geo: PairGeometry, cfg: MVPConfig) -> np.ndarray:
    """Own velocity change ``[B, M, 3]`` (east, north, up), summed over each aircraft's
    conflicts; only the conflicting pairs (a sparse set) are evaluated, in both orientations."""
    air = sim.config.airspace
    dv = np.zeros((sim.n_airspaces, sim.n_slots, 3))
    pairs = geo.select(geo.conflict).oriented()
    if pairs.b.size == 0:
        return dv
    dx, dy, dz = pairs.dx, pairs.dy, pairs.dz
    dvx, dvy, dvz = pairs.dvx, pairs.dvy, pairs.dvz
    tcpa, tlos = pairs.tcpa, pairs.tlos
    t_min = air.decision_dt_s
    r_p = cfg.margin * air.c2_radius_m
    h_p = cfg.margin * air.c2_half_height_m
    # Horizontal.
    dist = np.maximum(np.hypot(dx, dy), 1e-6)
    dcx, dcy = extrapolate(dx, dvx, tcpa), extrapolate(dy, dvy, tcpa)
    miss = np.hypot(dcx, dcy)
    headon = miss <= cfg.headon_miss_m
    dcx = np.where(headon, dy / dist * cfg.headon_miss_m, dcx)
    dcy = np.where(headon, -dx / dist * cfg.headon_miss_m, dcy)
    miss = np.where(headon, cfg.headon_miss_m, miss)
    use_e = (r_p < dist) & (miss < dist)
    e = np.cos(np.arcsin(np.clip(r_p / dist, -1, 1)) - np.arcsin(np.clip(miss / dist, -1, 1)))
    e = np.where(use_e & (e > 1e-9), e, 1.0)
    abs_t = np.maximum(np.abs(tcpa), t_min)
    mag = np.where(use_e, r_p / e - miss, r_p - miss) / abs_t
    dvh_x, dvh_y = mag * dcx / miss, mag * dcy / miss
    # Vertical.
    vmove = np.abs(dvz) > 1e-6
    i_v = np.where(vmove, h_p, h_p - np.abs(dz))
    t_v = np.where(vmove, np.abs(dz / np.where(vmove, dvz, 1.0)), tlos)
    long = t_v > cfg.lookahead_s
    t_v = np.where(long, tlos, t_v)
    i_v = np.where(long, h_p, i_v)
    t_v = np.maximum(t_v, t_min)
    tie = np.where(pairs.i < pairs.j, 1.0, -1.0)
    if cfg.tie_break == "position":
        tie = np.where(dx != 0, np.sign(dx), np.where(dy != 0, np.sign(dy), tie))
    tie = np.where(dz != 0, np.sign(dz), tie)
    direction = np.where(vmove, -np.sign(dvz), tie)
    dvz_mvp = i_v / t_v * direction
    if cfg.mode == "horizontal":
        dvz_mvp = np.zeros_like(dvz_mvp)
    elif cfg.mode == "vertical":
        dvh_x = np.zeros_like(dvh_x)
        dvh_y = np.zeros_like(dvh_y)
    contrib = -np.stack([dvh_x, dvh_y, 0.5 * dvz_mvp], axis=-1)
    np.add.at(dv, (pairs.b, pairs.i), contrib)
    return dv


def action_velocity_changes(sim: BatchedAirspace, b: np.ndarray, m: np.ndarray
                            ) -> tuple[np.ndarray, np.ndarray]:
    """Velocity change of each action over one step for the aircraft ``(b, m)``, ``[N, 7, 3]``,
    and which actions do anything (not clamped by the envelope), ``[N, 7]`` bool."""
    air = sim.config.airspace
    vz = sim.vz_mps[b, m]
    s = sim.speed_mps[b, m]
    vh = horizontal_speed(s, vz)
    h = np.deg2rad(sim.heading_deg[b, m])
    step = np.deg2rad(air.heading_step_deg)
    ux, uy = np.sin(h), np.cos(h)
    out = np.zeros((b.size, N_ACTIONS, 3))
    w = air.alt_step_m / air.decision_dt_s
    out[:, 1, 2] = w
    out[:, 2, 2] = -w
    out[:, 3, 0], out[:, 3, 1] = air.speed_step_mps * ux, air.speed_step_mps * uy
    out[:, 4, 0], out[:, 4, 1] = -air.speed_step_mps * ux, -air.speed_step_mps * uy
    out[:, 5, 0], out[:, 5, 1] = vh * (np.sin(h - step) - ux), vh * (np.cos(h - step) - uy)
    out[:, 6, 0], out[:, 6, 1] = vh * (np.sin(h + step) - ux), vh * (np.cos(h + step) - uy)
    ok = np.ones((b.size, N_ACTIONS), bool)
    eps = 1e-6
    alt = sim.alt_cmd_m[b, m]
    ok[:, 1] = alt + air.alt_step_m <= air.alt_max_m + eps
    ok[:, 2] = alt - air.alt_step_m >= air.alt_min_m - eps
    ok[:, 3] = s + air.speed_step_mps <= air.speed_max_mps + eps
    ok[:, 4] = s - air.speed_step_mps >= air.speed_min_mps - eps
    return out, ok


def nearest_action(sim: BatchedAirspace, b: np.ndarray, m: np.ndarray, dv: np.ndarray
                   ) -> np.ndarray:
    """Index ``[N]`` of the action whose velocity change is nearest to ``dv`` ``[N, 3]`` for
    the aircraft ``(b, m)`` (only actions the envelope and the action mask allow)."""
    vecs, ok = action_velocity_changes(sim, b, m)
    cost = ((vecs - dv[:, None, :]) ** 2).sum(axis=-1)
    cost = np.where(ok & sim.action_mask()[b, m], cost, np.inf)
    return cost.argmin(axis=-1).astype(np.int64)


class MVPPolicy:
    """MVP conflict resolution with nominal navigation otherwise (module docstring)."""

    name = "mvp"

    def __init__(self, config: MVPConfig | None = None) -> None:
        self.config = config if config is not None else MVPConfig()
        self.config.validate()
        if self.config.inside_only:
            self.name = "mvp_inside"
        if self.config.detect_buffer_z_m > 0:
            self.name += "_vbuf"
        self._reso: np.ndarray | None = None
        self._ids: np.ndarray | None = None
        #: What the resolver sees of the other aircraft: None (the truth, the default) or a
        #: :class:`~marl_atc.sim.observation.SurveillanceNoise`, drawn each step from the
        #: per-run generators that :meth:`reset` derives from the evaluation seeds (the
        #: learned policies' observation-noise stream; :mod:`.surveillance`).
        self.surveillance: SurveillanceNoise | None = None
        self._noise_rngs: list[np.random.Generator] | None = None
        self._picture: SurveillancePicture | None = None
        #: After :meth:`act`: ``[B, M]`` aircraft with a current conflict (MVP action) and
        #: aircraft holding their commands until past CPA (action 0); the safety filter of
        #: :mod:`marl_atc.baselines.hybrid` reads them.
        self.last_in_conflict: np.ndarray | None = None
        self.last_holding: np.ndarray | None = None

    def reset(self, sim: BatchedAirspace, seeds: Sequence[int] | None = None) -> None:
        self._reso = np.zeros((sim.n_airspaces, sim.n_slots, sim.n_slots), bool)
        self._ids = sim.agent_id.copy()
        if seeds is not None and self.surveillance is not None:
            self._noise_rngs = obs_noise_rngs(seeds)

    def _draw_picture(self, sim: BatchedAirspace) -> SurveillancePicture | None:
        """This step's surveillance picture, None without surveillance noise."""
        if self.surveillance is None:
            return None
        if self._noise_rngs is None or len(self._noise_rngs) != sim.n_airspaces:
            # no reset with seeds: a fixed default stream keeps results reproducible
            self._noise_rngs = obs_noise_rngs(range(sim.n_airspaces))
        return draw_surveillance(sim.present, self.surveillance, self._noise_rngs)

    def _sync_state(self, sim: BatchedAirspace) -> np.ndarray:
        """The per-pair "in resolution" flags, aligned with the sim's current slots."""
        b, m = sim.n_airspaces, sim.n_slots
        if self._reso is None or self._reso.shape[0] != b:
            self.reset(sim)
        if self._reso.shape[1] != m:  # slots grew
            old = self._reso.shape[1]
            self._reso = np.pad(self._reso, ((0, 0), (0, m - old), (0, m - old)))
            self._ids = np.pad(self._ids, ((0, 0), (0, m - old)), constant_values=-1)
        changed = (sim.agent_id != self._ids) | ~sim.present
        stale = changed[:, :, None] | changed[:, None, :]
        self._reso &= ~stale
        self._ids = sim.agent_id.copy()
        return self._reso

    def _holding(self, sim: BatchedAirspace, geo: PairGeometry, in_conflict: np.ndarray
                 ) -> np.ndarray:
        """``[B, M]`` aircraft without a current conflict that hold their commands (action 0):
        here, those with a pair still "in resolution" (MVP's memory, module docstring).
        :class:`~.mvp_hold.MVPHoldPolicy` replaces this by a rule on the present geometry."""
        reso = self._sync_state(sim)
        c = geo.conflict
        # Pairs leave resolution once past CPA (diverging) and out of C2.
        release = ((geo.dx * geo.dvx + geo.dy * geo.dvy) > 0.0) & ~c \
            & ~sim.in_c2[geo.b, geo.i, geo.j]
        for mask, value in ((release, False), (c, True)):
            reso[geo.b[mask], geo.i[mask], geo.j[mask]] = value
            reso[geo.b[mask], geo.j[mask], geo.i[mask]] = value
        return reso.any(axis=2) & ~in_conflict

    def act(self, sim: BatchedAirspace, rng: RngLike = None) -> np.ndarray:
        # one picture per step, read by the detection and (MVPHoldPolicy) the hold rule alike
        self._picture = self._draw_picture(sim)
        geo = detect_conflicts(sim, self.config.lookahead_s, self.config.inside_only,
                               self._picture, self.config.detect_buffer_z_m)
        c = geo.conflict
        in_conflict = np.zeros((sim.n_airspaces, sim.n_slots), bool)
        in_conflict[geo.b[c], geo.i[c]] = True
        if not geo.ordered:     # an unordered pair is a conflict of both its aircraft
            in_conflict[geo.b[c], geo.j[c]] = True
        holding = self._holding(sim, geo, in_conflict)
        self.last_in_conflict, self.last_holding = in_conflict, holding
        actions = sim_nominal_actions(sim)
        actions[holding] = 0
        if c.any():
            dv = mvp_velocity_change(sim, geo, self.config)
            bs, ms = np.nonzero(in_conflict)
            actions[bs, ms] = nearest_action(sim, bs, ms, dv[bs, ms])
        return np.where(sim.controllable, actions, 0).astype(np.int64)
