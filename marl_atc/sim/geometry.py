"""Angle helpers on batched arrays.  Pair geometry (relative positions and velocities, the
closest point of approach) lives in :mod:`marl_atc.sim.kinematics`."""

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
