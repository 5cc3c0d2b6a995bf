"""Point-mass flight dynamics of SPEC §1, integrated in closed form over one decision step.

The reference simulator integrates at 0.1 s: speed jumps to its command, heading turns the
shortest way at ≤ 1.5 °/s, altitude moves at a flight-path angle ≤ 7.5° (vertical rate
≤ v·sin 7.5°, speed is the 3-D magnitude), and position advances by the mean of old and new
velocity.  Within a step the heading rate and vertical rate are piecewise constant with at most
one switch each, so the horizontal path is at most three circular arcs/straights whose
displacements have a closed form.  This replaces 50 ticks by a handful of array operations and
matches the literal 0.1 s integrator to well under a metre per step (``tests/test_dynamics.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import AirspaceConfig
from .geometry import wrap_deg_180, wrap_deg_360

N_ACTIONS = 7
ACTION_NAMES = ("no_action", "climb", "descend", "speed_up", "slow_down", "turn_left",
                "turn_right")


def apply_actions(actions: np.ndarray, alt_cmd_m: np.ndarray, speed_cmd_mps: np.ndarray,
                  heading_cmd_deg: np.ndarray, cfg: AirspaceConfig
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Move commanded targets one grid step per action (SPEC §2), clamped to the envelope.

    ``actions``: int ``[...]`` in 0–6 (callers pass 0 for aircraft whose action is ignored).
    Returns the new ``(alt_cmd_m, speed_cmd_mps, heading_cmd_deg)``, each ``[...]``.
    """
    alt = alt_cmd_m + cfg.alt_step_m * ((actions == 1).astype(float) - (actions == 2))
    spd = speed_cmd_mps + cfg.speed_step_mps * ((actions == 3).astype(float) - (actions == 4))
    hdg = heading_cmd_deg + cfg.heading_step_deg * ((actions == 6).astype(float) - (actions == 5))
    return (np.clip(alt, cfg.alt_min_m, cfg.alt_max_m),
            np.clip(spd, cfg.speed_min_mps, cfg.speed_max_mps),
            wrap_deg_360(hdg))


@dataclass
class StepMotion:
    """Per-aircraft motion over one step, enough to evaluate the position at any time in it.

    All arrays ``[...]`` (the aircraft's batch shape).
    """

    turn_dir: np.ndarray        # -1, 0 or +1 (clockwise positive)
    turn_time_s: np.ndarray     # time spent turning, ≤ dt
    climb_dir: np.ndarray       # -1, 0 or +1
    climb_time_s: np.ndarray    # time spent climbing/descending, ≤ dt
    speed_mps: np.ndarray       # 3-D speed (already at its command)
    vz_max_mps: np.ndarray      # vertical rate while climbing
    v_horiz_climb_mps: np.ndarray  # horizontal speed while climbing
    heading0_deg: np.ndarray
    x0_m: np.ndarray
    y0_m: np.ndarray
    z0_m: np.ndarray


def plan_step(x_m: np.ndarray, y_m: np.ndarray, z_m: np.ndarray, heading_deg: np.ndarray,
              alt_cmd_m: np.ndarray, speed_cmd_mps: np.ndarray, heading_cmd_deg: np.ndarray,
              cfg: AirspaceConfig) -> StepMotion:
    """Work out the turn and climb phases of one decision step toward the commands."""
    dt = cfg.decision_dt_s
    dh = wrap_deg_180(heading_cmd_deg - heading_deg)
    turn_time = np.minimum(np.abs(dh) / cfg.max_turn_rate_dps, dt)
    sin_g = np.sin(np.deg2rad(cfg.max_flight_path_angle_deg))
    vz_max = speed_cmd_mps * sin_g
    dz = alt_cmd_m - z_m
    climb_time = np.minimum(np.abs(dz) / vz_max, dt)
    return StepMotion(turn_dir=np.sign(dh), turn_time_s=turn_time, climb_dir=np.sign(dz),
                      climb_time_s=climb_time, speed_mps=speed_cmd_mps, vz_max_mps=vz_max,
                      v_horiz_climb_mps=speed_cmd_mps * np.sqrt(1.0 - sin_g * sin_g),
                      heading0_deg=heading_deg, x0_m=x_m, y0_m=y_m, z0_m=z_m)


def _arc(v_mps, duration_s, heading_deg, rate_dps):
    """East/north displacement flying ``duration_s`` at speed ``v`` from ``heading`` turning at
    ``rate`` (deg/s, signed).  Uses the chord form ``L·sinc(Δ/2)`` so straight flight is exact."""
    half = 0.5 * np.deg2rad(rate_dps * duration_s)
    mid = np.deg2rad(heading_deg) + half
    chord = v_mps * duration_s * np.sinc(half / np.pi)
    return chord * np.sin(mid), chord * np.cos(mid)


def position_at(m: StepMotion, t_s: np.ndarray | float, cfg: AirspaceConfig
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Position and heading at time ``t_s`` into the step.

    ``t_s`` broadcasts against the motion arrays (e.g. ``[..., 1]`` against ``[..., S]`` motions
    expanded).  Returns ``(x_m, y_m, z_m, heading_deg)``.
    """
    rate = m.turn_dir * cfg.max_turn_rate_dps
    t1 = np.minimum(m.turn_time_s, m.climb_time_s)
    t2 = np.maximum(m.turn_time_s, m.climb_time_s)
    x = m.x0_m + 0.0 * t_s
    y = m.y0_m + 0.0 * t_s
    # Three pieces: both phases active, only the longer one, neither.
    for start, end in ((0.0, t1), (t1, t2), (t2, None)):
        mid = 0.5 * (start + end) if end is not None else start + 1.0
        turning = mid < m.turn_time_s if end is not None else False
        climbing = mid < m.climb_time_s if end is not None else False
        seg_end = np.minimum(t_s, end) if end is not None else t_s
        duration = np.maximum(seg_end - start, 0.0)
        v = np.where(climbing, m.v_horiz_climb_mps, m.speed_mps)
        seg_rate = np.where(turning, rate, 0.0)
        h_start = m.heading0_deg + rate * np.minimum(start, m.turn_time_s)
        dx, dy = _arc(v, duration, h_start, seg_rate)
        x = x + dx
        y = y + dy
    z = m.z0_m + m.climb_dir * m.vz_max_mps * np.minimum(t_s, m.climb_time_s)
    heading = wrap_deg_360(m.heading0_deg + rate * np.minimum(t_s, m.turn_time_s))
    return x, y, z, heading


def vertical_rate_at_end(m: StepMotion, cfg: AirspaceConfig) -> np.ndarray:
    """Vertical speed at the end of the step (non-zero only if the climb is unfinished)."""
    return np.where(m.climb_time_s >= cfg.decision_dt_s, m.climb_dir * m.vz_max_mps, 0.0)
