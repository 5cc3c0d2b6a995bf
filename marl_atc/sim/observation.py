"""Per-aircraft observation features, shared by the PettingZoo and TorchRL faces.

Own features (``OWN_FEATURES``, 9): the 8-tuple (x, y, z, h, s, z_diff, s_diff, h_diff) of model.md
§2, normalised (choice, documented): x, y / radius; z and s centred on the envelope's middle and
scaled by its half-range; heading as (sin, cos) so 0° and 359° are close; z_diff and s_diff by
the envelope's range; h_diff / 180°.

Intruder features (``INTRUDER_FEATURES``, 7 per intruder, K nearest by horizontal distance):
relative east/north/up position / C1 size, relative east/north velocity / (2·v_max), horizontal
distance / R_C1 and a validity flag (0 when fewer than K other aircraft are present).

``kind="cpa"`` (``ObsSpec.intruder_features``, a "beat it" variant) adds 3 features per
intruder (``CPA_FEATURES``) - the closest point of approach of the straight-line extrapolation
within ``ObsSpec.cpa_lookahead_s``: time to it / lookahead, horizontal miss / R_C2 and vertical
separation there / H_C2 (both clipped to ±4) - and orders intruders by threat: predicted C2
intrusions first, soonest first; then other approaching aircraft by how close their CPA comes
(just-resolved conflicts, which a resolver must keep watching); then diverging ones by
distance.  Relative positions and velocities determine these, but a small MLP would have to
learn a division to get them.  ``kind="cpa_goal"`` adds 2 more (``GOAL_CPA_FEATURES``): the
horizontal miss / R_C2 and vertical separation / H_C2 at the closest approach the aircraft would
have if it flew its desired heading, speed and altitude from now on - whether returning to the
goal is safe, which a resolver otherwise decides from memory.  ``kind="cpa_goal_body"`` adds 6
more (``BODY_FEATURES``): the relative position / R_C1, the relative velocity / (2·v_max) and
the horizontal miss vector at the CPA / R_C2 (clipped to ±4), each as (along-track,
cross-track to the right) in the own aircraft's heading frame - whether to turn left or right
or to slow down is then a sign, not a product of heading and offset that a small MLP must
learn.

Own summaries (``ObsSpec.summary``, ``SUMMARY_FEATURES``, 3, after the intruders): over *all*
present intruders, not only the K shown - the smallest goal-CPA closeness
max(goal_miss_h / R_C2, |goal_miss_z| / H_C2) (is the way home clear?), the smallest horizontal
miss / R_C2 of a converging intruder (CPA time > 0), and the number of predicted C2 intrusions
/ 4; each clipped to [0, 4] (the count to [0, 1]), 4 / 0 when alone.  They are what the
memoryless MVP's hold rules read (``baselines/mvp_hold.py``), so a student can see its
teacher's decision variables even when the intruder behind them is not among its K.
``RULE_SUMMARY_FEATURES`` are further summaries that only a hold rule reads (not in any
observation): ``home_closeness_in_sector`` is ``home_closeness`` over the intruders whose goal
CPA comes before the aircraft, flying its goal, would leave the sector (an encounter predicted
beyond the own exit cannot happen inside the airspace).

Previous action (``ObsSpec.prev_action``, 7, after the summaries): one-hot of the action the
aircraft flew at the previous decision step (``BatchedAirspace.last_action``; all 0 for a
newcomer), the simplest memory a feed-forward policy can have.

Exit times (``ObsSpec.exit_time``, ``EXIT_FEATURES``, 2, last): the time until the aircraft
crosses the sector's circle flying straight on, with its current heading and speed, and with its
desired heading and speed, each / ``lookahead_s`` and clipped to [0, 1].  An exit counts as
correct only at the desired state, and a policy that must infer the boundary's distance from
x, y and heading cannot tell a resolution it still has time to undo from one it will exit in.

Pending commands (``ObsSpec.command``, ``COMMAND_FEATURES``, 3, after the exit times): the
command minus the state of altitude, speed and heading (``alt_cmd_m − z_m`` and the speed gap by
the envelope's range, the wrapped heading gap / 180°).  In the ideal world a command is reached
within a step and these stay near 0; under the response world option a command takes several
steps, and without them a policy cannot tell an aircraft already climbing to its goal from one
that was never told to, so it commands again every step (results/robustness/).

Vertical edge (``ObsSpec.vertical_edge``, ``EDGE_FEATURES``, 2, last): over the intruders
horizontally inside R_C2, the clearance above and below the aircraft before their C2 boxes meet,
in altitude steps: ((Δz − H_C2) / alt_step, Δz ≥ 0 above, −Δz ≥ 0 below), clipped to [0, 4] and
/ 4 (1 when no such intruder; a level intruder counts on both sides).  Altitudes sit on the
actions' 100 m grid, so pairs exactly H_C2 apart are common, and from there one altitude step
toward the other is a loss of separation at once (docs/variants.md round 15); the intruder
features hold the same geometry only for the K shown, and divided by the C1 size.

Bounds (:func:`observation_bounds`, the faces' ``observation_space`` / ``observation_spec``):
every feature is bounded by the geometry, for any valid ``AirspaceConfig``; R = radius, v_max =
speed_max, dt = decision step.

* own: z, sin_h, cos_h, s, z_diff, s_diff, h_diff in [-1, 1] (the envelope bounds altitude and
  speed, headings wrap to (-180, 180]); x, y in ±(1 + v_max·dt / R): a present aircraft is
  inside the circle, but the PettingZoo face's *final* observation of an aircraft that has
  just left shows it up to one step's flight beyond the border.
* intruder: dx, dy in ±2R / R_C1 and dist in [0, 2R / R_C1] (both aircraft inside the circle);
  dz in ±(alt_max − alt_min) / H_C1; dvx, dvy in [-1, 1] (|Δv| ≤ 2·v_max); valid in [0, 1];
  t_cpa in [0, 1] (the CPA time is clipped to the lookahead, part of its definition).
* clipped: miss_h, goal_miss_h to [0, 4] and miss_z, goal_miss_z to [-4, 4].  These are the
  only features clipped, because a straight-line extrapolation's miss distance grows with the
  pair's distance and closing speed without a useful bound, while beyond 4 C2 sizes the exact
  value carries no conflict information.  Nothing else is clipped; values are exactly the
  computed ones.
* empty slots and missing intruders are 0, inside every interval.

Surveillance noise (``ObsSpec.noise_pos_m``, ``noise_alt_m``, ``noise_vel_mps``, ``dropout``;
off by default, and then nothing below is computed or drawn): what an aircraft sees of the
*others* is an ADS-B-like picture, its own state stays exact.  Each observation draws one
:class:`SurveillancePicture` (:func:`draw_surveillance`): every present aircraft broadcasts one
erroneous state, its true east/north position + N(0, noise_pos_m²) per axis, altitude +
N(0, noise_alt_m²) and east/north/up velocity + N(0, noise_vel_mps²) per component, and *every*
receiver sees that same error (per intruder per step, not per pair: the error is the
transmitter's); each (observer, intruder) pair independently misses the broadcast with
probability ``dropout`` (a reception failure), and a missed intruder is absent from that
aircraft's observation exactly as an aircraft that is not there (not chosen, not counted by the
summaries, zeros if fewer than K remain).  Every intruder feature and summary is then computed
from the own exact state and the intruders' broadcast states (:class:`ObservedPairs`), and the
K intruders are chosen on that noisy picture (nearest, or most threatening, *as observed*, as a
real controller would).  The intruder features are clipped to their bounds
(:func:`intruder_feature_bounds`: a noisy intruder at the sector's edge may appear beyond the
geometric limit), so every observation stays in the observation space.  The simulator, its
records and metrics never see the noise: it is drawn from the observer's own generators, never
the simulator's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from .compact import PresentSlots, present_groups
from .config import CPA_LOOKAHEAD_S, INTRUDER_KINDS, AirspaceConfig
from .geometry import wrap_deg_180
from .kinematics import (
    circle_exit_time_s,
    dense_hdist,
    extrapolate,
    horizontal_cpa,
    horizontal_velocity,
    pairwise_delta,
)

OWN_FEATURES = ("x", "y", "z", "sin_h", "cos_h", "s", "z_diff", "s_diff", "h_diff")
INTRUDER_FEATURES = ("dx", "dy", "dz", "dvx", "dvy", "dist", "valid")
CPA_FEATURES = ("t_cpa", "miss_h", "miss_z")
GOAL_CPA_FEATURES = ("goal_miss_h", "goal_miss_z")
BODY_FEATURES = ("along", "cross", "dv_along", "dv_cross", "miss_along", "miss_cross")
SUMMARY_FEATURES = ("home_closeness", "converging_miss_h", "n_predicted")
RULE_SUMMARY_FEATURES = ("home_closeness_in_sector",)
PREV_ACTION_FEATURES = tuple(f"prev_action_{a}" for a in range(7))
EXIT_FEATURES = ("t_exit", "t_exit_goal")
COMMAND_FEATURES = ("alt_cmd_gap", "spd_cmd_gap", "hdg_cmd_gap")
EDGE_FEATURES = ("clear_up", "clear_down")
#: Clip bound of the vertical-edge clearances, in altitude steps.
EDGE_CLIP_STEPS = 4.0


def intruder_feature_names(kind: str = "basic") -> tuple[str, ...]:
    """Names of one intruder's features for ``kind`` ("basic", "cpa" or "cpa_goal")."""
    if kind not in INTRUDER_KINDS:
        raise ValueError(f"intruder_features must be one of {INTRUDER_KINDS}, got {kind!r}")
    extra = {"basic": (), "cpa": CPA_FEATURES, "cpa_goal": CPA_FEATURES + GOAL_CPA_FEATURES,
             "cpa_goal_body": CPA_FEATURES + GOAL_CPA_FEATURES + BODY_FEATURES}
    return INTRUDER_FEATURES + extra[kind]


def extra_feature_names(summary: bool = False, prev_action: bool = False,
                        exit_time: bool = False, command: bool = False,
                        vertical_edge: bool = False) -> tuple[str, ...]:
    """Names of the columns after the intruders: the own summaries, the previous action, the
    exit times, the pending commands, then the vertical edge (each only when set)."""
    return ((SUMMARY_FEATURES if summary else ()) + (PREV_ACTION_FEATURES if prev_action else ())
            + (EXIT_FEATURES if exit_time else ()) + (COMMAND_FEATURES if command else ())
            + (EDGE_FEATURES if vertical_edge else ()))


def obs_dim(n_intruders: int, kind: str = "basic", summary: bool = False,
            prev_action: bool = False, exit_time: bool = False, command: bool = False,
            vertical_edge: bool = False) -> int:
    """Length of one aircraft's observation vector for K = ``n_intruders``."""
    return (len(OWN_FEATURES) + len(intruder_feature_names(kind)) * n_intruders
            + len(extra_feature_names(summary, prev_action, exit_time, command, vertical_edge)))


#: Clip bound of the CPA miss features (``miss_h``, ``miss_z`` and the ``goal_`` ones), in C2
#: sizes.
CPA_MISS_CLIP = 4.0


def own_feature_bounds(air: AirspaceConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` float32 ``[9]`` bounds of :func:`own_features` (see the module
    docstring)."""
    xy = 1.0 + air.speed_max_mps * air.decision_dt_s / air.radius_m
    high = np.array([xy, xy, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    return (-high).astype(np.float32), high.astype(np.float32)


def intruder_feature_bounds(air: AirspaceConfig, kind: str = "basic"
                            ) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` float32 bounds of one intruder's features for ``kind``."""
    span = 2.0 * air.radius_m / air.c1_radius_m
    dz = (air.alt_max_m - air.alt_min_m) / air.c1_half_height_m
    c = CPA_MISS_CLIP
    bounds = {"dx": (-span, span), "dy": (-span, span), "dz": (-dz, dz), "dvx": (-1.0, 1.0),
              "dvy": (-1.0, 1.0), "dist": (0.0, span), "valid": (0.0, 1.0),
              "t_cpa": (0.0, 1.0), "miss_h": (0.0, c), "miss_z": (-c, c),
              "goal_miss_h": (0.0, c), "goal_miss_z": (-c, c),
              "along": (-span, span), "cross": (-span, span), "dv_along": (-1.0, 1.0),
              "dv_cross": (-1.0, 1.0), "miss_along": (-c, c), "miss_cross": (-c, c)}
    lo, hi = zip(*(bounds[n] for n in intruder_feature_names(kind)), strict=True)
    return np.array(lo, np.float32), np.array(hi, np.float32)


def observation_bounds(air: AirspaceConfig, n_intruders: int, kind: str = "basic",
                       summary: bool = False, prev_action: bool = False,
                       exit_time: bool = False, command: bool = False,
                       vertical_edge: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` float32 ``[obs_dim(...)]`` bounds that every observation of
    :func:`observations` lies in (see the module docstring)."""
    own_lo, own_hi = own_feature_bounds(air)
    in_lo, in_hi = intruder_feature_bounds(air, kind)
    extra = extra_feature_names(summary, prev_action, exit_time, command, vertical_edge)
    hi_extra = {"home_closeness": CPA_MISS_CLIP, "converging_miss_h": CPA_MISS_CLIP}
    ex_hi = np.array([hi_extra.get(n, 1.0) for n in extra], np.float32)
    ex_lo = np.array([-1.0 if n in COMMAND_FEATURES else 0.0 for n in extra], np.float32)
    return (np.concatenate([own_lo, np.tile(in_lo, n_intruders), ex_lo]),
            np.concatenate([own_hi, np.tile(in_hi, n_intruders), ex_hi]))


def own_features(sim, air: AirspaceConfig, present: np.ndarray | None = None) -> np.ndarray:
    """``[B, M, 9]`` normalised own state, zeros in the slots outside ``present`` ``[B, M]``
    (default ``sim.present``)."""
    z_d, s_d, h_d = sim.diffs()
    alt_mid = 0.5 * (air.alt_min_m + air.alt_max_m)
    alt_half = 0.5 * (air.alt_max_m - air.alt_min_m)
    spd_mid = 0.5 * (air.speed_min_mps + air.speed_max_mps)
    spd_half = 0.5 * (air.speed_max_mps - air.speed_min_mps)
    h = np.deg2rad(sim.heading_deg)
    # Feature-major rows written in place (contiguous, no stacking pass); the same operations
    # per feature.  Returned as a [B, M, 9] view.
    feats = np.empty((len(OWN_FEATURES),) + sim.present.shape)
    np.divide(sim.x_m, air.radius_m, out=feats[0])
    np.divide(sim.y_m, air.radius_m, out=feats[1])
    np.subtract(sim.z_m, alt_mid, out=feats[2])
    np.divide(feats[2], alt_half, out=feats[2])
    np.sin(h, out=feats[3])
    np.cos(h, out=feats[4])
    np.subtract(sim.speed_mps, spd_mid, out=feats[5])
    np.divide(feats[5], spd_half, out=feats[5])
    np.divide(z_d, 2 * alt_half, out=feats[6])
    np.divide(s_d, 2 * spd_half, out=feats[7])
    np.divide(h_d, 180.0, out=feats[8])
    np.copyto(feats, 0.0, where=~(sim.present if present is None else present))
    return np.moveaxis(feats, 0, -1)


def cpa_blocks(sim, air: AirspaceConfig, lookahead_s: float):
    """Dense pairwise CPA of the straight-line extrapolation, each ``[B, M, M]``:
    ``(t_cpa_s, miss_h_m, miss_z_m, predicted_c2)`` (row = own aircraft, column = intruder).
    The horizontal CPA (``kinematics.horizontal_cpa``, velocities by
    ``kinematics.horizontal_velocity``) within ``lookahead_s``; the vertical miss at its time."""
    vx, vy = horizontal_velocity(sim.speed_mps, sim.heading_deg)
    t, miss_h = horizontal_cpa(pairwise_delta(sim.x_m), pairwise_delta(sim.y_m),
                               pairwise_delta(vx), pairwise_delta(vy), lookahead_s)
    miss_z = extrapolate(pairwise_delta(sim.z_m), pairwise_delta(sim.vz_mps), t)
    pred = (miss_h < air.c2_radius_m) & (np.abs(miss_z) < air.c2_half_height_m)
    return t, miss_h, miss_z, pred


def goal_cpa_blocks(sim, air: AirspaceConfig, lookahead_s: float):
    """Like :func:`cpa_blocks`, but the own aircraft (row) flies its *desired* heading and
    speed at its desired altitude: ``(t_cpa_s, miss_h_m, miss_z_m)`` ``[B, M, M]``, the closest
    approach it would have if it returned to its goal now (the intruder keeps its current
    velocity)."""
    own_vx, own_vy = horizontal_velocity(sim.desired_speed_mps, sim.desired_heading_deg)
    vx, vy = horizontal_velocity(sim.speed_mps, sim.heading_deg)
    t, miss_h = horizontal_cpa(pairwise_delta(sim.x_m), pairwise_delta(sim.y_m),
                               pairwise_delta(vx, own_vx), pairwise_delta(vy, own_vy),
                               lookahead_s)
    # the intruder's altitude at the CPA time (column) against the own desired one (row)
    miss_z = (extrapolate(sim.z_m[:, None, :], sim.vz_mps[:, None, :], t)
              - sim.desired_alt_m[:, :, None])
    return t, miss_h, miss_z


class PairBlocks:
    """The dense pairwise CPA blocks of one state, each computed once on first use and shared
    by the intruder features and the own summaries of one observation."""

    def __init__(self, sim, air: AirspaceConfig, lookahead_s: float) -> None:
        self.sim, self.air, self.lookahead_s = sim, air, lookahead_s
        self._cpa = self._goal = None

    @property
    def cpa(self):
        """:func:`cpa_blocks` of the state."""
        if self._cpa is None:
            self._cpa = cpa_blocks(self.sim, self.air, self.lookahead_s)
        return self._cpa

    @property
    def goal(self):
        """:func:`goal_cpa_blocks` of the state."""
        if self._goal is None:
            self._goal = goal_cpa_blocks(self.sim, self.air, self.lookahead_s)
        return self._goal


def prev_action_features(sim) -> np.ndarray:
    """``[B, M, 7]`` one-hot of ``sim.last_action`` (zeros in empty slots)."""
    out = np.zeros(sim.present.shape + (len(PREV_ACTION_FEATURES),))
    np.put_along_axis(out, sim.last_action[..., None], 1.0, axis=-1)
    return np.where(sim.present[..., None], out, 0.0)


def vertical_edge_features(sim, air: AirspaceConfig,
                           picture: SurveillancePicture | None = None) -> np.ndarray:
    """``[B, M, 2]`` clearances above and below (``EDGE_FEATURES``, module docstring), 0 in
    empty slots; with a ``picture`` the intruders as broadcast (true + error), and not at all
    where the aircraft misses their broadcast."""
    xs, ys, zs = sim.x_m, sim.y_m, sim.z_m
    seen = sim.present[:, :, None] & sim.present[:, None, :]
    np.einsum("bii->bi", seen)[...] = False
    if picture is not None:
        xs, ys, zs = (q + picture.error[..., c] for c, q in enumerate((xs, ys, zs)))
        if picture.dropped is not None:
            seen &= ~picture.dropped
    dx = pairwise_delta(xs, sim.x_m)
    dy = pairwise_delta(ys, sim.y_m)
    dz = pairwise_delta(zs, sim.z_m)
    near = seen & (dx * dx + dy * dy < air.c2_radius_m ** 2)
    out = np.empty(sim.present.shape + (2,))
    for c, (side, gap) in enumerate((((dz >= 0), dz), ((dz <= 0), -dz))):
        steps = (gap - air.c2_half_height_m) / air.alt_step_m
        out[..., c] = np.where(near & side, steps, np.inf).min(axis=2, initial=np.inf)
    out = np.clip(out, 0.0, EDGE_CLIP_STEPS) / EDGE_CLIP_STEPS
    return np.where(sim.present[..., None], out, 0.0)


def command_features(sim, air: AirspaceConfig) -> np.ndarray:
    """``[B, M, 3]`` pending-command gaps (``COMMAND_FEATURES``, module docstring): altitude
    and speed command minus state by the envelope's range, the wrapped heading gap / 180°;
    zeros in empty slots.  The speed command is ``SimState.speed_cmd_mps`` under an
    acceleration limit, else the speed itself (reached within the step)."""
    s = getattr(sim, "state", sim)      # a BatchedAirspace, or its SimState
    spd_cmd = s.speed_cmd_mps[0] if s.speed_rows else s.speed_mps
    feats = np.stack([(s.alt_cmd_m - s.z_m) / (air.alt_max_m - air.alt_min_m),
                      (spd_cmd - s.speed_mps) / (air.speed_max_mps - air.speed_min_mps),
                      wrap_deg_180(s.heading_cmd_deg - s.heading_deg) / 180.0], axis=-1)
    return np.where(s.present[..., None], feats, 0.0)


def exit_time_features(sim, air: AirspaceConfig, lookahead_s: float = CPA_LOOKAHEAD_S
                       ) -> np.ndarray:
    """``[B, M, 2]`` time to the sector's circle along the current and the desired velocity
    (:func:`exit_time_s`), / ``lookahead_s`` and clipped to [0, 1] (module docstring; zeros in
    empty slots)."""
    out = np.zeros(sim.present.shape + (len(EXIT_FEATURES),))
    for col, (speed, heading) in enumerate(((sim.speed_mps, sim.heading_deg),
                                            (sim.desired_speed_mps, sim.desired_heading_deg))):
        t = exit_time_s(sim.x_m, sim.y_m, speed, heading, air.radius_m)
        out[..., col] = np.clip(t / lookahead_s, 0.0, 1.0)
    return np.where(sim.present[..., None], out, 0.0)


def exit_time_s(x_m, y_m, speed_mps, heading_deg, radius_m: float) -> np.ndarray:
    """Seconds until a point at ``(x_m, y_m)`` flying straight at ``speed_mps`` on
    ``heading_deg`` crosses the circle of ``radius_m`` (+inf at zero speed; the observation's
    velocity convention, :func:`kinematics.horizontal_velocity`); any shape."""
    vx, vy = horizontal_velocity(speed_mps, heading_deg)
    return circle_exit_time_s(x_m, y_m, vx, vy, radius_m)


class PresentView:
    """The state that the pairwise observation code (:func:`cpa_blocks`,
    :func:`goal_cpa_blocks`, :func:`dense_intruder_features`) reads, for the present aircraft
    of some airspaces of ``sim`` only, in the present-first layout ``slots`` (one group of
    :func:`marl_atc.sim.compact.present_groups`).

    Each state array (``x_m``, ``speed_mps``, ``desired_alt_m``, ...) is ``sim``'s gathered to
    ``[B_g, P]`` on first access; ``present`` is ``slots.valid`` and ``hdist_m``
    ``[B_g, P, P]`` is computed from the positions with the core's dense formula
    (``pairs.dense_hdist``: +inf unless both entries hold present aircraft), so every pair's
    numbers are those of ``sim``.
    """

    _STATE = frozenset(("x_m", "y_m", "z_m", "vz_mps", "speed_mps", "heading_deg",
                        "desired_speed_mps", "desired_heading_deg", "desired_alt_m"))

    def __init__(self, sim, slots: PresentSlots):
        self._sim = sim
        self.slots = slots
        self.present = slots.valid

    def __getattr__(self, name: str) -> np.ndarray:
        # Only reached for attributes not set yet: gather a state array once, then keep it.
        if name not in PresentView._STATE:
            raise AttributeError(f"{type(self).__name__} has no attribute {name!r}")
        value = vars(self)[name] = self.slots.gather(getattr(self._sim, name))
        return value

    @cached_property
    def hdist_m(self) -> np.ndarray:
        """``[B, P, P]`` horizontal distance of each pair of present aircraft (+inf
        otherwise and on the diagonal)."""
        return dense_hdist(self.x_m, self.y_m, self.present)


def dense_summary_features(sim, air: AirspaceConfig, blocks: PairBlocks,
                           names: tuple[str, ...] = SUMMARY_FEATURES) -> np.ndarray:
    """:func:`summary_features` on every slot pair ``[B, M, M]`` of ``sim`` (``sim`` may be a
    :class:`PresentView`), the columns ``names`` only (a subset of ``SUMMARY_FEATURES +
    RULE_SUMMARY_FEATURES``, in any order): each reads only the CPA blocks it needs (``blocks``
    computes them on first use)."""
    c = CPA_MISS_CLIP
    other = sim.present[:, :, None] & sim.present[:, None, :]
    np.einsum("bii->bi", other)[...] = False

    def home(in_sector=False):
        t_g, g_h, g_z = blocks.goal
        close = np.maximum(g_h / air.c2_radius_m, np.abs(g_z) / air.c2_half_height_m)
        pairs = other
        if in_sector:
            own_exit_s = exit_time_s(sim.x_m, sim.y_m, sim.desired_speed_mps,
                                     sim.desired_heading_deg, air.radius_m)
            pairs = other & (t_g < own_exit_s[..., None])
        return np.clip(np.where(pairs, close, c).min(axis=-1, initial=c), 0.0, c)

    def converging():
        t_cpa, miss_h, _, _ = blocks.cpa
        conv = np.where(other & (t_cpa > 0.0), miss_h / air.c2_radius_m, c)
        return np.clip(conv.min(axis=-1, initial=c), 0.0, c)

    def n_predicted():
        return np.minimum(np.count_nonzero(other & blocks.cpa[3], axis=-1) / 4.0, 1.0)

    column = {"home_closeness": home, "converging_miss_h": converging,
              "n_predicted": n_predicted,
              "home_closeness_in_sector": lambda: home(in_sector=True)}
    unknown = set(names) - column.keys()
    if unknown:
        raise ValueError(f"unknown summary feature(s) {sorted(unknown)}; known: {list(column)}")
    out = np.stack([column[n]() for n in names], axis=-1)
    return np.where(sim.present[..., None], out, 0.0)


def summary_features(sim, air: AirspaceConfig, lookahead_s: float = CPA_LOOKAHEAD_S,
                     names: tuple[str, ...] = SUMMARY_FEATURES,
                     picture: SurveillancePicture | None = None) -> np.ndarray:
    """``[B, M, len(names)]`` own summaries over all present intruders (module docstring; zeros
    in empty slots; default all 3), computed on the present aircraft only (as
    :func:`intruder_features`).  ``picture`` (optional): the surveillance noise drawn for this
    state; the summaries are then those of the observed picture (:class:`ObservedPairs`, as in
    a noisy observation).  None: the truth."""
    out = np.zeros(sim.present.shape + (len(names),))
    for group in present_groups(sim.present):
        view = PresentView(sim, group)
        if picture is None:
            blocks = PairBlocks(view, air, lookahead_s)
        else:
            blocks = ObservedPairs(view, air, lookahead_s, group.gather(picture.error),
                                   None if picture.dropped is None
                                   else group.gather_pairs(picture.dropped))
        group.scatter_into(out, dense_summary_features(view, air, blocks, names))
    return out


def intruder_features(sim, air: AirspaceConfig, k: int, kind: str = "basic",
                      lookahead_s: float = CPA_LOOKAHEAD_S, out: np.ndarray | None = None
                      ) -> np.ndarray:
    """``[B, M, K·F]`` features of each aircraft's K intruders (F = 7; 10 for ``"cpa"``; 12 for
    ``"cpa_goal"``), zeros in empty slots.

    Computed on the present aircraft only, airspaces of similar counts together
    (:class:`PresentView`: pairwise blocks ``[B_g, P, P]`` instead of ``[B, M, M]``) and
    scattered back; bit for bit :func:`dense_intruder_features` of ``sim``, since airspaces
    are independent, an empty slot neither has intruders nor is one and the present-first
    layout keeps the slot order that breaks ties (``tests/test_observation.py``).

    ``out`` (optional): a zero ``[B, M, K·F]`` array (any float dtype) the features are written
    into and returned; default a new float64 one."""
    b, m = sim.present.shape
    if out is None:
        out = np.zeros((b, m, k * len(intruder_feature_names(kind))))
    if k == 0:
        return out
    shared = getattr(sim, "present_cpa", None)
    if kind != "basic" and shared is not None:
        # The core's CPA of the present pairs (BatchedAirspace.present_cpa), which its
        # reward terms may already have computed for this state: the same numbers.
        for cpa in shared(lookahead_s):
            cpa.view.slots.scatter_into(out, dense_intruder_features(
                cpa.view, air, k, kind, lookahead_s, cpa=cpa[1:]))
    else:
        for group in present_groups(sim.present):
            group.scatter_into(out, dense_intruder_features(PresentView(sim, group), air, k,
                                                            kind, lookahead_s))
    return out


def dense_intruder_features(sim, air: AirspaceConfig, k: int, kind: str = "basic",
                            lookahead_s: float = CPA_LOOKAHEAD_S, cpa: tuple | None = None
                            ) -> np.ndarray:
    """:func:`intruder_features` on every slot pair ``[B, M, M]`` of ``sim`` (the reference
    that the compact path is checked against; ``sim`` may be a :class:`PresentView`).  The
    aircraft with a finite ``sim.hdist_m`` to each other are intruders of each other.
    ``cpa`` (optional): ``cpa_blocks(sim, air, lookahead_s)``, already computed."""
    blocks = PairBlocks(sim, air, lookahead_s)
    if cpa is not None:
        blocks._cpa = cpa
    names = intruder_feature_names(kind)
    b, m = sim.present.shape
    if k == 0:
        return np.zeros((b, m, 0))
    kk = min(k, m - 1) if m > 1 else 0
    out = np.zeros((b, m, k, len(names)))
    if kk > 0:
        hd = sim.hdist_m
        key = hd if kind == "basic" else _threat_key(air, blocks.cpa, hd, lookahead_s)
        order = np.argsort(key, axis=-1, kind="stable")[..., :kk]      # [B, M, kk]
        dist = np.take_along_axis(hd, order, axis=-1)
        valid = np.isfinite(dist)
        cols = _intruder_columns(sim, air, blocks, kind, _Chosen(order), dist, valid)
        block = np.stack(cols, axis=-1)
        out[:, :, :kk] = np.where(valid[..., None], block, 0.0)
    return out.reshape(b, m, k * len(names))


def _threat_key(air: AirspaceConfig, cpa: tuple, hd: np.ndarray, lookahead_s: float
                ) -> np.ndarray:
    """``[B, M, M]`` sort key of the CPA kinds' intruders (ascending = shown first), from the
    ``cpa_blocks`` ``cpa`` and the horizontal distances ``hd`` ``[B, M, M]``."""
    t_cpa, miss_h, miss_z, pred = cpa
    # Three tiers (absent aircraft have hd = inf and stay last): predicted C2 intrusions
    # by time to CPA; other approaching aircraft by how close their CPA comes
    # (max(miss_h/R_C2, |miss_z|/H_C2) >= 1: just-resolved conflicts first, which a
    # resolver must keep watching); then diverging ones by distance.
    closeness = np.minimum(np.maximum(miss_h / air.c2_radius_m,
                                      np.abs(miss_z) / air.c2_half_height_m), 999.0)
    key = np.where(t_cpa > 0.0, closeness, 1000.0 + hd / air.c1_radius_m)
    key = np.where(pred, t_cpa / lookahead_s - 10.0, key)
    return np.where(np.isfinite(hd), key, np.inf)


class _Chosen:
    """The intruders shown to each aircraft: ``order`` ``[B, M, K]``, their slots, nearest or
    most threatening first."""

    def __init__(self, order: np.ndarray) -> None:
        self.order = order
        self.rows = np.arange(order.shape[0])[:, None, None]

    def rel(self, values: np.ndarray) -> np.ndarray:
        """``[B, M, K]``: each chosen intruder's entry of ``values`` ``[B, M]`` minus the own
        aircraft's."""
        return values[self.rows, self.order] - values[..., None]

    def pick(self, block: np.ndarray) -> np.ndarray:
        """``[B, M, K]``: the chosen intruders' entries of the pair block ``block``
        ``[B, M, M]``."""
        return np.take_along_axis(block, self.order, axis=-1)


def _intruder_columns(sim, air: AirspaceConfig, blocks: PairBlocks, kind: str,
                      chosen: _Chosen, dist: np.ndarray, valid: np.ndarray
                      ) -> list[np.ndarray]:
    """The ``intruder_feature_names(kind)`` columns, each ``[B, M, K]``, of the ``chosen``
    intruders (``dist`` their horizontal distance, ``valid`` whether finite, ``[B, M, K]``);
    invalid entries are masked by the caller."""
    vx, vy = horizontal_velocity(sim.speed_mps, sim.heading_deg)
    vmax2 = 2.0 * air.speed_max_mps
    rel = chosen.rel
    cols = [rel(sim.x_m) / air.c1_radius_m, rel(sim.y_m) / air.c1_radius_m,
            rel(sim.z_m) / air.c1_half_height_m, rel(vx) / vmax2, rel(vy) / vmax2,
            np.where(valid, dist, 0.0) / air.c1_radius_m, valid.astype(float)]
    if kind == "basic":
        return cols
    cols += _cpa_columns(air, kind, chosen.pick, blocks)[1]
    if kind == "cpa_goal_body":
        cols += _body_columns(sim, air, chosen, vx, vy, blocks.cpa[0])
    return cols


def _cpa_columns(air: AirspaceConfig, kind: str, pick, blocks
                 ) -> tuple[np.ndarray, list[np.ndarray]]:
    """``(t, columns)``: the chosen intruders' CPA time ``t`` ``[B, M, K]`` (s) and the CPA
    columns of a non-basic ``kind`` (time to CPA / lookahead, miss distances), with the goal
    columns of the ``cpa_goal`` kinds, from the pair blocks of ``blocks`` (a
    :class:`PairBlocks` or the observed picture's :class:`ObservedPairs`: ``cpa``, ``goal``,
    read only when needed, and ``lookahead_s``) through ``pick``."""
    t_cpa, miss_h, miss_z = blocks.cpa[:3]
    lookahead_s = blocks.lookahead_s
    c = CPA_MISS_CLIP
    t = pick(t_cpa)
    cols = [t / lookahead_s, np.clip(pick(miss_h) / air.c2_radius_m, 0.0, c),
            np.clip(pick(miss_z) / air.c2_half_height_m, -c, c)]
    if kind in ("cpa_goal", "cpa_goal_body"):
        _, g_h, g_z = blocks.goal
        cols += [np.clip(pick(g_h) / air.c2_radius_m, 0.0, c),
                 np.clip(pick(g_z) / air.c2_half_height_m, -c, c)]
    return t, cols


def _body_columns(sim, air: AirspaceConfig, chosen: _Chosen, vx: np.ndarray, vy: np.ndarray,
                  t_cpa: np.ndarray) -> list[np.ndarray]:
    """The 6 ``BODY_FEATURES`` columns ``[B, M, K]`` of the ``chosen`` intruders, from the
    velocities ``vx, vy`` ``[B, M]`` and the CPA times ``t_cpa`` ``[B, M, M]``."""
    # unit vectors of the own track (along) and of its right-hand normal (cross)
    h = np.deg2rad(sim.heading_deg)[..., None]
    ux, uy = np.sin(h), np.cos(h)
    dx, dy = chosen.rel(sim.x_m), chosen.rel(sim.y_m)
    dvx, dvy = chosen.rel(vx), chosen.rel(vy)
    t = chosen.pick(t_cpa)
    mx, my = extrapolate(dx, dvx, t), extrapolate(dy, dvy, t)
    return (_heading_frame(dx, dy, ux, uy, air.c1_radius_m)
            + _heading_frame(dvx, dvy, ux, uy, 2.0 * air.speed_max_mps)
            + _heading_frame(mx, my, ux, uy, air.c2_radius_m, CPA_MISS_CLIP))


def _heading_frame(ex: np.ndarray, ey: np.ndarray, ux: np.ndarray, uy: np.ndarray,
                   scale: float, clip: float | None = None) -> list[np.ndarray]:
    """``[along, cross]`` ``[B, M, K]``: the east/north vector ``ex, ey`` in the own frame
    of unit track ``(ux, uy)`` ``[B, M, 1]`` (cross positive to the right), / ``scale``,
    clipped to ``±clip`` when given."""
    a, r = (ex * ux + ey * uy) / scale, (ex * uy - ey * ux) / scale
    return [a, r] if clip is None else [np.clip(a, -clip, clip), np.clip(r, -clip, clip)]


def observations(sim, air: AirspaceConfig, k: int, kind: str = "basic",
                 lookahead_s: float = CPA_LOOKAHEAD_S, departed: np.ndarray | None = None,
                 summary: bool = False, prev_action: bool = False, exit_time: bool = False,
                 command: bool = False, vertical_edge: bool = False,
                 picture: SurveillancePicture | None = None) -> np.ndarray:
    """``[B, M, obs_dim(k, kind, summary, prev_action, exit_time, command, vertical_edge)]``
    float32 observations of every slot (zeros in empty slots).

    ``picture`` (optional): the surveillance noise drawn for this state
    (:func:`draw_surveillance`); the intruder features and summaries are then those of the
    observed picture (:func:`observed_features`), the rest is unchanged.  None: the truth.

    ``departed`` (optional ``[B, M]`` bool): slots whose aircraft just left (the PettingZoo
    face's final observations), observed too: their own features from their final state, no
    intruders, summaries, previous action or exit times, and they are nobody's intruder (they are no
    longer in the airspace)."""
    b, m = sim.present.shape
    # Written into the float32 result directly (the same rounding as a float64 concatenation
    # cast afterwards, without two [B, M, F] float64 copies of mostly empty slots).
    obs = np.zeros((b, m, obs_dim(k, kind, summary, prev_action, exit_time, command,
                                  vertical_edge)), np.float32)
    n_own = len(OWN_FEATURES)
    obs[..., :n_own] = own_features(sim, air, None if departed is None
                                    else sim.present | departed)
    end = n_own + k * len(intruder_feature_names(kind))
    if picture is not None:         # surveillance noise: the intruders as observed
        observed_features(sim, air, k, kind, lookahead_s, picture, obs[..., n_own:end],
                          obs[..., end:end + len(SUMMARY_FEATURES)] if summary else None)
    elif k > 0:
        intruder_features(sim, air, k, kind, lookahead_s, out=obs[..., n_own:end])
    if summary:
        if picture is None:
            obs[..., end:end + len(SUMMARY_FEATURES)] = summary_features(sim, air, lookahead_s)
        end += len(SUMMARY_FEATURES)
    if prev_action:
        obs[..., end:end + len(PREV_ACTION_FEATURES)] = prev_action_features(sim)
        end += len(PREV_ACTION_FEATURES)
    if exit_time:
        obs[..., end:end + len(EXIT_FEATURES)] = exit_time_features(sim, air, lookahead_s)
        end += len(EXIT_FEATURES)
    if command:
        obs[..., end:end + len(COMMAND_FEATURES)] = command_features(sim, air)
        end += len(COMMAND_FEATURES)
    if vertical_edge:
        obs[..., end:] = vertical_edge_features(sim, air, picture)
    return obs


# ---------------------------------------------------------------------------- surveillance noise
#: The components of an aircraft's broadcast error (:class:`SurveillancePicture`), in order.
NOISE_COMPONENTS = ("x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps")


class SurveillanceNoise(NamedTuple):
    """What an observed intruder's state carries (``ObsSpec.noise``, module docstring): σ of
    each horizontal position component (m), of the altitude (m) and of each velocity component
    (east, north, up; m/s), and the probability that an intruder is missing from an aircraft's
    observation."""

    pos_m: float = 0.0
    alt_m: float = 0.0
    vel_mps: float = 0.0
    dropout: float = 0.0

    @property
    def sigmas(self) -> tuple[float, ...]:
        """σ of each of the ``NOISE_COMPONENTS``."""
        return (self.pos_m, self.pos_m, self.alt_m, self.vel_mps, self.vel_mps, self.vel_mps)


@dataclass(frozen=True)
class SurveillancePicture:
    """One draw of :class:`SurveillanceNoise` for one state of a ``[B, M]`` simulator.

    Attributes:
        error: ``[B, M, 6]`` float, each present aircraft's broadcast error
            (``NOISE_COMPONENTS``: east, north, up position, m; east, north, up velocity, m/s),
            seen alike by every receiver; 0 in empty slots and in the components of σ = 0.
        dropped: ``[B, M, M]`` bool, ``dropped[b, i, j]``: aircraft i misses intruder j this
            step (False off the present pairs); None without dropout.
    """

    error: np.ndarray
    dropped: np.ndarray | None


RngArg = np.random.Generator | Sequence[np.random.Generator]


def draw_surveillance(present: np.ndarray, noise: SurveillanceNoise, rng: RngArg
                      ) -> SurveillancePicture:
    """The :class:`SurveillancePicture` of the present aircraft ``present`` ``[B, M]``.

    ``rng``: one ``np.random.Generator`` per airspace (a sequence of B; airspace b draws from
    ``rng[b]`` only, so its picture depends neither on B nor on the other airspaces), or one
    generator for all (the airspaces draw from it in turn).  Airspace b with ``n`` present
    aircraft draws, in this order and nothing when ``n = 0``: ``standard_normal((n, c))`` for
    its aircraft in slot order and the ``c`` components with σ > 0 (in ``NOISE_COMPONENTS``
    order), scaled by σ; then, with ``dropout > 0``, ``random((n, n))`` (observer × intruder),
    a pair missed where it is below ``dropout``."""
    b, m = present.shape
    gens = _per_airspace(rng, b)
    sig = np.array(noise.sigmas)
    on = np.flatnonzero(sig > 0.0)
    error = np.zeros((b, m, len(NOISE_COMPONENTS)))
    dropped = np.zeros((b, m, m), bool) if noise.dropout > 0.0 else None
    for a in range(b):
        idx = np.flatnonzero(present[a])
        if idx.size == 0:
            continue
        if on.size:
            error[a, idx[:, None], on] = gens[a].standard_normal((idx.size, on.size)) * sig[on]
        if dropped is not None:
            dropped[a, idx[:, None], idx] = gens[a].random((idx.size, idx.size)) < noise.dropout
    return SurveillancePicture(error, dropped)


def _per_airspace(rng: RngArg, n_airspaces: int) -> list[np.random.Generator]:
    if isinstance(rng, np.random.Generator):
        return [rng] * n_airspaces
    gens = list(rng) if isinstance(rng, Sequence) else None
    if gens is None or not all(isinstance(g, np.random.Generator) for g in gens):
        raise TypeError(f"the observation noise needs a numpy Generator or a sequence of one per "
                        f"airspace, got {type(rng).__name__}")
    if len(gens) != n_airspaces:
        raise ValueError(f"the observation noise needs one generator per airspace: "
                         f"{n_airspaces}, got {len(gens)}")
    return gens


class ObservedPairs:
    """The pair geometry of the observed picture of ``sim`` (the simulator or a
    :class:`PresentView`), each ``[B, M, M]`` (row i = observer, exact; column j = intruder, as
    broadcast with its ``error`` ``[B, M, 6]``): ``delta`` (dx, dy, dz, dvx, dvy, dvz: the
    intruder's observed minus the own true state), ``seen`` (a present pair, not a self-pair,
    not ``dropped``) and ``hdist_m`` (+inf where not seen).  ``cpa`` and ``goal`` are the
    :class:`PairBlocks` of the picture, with the unseen pairs' misses +inf (invisible to the
    summaries) and no predicted intrusion."""

    def __init__(self, sim, air: AirspaceConfig, lookahead_s: float, error: np.ndarray,
                 dropped: np.ndarray | None) -> None:
        self.sim, self.air, self.lookahead_s = sim, air, lookahead_s
        vx, vy = horizontal_velocity(sim.speed_mps, sim.heading_deg)
        true = (sim.x_m, sim.y_m, sim.z_m, vx, vy, sim.vz_mps)
        self.broadcast = tuple(t + error[..., c] for c, t in enumerate(true))
        self.delta = tuple(pairwise_delta(o, t) for o, t in zip(self.broadcast, true,
                                                                  strict=True))
        seen = sim.present[:, :, None] & sim.present[:, None, :]
        np.einsum("bii->bi", seen)[...] = False
        self.seen = seen if dropped is None else seen & ~dropped
        dx, dy = self.delta[0], self.delta[1]
        self.hdist_m = np.where(self.seen, np.sqrt(dx * dx + dy * dy), np.inf)
        self._cpa = self._goal = None

    @property
    def cpa(self):
        """``(t_cpa_s, miss_h_m, miss_z_m, predicted_c2)`` of the picture (as
        :func:`cpa_blocks`)."""
        if self._cpa is None:
            dx, dy, dz, dvx, dvy, dvz = self.delta
            t, miss_h = horizontal_cpa(dx, dy, dvx, dvy, self.lookahead_s)
            miss_z = extrapolate(dz, dvz, t)
            pred = self.seen & (miss_h < self.air.c2_radius_m) & \
                (np.abs(miss_z) < self.air.c2_half_height_m)
            self._cpa = (t, self._unseen_inf(miss_h), self._unseen_inf(miss_z), pred)
        return self._cpa

    @property
    def goal(self):
        """``(t_cpa_s, miss_h_m, miss_z_m)`` of the picture with the own aircraft on its goal
        (as :func:`goal_cpa_blocks`)."""
        if self._goal is None:
            sim = self.sim
            own_vx, own_vy = horizontal_velocity(sim.desired_speed_mps, sim.desired_heading_deg)
            _, _, z_j, vx_j, vy_j, vz_j = self.broadcast
            t, miss_h = horizontal_cpa(self.delta[0], self.delta[1], pairwise_delta(vx_j, own_vx),
                                       pairwise_delta(vy_j, own_vy), self.lookahead_s)
            miss_z = (extrapolate(z_j[:, None, :], vz_j[:, None, :], t)
                      - sim.desired_alt_m[:, :, None])
            self._goal = (t, self._unseen_inf(miss_h), self._unseen_inf(miss_z))
        return self._goal

    def _unseen_inf(self, block: np.ndarray) -> np.ndarray:
        return np.where(self.seen, block, np.inf)


def observed_features(sim, air: AirspaceConfig, k: int, kind: str, lookahead_s: float,
                      picture: SurveillancePicture, intruders_out: np.ndarray,
                      summary_out: np.ndarray | None = None) -> None:
    """Write the intruder features ``[B, M, K·F]`` of the observed ``picture`` into
    ``intruders_out`` and, when given, the own summaries ``[B, M, 3]`` of it into
    ``summary_out`` (both zero arrays; module docstring), on the present aircraft only (as
    :func:`intruder_features`)."""
    for group in present_groups(sim.present):
        view = PresentView(sim, group)
        pairs = ObservedPairs(view, air, lookahead_s, group.gather(picture.error),
                              None if picture.dropped is None
                              else group.gather_pairs(picture.dropped))
        if k > 0:
            group.scatter_into(intruders_out, dense_observed_intruder_features(
                view, air, k, kind, pairs))
        if summary_out is not None:
            group.scatter_into(summary_out, dense_summary_features(view, air, pairs))


def dense_observed_intruder_features(sim, air: AirspaceConfig, k: int, kind: str,
                                     pairs: ObservedPairs) -> np.ndarray:
    """:func:`dense_intruder_features` of the observed picture ``pairs`` of ``sim``
    (``[B, M, K·F]``): the K seen intruders nearest (or most threatening) as observed, each
    feature clipped to its bound (:func:`intruder_feature_bounds`)."""
    names = intruder_feature_names(kind)
    b, m = sim.present.shape
    kk = min(k, m - 1) if m > 1 else 0
    out = np.zeros((b, m, k, len(names)))
    if kk > 0:
        hd = pairs.hdist_m
        key = hd if kind == "basic" else _threat_key(air, pairs.cpa, hd, pairs.lookahead_s)
        chosen = _Chosen(np.argsort(key, axis=-1, kind="stable")[..., :kk])
        dist = chosen.pick(hd)
        valid = np.isfinite(dist)
        low, high = intruder_feature_bounds(air, kind)
        block = np.clip(np.stack(_observed_columns(sim, air, pairs, kind, chosen, dist, valid),
                                 axis=-1), low, high)
        out[:, :, :kk] = np.where(valid[..., None], block, 0.0)
    return out.reshape(b, m, k * len(names))


def _observed_columns(sim, air: AirspaceConfig, pairs: ObservedPairs, kind: str,
                      chosen: _Chosen, dist: np.ndarray, valid: np.ndarray) -> list[np.ndarray]:
    """:func:`_intruder_columns` of the observed picture ``pairs`` (the same features, from its
    pair blocks instead of the true state)."""
    pick, c = chosen.pick, CPA_MISS_CLIP
    dx, dy, dz, dvx, dvy = (pick(d) for d in pairs.delta[:5])
    vmax2 = 2.0 * air.speed_max_mps
    cols = [dx / air.c1_radius_m, dy / air.c1_radius_m, dz / air.c1_half_height_m,
            dvx / vmax2, dvy / vmax2, np.where(valid, dist, 0.0) / air.c1_radius_m,
            valid.astype(float)]
    if kind == "basic":
        return cols
    t, more = _cpa_columns(air, kind, pick, pairs)
    cols += more
    if kind == "cpa_goal_body":
        h = np.deg2rad(sim.heading_deg)[..., None]
        ux, uy = np.sin(h), np.cos(h)
        mx, my = extrapolate(dx, dvx, t), extrapolate(dy, dvy, t)
        cols += (_heading_frame(dx, dy, ux, uy, air.c1_radius_m)
                 + _heading_frame(dvx, dvy, ux, uy, vmax2)
                 + _heading_frame(mx, my, ux, uy, air.c2_radius_m, c))
    return cols
