"""Kinematics of straight-line flight on batched arrays: velocity components from the state,
relative positions and velocities of aircraft pairs, and the closest point of approach (CPA).

Every function is plain numpy on arrays of any leading shape (no loops over aircraft or pairs).
Each formula here is the one its callers used before they shared this module, operation for
operation, so the simulator's results are unchanged bit for bit (``tests/test_golden.py``).

**Two velocity conventions** (docs/model.md §1: the state's ``speed_mps`` is the 3-D speed):

* :func:`horizontal_velocity` puts the whole speed on the heading: ``speed·(sin h, cos h)``.
  The observation features (relative velocity, the CPA features), the predicted-separation
  reward terms, the core's IPR prediction and the solvable-limit rule use it.
* :func:`velocity_3d` (with :func:`horizontal_speed`) takes the horizontal component
  ``√(speed² − vz²)·(sin h, cos h)`` and ``vz`` as the vertical one, as BlueSky's state-based
  detector does; the MVP baseline uses it (docs/model.md §9).

The two agree bit for bit whenever ``vz = 0`` (``√(v·v) = |v|`` exactly in IEEE arithmetic),
which is the usual case at a decision instant, since every climb of one action finishes inside
its step; they differ for an aircraft still climbing at the instant.  Results depend on which one
a caller uses, so both stay, each with its callers.

**Two CPA layouts**: :func:`cpa_time_and_distance` solves the CPA in all ``D`` components of
stacked ``[..., D]`` vectors (reductions by ``einsum``; the core's IPR prediction, in 3-D), and
:func:`horizontal_cpa` solves the horizontal CPA from separate east/north component arrays (the
observation's CPA features and reward terms; the vertical miss is then read at that time with
:func:`extrapolate`).  :func:`horizontal_tcpa` is the unclipped time of the latter, which the MVP
detector needs (it looks at CPAs in the past too).  The reductions are not mixed between the
layouts because an ``einsum`` sum and a written-out ``a·b + c·d`` may round differently.
"""

from __future__ import annotations

import numpy as np


# ---------------------------------------------------------------------------- velocities
def horizontal_velocity(speed_mps: np.ndarray, heading_deg: np.ndarray,
                        out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """East and north velocity with the whole speed on the heading: ``speed·sin h``,
    ``speed·cos h`` (m/s), each of the shape of the inputs ``[...]``.

    ``out`` (optional, ``[2, ...]``): written in place (rows east, north) and its rows returned.
    See the module docstring for how this differs from :func:`velocity_3d`."""
    h = np.deg2rad(heading_deg)
    if out is None:
        return speed_mps * np.sin(h), speed_mps * np.cos(h)
    np.multiply(speed_mps, np.sin(h), out=out[0])
    np.multiply(speed_mps, np.cos(h), out=out[1])
    return out[0], out[1]


def horizontal_speed(speed_mps: np.ndarray, vz_mps: np.ndarray) -> np.ndarray:
    """Horizontal component ``√max(speed² − vz², 0)`` (m/s) of a 3-D speed, ``[...]``."""
    return np.sqrt(np.maximum(speed_mps ** 2 - vz_mps ** 2, 0.0))


def circle_exit_time_s(x_m: np.ndarray, y_m: np.ndarray, vx_mps: np.ndarray,
                       vy_mps: np.ndarray, radius_m: float) -> np.ndarray:
    """Seconds until a point at ``(x_m, y_m)`` inside the circle of ``radius_m`` about the
    origin, moving at the horizontal velocity ``(vx_mps, vy_mps)``, crosses it (+inf at rest);
    any shape.

    The later root of |p + v·t| = R: the circle is convex, so a point inside it crosses it
    exactly once for t > 0."""
    pv, v2 = x_m * vx_mps + y_m * vy_mps, vx_mps * vx_mps + vy_mps * vy_mps
    # max(r2, 0): a point on the circle (r2 ≈ −0 by rounding) is leaving now
    root = np.sqrt(pv * pv + v2 * np.maximum(radius_m ** 2 - x_m ** 2 - y_m ** 2, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(v2 > 0.0, (root - pv) / v2, np.inf)


def velocity_3d(speed_mps: np.ndarray, heading_deg: np.ndarray, vz_mps: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """East, north, up velocity (m/s) of a 3-D speed ``speed_mps``: horizontal part
    :func:`horizontal_speed` along the heading, vertical part ``vz_mps``; each ``[...]``.

    See the module docstring for how this differs from :func:`horizontal_velocity`."""
    h = np.deg2rad(heading_deg)
    vh = horizontal_speed(speed_mps, vz_mps)
    return vh * np.sin(h), vh * np.cos(h), vz_mps


# ---------------------------------------------------------------------------- pairs
def pairwise_delta(values: np.ndarray, own: np.ndarray | None = None) -> np.ndarray:
    """Dense relative quantity of every ordered slot pair: ``out[..., i, j] = values[..., j] −
    own[..., i]`` (``own`` defaults to ``values``), for ``values``, ``own`` of shape ``[..., M]``;
    returns ``[..., M, M]`` (row i = own aircraft, column j = the other)."""
    if own is None:
        own = values
    return values[..., None, :] - own[..., :, None]


def pair_delta(values: np.ndarray, i, j) -> np.ndarray:
    """Relative quantity of listed pairs: ``values[..., j] − values[..., i]`` (j relative to i).

    ``i``, ``j``: index arrays ``[P]`` into the last axis of ``values``, or tuples of index
    arrays into its last ``len(i)`` axes (e.g. ``(b, i)`` into ``[B, M]``); returns
    ``[..., P]``."""
    ii = (Ellipsis, *i) if isinstance(i, tuple) else (Ellipsis, i)
    jj = (Ellipsis, *j) if isinstance(j, tuple) else (Ellipsis, j)
    return values[jj] - values[ii]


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


def extrapolate(pos: np.ndarray, vel: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """``pos + t_s·vel``: a (relative) position component flown straight for ``t_s`` seconds;
    broadcast shapes."""
    return pos + t_s * vel


# ---------------------------------------------------------------------------- closest approach
def segment_min_distance(r0: np.ndarray, r1: np.ndarray) -> np.ndarray:
    """Minimum of ``|r0 + u·(r1 - r0)|`` over ``u ∈ [0, 1]``.

    ``r0``, ``r1``: relative positions ``[..., 3]`` at the two ends of an interval in which both
    aircraft move on straight lines.  Returns ``[...]``.
    """
    dr = r1 - r0
    dd = np.einsum("...k,...k->...", dr, dr)
    u = -np.einsum("...k,...k->...", r0, dr) / np.where(dd > 0, dd, 1.0)
    u = np.clip(np.where(dd > 0, u, 0.0), 0.0, 1.0)
    closest = r0 + u[..., None] * dr
    return np.sqrt(np.einsum("...k,...k->...", closest, closest))


def cpa_time_and_distance(rel_pos: np.ndarray, rel_vel: np.ndarray,
                          lookahead_s: float) -> tuple[np.ndarray, np.ndarray]:
    """State-based closest point of approach in all ``D`` components, within
    ``[0, lookahead_s]``.

    ``rel_pos`` (m), ``rel_vel`` (m/s): stacked ``[..., D]``.  Returns ``(t_cpa_s [...],
    miss vector [..., D])``: the time minimising ``|rel_pos + t·rel_vel|``, clipped to the
    lookahead (0 for a CPA in the past or a zero relative velocity), and the relative position
    then.
    """
    vv = np.einsum("...k,...k->...", rel_vel, rel_vel)
    t = -np.einsum("...k,...k->...", rel_pos, rel_vel) / np.where(vv > 0, vv, 1.0)
    t = np.clip(np.where(vv > 0, t, 0.0), 0.0, lookahead_s)
    return t, rel_pos + t[..., None] * rel_vel


def horizontal_tcpa(dx_m: np.ndarray, dy_m: np.ndarray, dvx_mps: np.ndarray,
                    dvy_mps: np.ndarray, min_rel_speed_sq: float = 0.0
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Unclipped time of the horizontal closest approach and the squared relative speed.

    From east/north relative positions ``dx_m``, ``dy_m`` and velocities ``dvx_mps``,
    ``dvy_mps`` (broadcast shapes ``[...]``): ``t = −(d·v)/|v|²`` (s; negative when the CPA is in
    the past), 0 where ``|v|² ≤ min_rel_speed_sq`` (a pair that keeps its distance); and ``|v|²``
    (m²/s²).  Returns ``(t_s [...], vv [...])``."""
    vv = dvx_mps ** 2 + dvy_mps ** 2
    moving = vv > min_rel_speed_sq
    t = -(dx_m * dvx_mps + dy_m * dvy_mps) / np.where(moving, vv, 1.0)
    return np.where(moving, t, 0.0), vv


def horizontal_cpa(dx_m: np.ndarray, dy_m: np.ndarray, dvx_mps: np.ndarray,
                   dvy_mps: np.ndarray, lookahead_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal closest point of approach within ``[0, lookahead_s]``.

    Inputs as :func:`horizontal_tcpa`.  Returns ``(t_cpa_s, miss_h_m)``, each ``[...]``: the
    time of the horizontal CPA clipped to ``[0, lookahead_s]`` (0 for a CPA in the past or a
    zero relative velocity) and the horizontal distance then."""
    t, _ = horizontal_tcpa(dx_m, dy_m, dvx_mps, dvy_mps)
    t = np.clip(t, 0.0, lookahead_s)
    return t, np.hypot(extrapolate(dx_m, dvx_mps, t), extrapolate(dy_m, dvy_mps, t))
