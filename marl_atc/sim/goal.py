"""Distance of an aircraft from its desired state (model.md §2): at the goal, and how many action
steps away.  Physics-side definitions: the step's goal flags, the correct-exit metric, the
nominal maneuver count and the reward's goal potential all use them."""

from __future__ import annotations

import numpy as np

from .config import AirspaceConfig

__all__ = ["at_goal", "goal_distance_steps"]


def at_goal(z_diff_m: np.ndarray, s_diff_mps: np.ndarray, h_diff_deg: np.ndarray,
            air: AirspaceConfig) -> np.ndarray:
    """True where altitude, speed and heading sit on their desired grid values (model.md §2)."""
    return ((np.abs(z_diff_m) < air.goal_alt_tol_m) & (np.abs(s_diff_mps) < air.goal_speed_tol_mps)
            & (np.abs(h_diff_deg) < air.goal_heading_tol_deg))


def goal_distance_steps(z_diff_m: np.ndarray, s_diff_mps: np.ndarray, h_diff_deg: np.ndarray,
                        air: AirspaceConfig) -> np.ndarray:
    """‖s − goal‖₁ in action steps: |Δz|/100 m + |Δs|/5 m/s + |Δh|/5° (also the nominal
    minimum number of maneuvers)."""
    return (np.abs(z_diff_m) / air.alt_step_m + np.abs(s_diff_mps) / air.speed_step_mps
            + np.abs(h_diff_deg) / air.heading_step_deg)
