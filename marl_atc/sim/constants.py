"""Per-config constants of the core's step, prepared once as arrays (:class:`StepConstants`).

A NumPy call with a 0-d array operand skips converting a Python float (≈ 0.3 µs on small
arrays) and a full ``[k, B, M]`` operand skips broadcasting, so the step reads its constants
from here: same values, hence the same results.  :func:`step_constants` rebuilds them when the
config changes (it may be edited in place between steps) or the slots grow.
"""

from __future__ import annotations

import numpy as np

from .config import SimConfig
from .dynamics import N_ACTIONS
from .layout import CMD_SLOTS, GOAL_SLOTS

#: Extra horizontal margin of the neighbour list (:mod:`marl_atc.sim.pairs`) beyond the largest
#: distance a step looks at (C1 or the crash reach).  Aircraft move at most ``speed_max·dt`` per
#: step, so a list stays complete for ``(skin/2)/(speed_max·dt)`` steps (7 at 250 m/s); an
#: airspace's list is also rebuilt when aircraft spawn there or it is reset.
#: Wind (``WorldConfig``) needs no wider skin: a ground speed may exceed ``speed_max``, but the
#: list holds pairs by their *relative* distance, and the wind is uniform over an airspace (the
#: uniform field plus the airspace's one gust vector), so it displaces both aircraft of a pair
#: by the same ``w·dt`` each step: a pair's distance changes per step by at most
#: ``2·speed_max·dt``, with or without wind (exits, the only absolute test, are computed for
#: every aircraft).  A wind that varied in space would need the skin widened by its spread.
NEIGHBOUR_SKIN_M = 20_000.0


class StepConstants:
    """The step's constants for ``cfg`` with ``b`` airspaces × ``m`` slots (``key``: what they
    were built from, see :func:`step_constants`)."""

    def __init__(self, cfg: SimConfig, b: int, m: int, key: tuple):
        air = cfg.airspace
        self.key = key
        a = np.array
        self.zero, self.one, self.inf, self.c360 = a(0.0), a(1.0), a(np.inf), a(360.0)
        self.c1_r, self.c1_h = a(air.c1_radius_m), a(air.c1_half_height_m)
        self.c2_r, self.c2_h = a(air.c2_radius_m), a(air.c2_half_height_m)
        self.radius = a(air.radius_m)
        self.dt = air.decision_dt_s
        self.n_actions = a(N_ACTIONS, np.uint64)
        # crash reach (m): farthest apart a pair can be at a step's start and still crash in it
        self.reach_h = 2.0 * air.speed_max_mps * air.decision_dt_s + air.crash_distance_m
        self.reach_v = 2.0 * air.speed_max_mps * np.sin(np.deg2rad(
            air.max_flight_path_angle_deg)) * air.decision_dt_s + air.crash_distance_m
        self.reach_h0, self.reach_v0 = a(self.reach_h), a(self.reach_v)
        # neighbour list (pairs.neighbours): its radius (m) and its full-rebuild period (steps)
        self.list_radius = max(air.c1_radius_m, self.reach_h) + NEIGHBOUR_SKIN_M
        self.list_steps = max(0, int((0.5 * NEIGHBOUR_SKIN_M - 1.0)
                                     // (air.speed_max_mps * air.decision_dt_s)))

        def rows(values):
            out = np.empty((len(values), b, m))
            out[:] = np.array(values)[:, None, None]
            return out

        # per-action deltas of the rows CMD_SLOTS (the products step·(±1 or 0) of
        # dynamics.apply_actions) and their clamps, per row name
        sign = {"speed_mps": [0, 0, 0, 1, -1, 0, 0], "alt_cmd_m": [0, 1, -1, 0, 0, 0, 0],
                "heading_cmd_deg": [0, 0, 0, 0, 0, -1, 1]}
        step = {"speed_mps": air.speed_step_mps, "alt_cmd_m": air.alt_step_m,
                "heading_cmd_deg": air.heading_step_deg}
        lo = {"speed_mps": air.speed_min_mps, "alt_cmd_m": air.alt_min_m,
              "heading_cmd_deg": -np.inf}
        hi = {"speed_mps": air.speed_max_mps, "alt_cmd_m": air.alt_max_m,
              "heading_cmd_deg": np.inf}
        sign = np.array([sign[n] for n in CMD_SLOTS], float)
        step = np.array([step[n] for n in CMD_SLOTS])
        self.action_delta = step[:, None] * sign         # [3, N_ACTIONS]
        self.cmd_lo = rows([lo[n] for n in CMD_SLOTS])   # [3, B, M]
        self.cmd_hi = rows([hi[n] for n in CMD_SLOTS])
        # rows of the goal diff stack (GOAL_SLOTS: altitude, heading, speed), [3, B, M]
        tol = {"z_m": air.goal_alt_tol_m, "heading_deg": air.goal_heading_tol_deg,
               "speed_mps": air.goal_speed_tol_mps}
        self.goal_tol = rows([tol[have] for _, have in GOAL_SLOTS])
        self.step_limit = cfg.step_limit
        # command latency (WorldConfig.command_delay_steps): rows of SimState.pending_actions
        self.delay = int(cfg.world.command_delay_steps)
        self.inf_bm = np.full(b * m, np.inf)


def step_constants(cfg: SimConfig, b: int, m: int,
                   cached: StepConstants | None) -> StepConstants:
    """``cached`` if it was built from the current values of ``cfg`` for ``m`` slots, else
    fresh :class:`StepConstants` (the key: every airspace and world field, the traffic mode,
    its step limit and duration, and ``m``)."""
    t = cfg.traffic
    key = (tuple(cfg.airspace.__dict__.values()), tuple(cfg.world.__dict__.values()), t.mode,
           t.step_limit, t.duration_s, m)
    if cached is None or cached.key != key:
        cached = StepConstants(cfg, b, m, key)
    return cached
