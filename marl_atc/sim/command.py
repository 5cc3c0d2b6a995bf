"""Steps 1–2 of :meth:`~marl_atc.sim.core.BatchedAirspace.step`: the actions become commands,
and the step is flown, into the *next* dynamic state ``nxt`` ``[len(DYN_SLOTS), B, M]`` (a
scratch buffer of the simulator), which the core copies into the state once the step's crashes
are known.

The commands take the action deltas in one pass (``dynamics.apply_actions``, same numbers);
the flight is the closed form of :func:`~marl_atc.sim.dynamics.fly_step` (finished phases land
exactly on their command), or an :class:`~marl_atc.sim.external.ExternalFlight`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .dynamics import (
    StepMotion,
    advance_gusts,
    blow,
    fly_step,
    mod360_inplace,
    wind_mps,
    wind_on,
)
from .layout import (
    CMD,
    CMD_Z_HDG,
    FLOAT_ROW,
    ROW_ALT_CMD,
    ROW_HDG,
    ROW_HDG_CMD,
    ROW_SPD,
    ROW_VZ,
    ROW_Z,
    XY,
    Z_HDG,
)

if TYPE_CHECKING:
    from .config import AirspaceConfig, WorldConfig
    from .constants import StepConstants
    from .crashes import Crashes
    from .external import ExternalFlight
    from .state import SimState

__all__ = ["applied_actions", "command", "fly", "fly_external"]


def applied_actions(s: SimState, given: np.ndarray, acting: np.ndarray,
                    c: StepConstants) -> np.ndarray:
    """Step 1's first half: the actions that take effect this step, int64 ``[B, M]``, from the
    actions ``given`` now (0 where ignored).  Under command latency (``c.delay`` = d > 0) they
    are the ones given d steps ago, from ``s.pending_actions`` (which then takes ``given``:
    a command accepted while the aircraft was controllable is carried out even if it has lost
    control since); a ``noncompliant`` aircraft's are 0.  In the ideal world (d = 0, nobody
    non-compliant) this is ``given`` itself.  If the delay was changed since the last step, every
    queued action keeps its given step and takes effect d steps after it (those already overdue
    are dropped)."""
    d = c.delay
    queue = s.pending_actions
    if queue.shape[0] != d:
        requeued = np.zeros((d, *given.shape), np.int64)
        keep = min(d, queue.shape[0])
        if keep:
            requeued[d - keep:] = queue[queue.shape[0] - keep:]
        s.pending_actions = queue = requeued
    if d:
        applied = np.where(acting, queue[0], 0)
        queue[:-1] = queue[1:]
        queue[-1] = given
    else:
        applied = given
    if np.count_nonzero(s.noncompliant):
        applied = np.where(s.noncompliant, 0, applied)
    return applied


def command(s: SimState, nxt: np.ndarray, live: np.ndarray, c: StepConstants) -> np.ndarray:
    """Step 1: the command rows (``CMD``: speed, alt_cmd, heading_cmd) of ``nxt`` take the
    action deltas of ``live`` int ``[B, M]``, clamped, the heading wrapped to [0, 360);
    returns ``nxt``."""
    cmd = nxt[CMD]
    np.add(s.fbuf[CMD], c.action_delta[:, live], out=cmd)
    np.maximum(cmd, c.cmd_lo, out=cmd)
    np.minimum(cmd, c.cmd_hi, out=cmd)
    hdg_cmd = nxt[ROW_HDG_CMD]
    mod360_inplace(hdg_cmd)                         # wrap_deg_360
    np.copyto(hdg_cmd, c.zero, where=hdg_cmd >= c.c360)
    return nxt


def fly(s: SimState, nxt: np.ndarray, live: np.ndarray, acting: np.ndarray,
        c: StepConstants, air: AirspaceConfig, world: WorldConfig | None = None
        ) -> tuple[StepMotion, np.ndarray, np.ndarray, np.ndarray]:
    """Steps 1–2: :func:`command`, then the closed-form flight of the aircraft ``acting``
    ``[B, M]`` into ``nxt``.  Returns the step's motion (the *air* track) and the end
    positions ``x1, y1, z1`` ``[B, M]`` (the ground track).

    Under the wind of ``world`` (none: ``None`` or all wind fields 0, and then no wind code
    runs) every aircraft's end position adds its airspace's wind displacement ``w·dt``, ``w``
    = the uniform field + the airspace's gust ``s.wind_gust_mps`` at the step's start; then
    the gusts of the running airspaces advance one step (:func:`~.dynamics.advance_gusts`)."""
    command(s, nxt, live, c)
    alt_cmd, hdg_cmd = nxt[ROW_ALT_CMD], nxt[ROW_HDG_CMD]
    motion, x1, y1, z1, h1, vz1 = fly_step(s.x_m, s.y_m, s.z_m, s.heading_deg, alt_cmd,
                                           nxt[ROW_SPD], hdg_cmd, air, active=acting,
                                           xy_m=s.fbuf[XY], out_xy=nxt[XY])
    if z1 is alt_cmd and h1 is hdg_cmd:
        np.copyto(nxt[Z_HDG], nxt[CMD_Z_HDG])     # [z, heading] = [alt_cmd, heading_cmd]
    else:
        np.copyto(nxt[ROW_Z], z1)
        np.copyto(nxt[ROW_HDG], h1)
    np.copyto(nxt[ROW_VZ], vz1)
    if world is not None and wind_on(world):
        # x1, y1 are views of nxt[XY]: they move with it
        blow(nxt[XY], wind_mps(world, s.wind_gust_mps), air.decision_dt_s)
        advance_gusts(world, s.wind_gust_mps, s.rngs, ~s.done, air.decision_dt_s)
    return motion, x1, y1, nxt[ROW_Z]


def fly_external(s: SimState, nxt: np.ndarray, live: np.ndarray, acting: np.ndarray,
                 c: StepConstants, flight: ExternalFlight, face,
                 world: WorldConfig | None = None) -> Crashes | None:
    """Steps 1–3 flown elsewhere: :func:`command`, then the end state of ``flight.fly(face,
    live, acting)`` (``face``: the simulator the flight reads) into ``nxt`` (its speed replaces
    the speed command, see :mod:`~marl_atc.sim.external`); returns its crashes.

    The flight's end positions are its world's: no wind is added to them (a flight that models
    the wind of ``world`` reads it, and the gust ``face.wind_gust_mps`` of the step, from the
    simulator it is handed).  The gusts still advance after the flight, as in :func:`fly`, so
    the gust process runs the same whichever flight flies the step."""
    command(s, nxt, live, c)
    flown = flight.fly(face, live, acting)
    if world is not None and world.wind_gust_std_mps > 0:
        advance_gusts(world, s.wind_gust_mps, s.rngs, ~s.done, c.dt)
    for row, value in ((FLOAT_ROW["x_m"], flown.x_m), (FLOAT_ROW["y_m"], flown.y_m),
                       (ROW_Z, flown.z_m), (ROW_HDG, flown.heading_deg),
                       (ROW_SPD, flown.speed_mps), (ROW_VZ, flown.vz_mps)):
        np.copyto(nxt[row], value, where=acting)
    mod360_inplace(nxt[ROW_HDG])
    return flown.crashes
