"""Angles and pairwise geometry on batched arrays (no loops over aircraft or pairs)."""

from __future__ import annotations

import numpy as np


def wrap_deg_180(angle_deg: np.ndarray) -> np.ndarray:
    """Wrap angles to (-180, 180] degrees."""
    wrapped = np.mod(angle_deg + 180.0, 360.0) - 180.0
    return np.where(wrapped == -180.0, 180.0, wrapped)


def wrap_deg_360(angle_deg: np.ndarray) -> np.ndarray:
    """Wrap angles to [0, 360) degrees."""
    wrapped = np.mod(angle_deg, 360.0)
    return np.where(wrapped >= 360.0, 0.0, wrapped)


def pairwise_delta(values: np.ndarray) -> np.ndarray:
    """``out[..., i, j] = values[..., j] - values[..., i]`` for ``values`` of shape ``[..., M]``."""
    return values[..., None, :] - values[..., :, None]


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
    """State-based closest point of approach within ``[0, lookahead_s]``.

    ``rel_pos``, ``rel_vel``: ``[..., D]``.  Returns ``(t_cpa [...], miss vector [..., D])``.
    """
    vv = np.einsum("...k,...k->...", rel_vel, rel_vel)
    t = -np.einsum("...k,...k->...", rel_pos, rel_vel) / np.where(vv > 0, vv, 1.0)
    t = np.clip(np.where(vv > 0, t, 0.0), 0.0, lookahead_s)
    return t, rel_pos + t[..., None] * rel_vel
