"""Steps 1–2 of :meth:`~marl_atc.sim.core.BatchedAirspace.step`: the actions become commands,
and the step is flown, into the *next* dynamic state ``nxt`` ``[len(DYN_SLOTS), B, M]`` (a
scratch buffer of the simulator), which the core copies into the state once the step's crashes
are known.

The commands take the action deltas in one pass (``dynamics.apply_actions``, same numbers);
the flight is the closed form of :func:`~marl_atc.sim.dynamics.fly_step` (finished phases land
exactly on their command), or an :class:`~marl_atc.sim.external.ExternalFlight`.  Under the
world's response option (``WorldConfig.response_*``) it is the rate-limited closed form of
:func:`~marl_atc.sim.dynamics.response_fly_step`, and under an acceleration limit the speed
command is kept apart from the flown speed, in ``SimState.speed_cmd_mps``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .dynamics import (
    ResponseMotion,
    StepMotion,
    advance_gusts,
    blow,
    fly_step,
    mod360_inplace,
    response_fly_step,
    response_on,
    speed_rows,
    wind_mps,
    wind_on,
)
from .layout import (
    CMD,
    CMD_SLOTS,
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

__all__ = ["applied_actions", "command", "fly", "fly_external", "sync_speed_commands"]

#: Row of the speed command within the command rows ``CMD``.
_CMD_SPD = CMD_SLOTS.index("speed_mps")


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


def command(s: SimState, nxt: np.ndarray, live: np.ndarray, c: StepConstants,
            speed_cmd_mps: np.ndarray | None = None) -> np.ndarray:
    """Step 1: the command rows (``CMD``: speed, alt_cmd, heading_cmd) of ``nxt`` take the
    action deltas of ``live`` int ``[B, M]``, clamped, the heading wrapped to [0, 360);
    returns ``nxt``.  ``speed_cmd_mps`` ``[B, M]``: the speed commands the deltas move, when
    they are not the speeds themselves (under an acceleration limit)."""
    cmd = nxt[CMD]
    base = s.fbuf[CMD]
    if speed_cmd_mps is not None:
        base = base.copy()
        base[_CMD_SPD] = speed_cmd_mps
    np.add(base, c.action_delta[:, live], out=cmd)
    np.maximum(cmd, c.cmd_lo, out=cmd)
    np.minimum(cmd, c.cmd_hi, out=cmd)
    hdg_cmd = nxt[ROW_HDG_CMD]
    mod360_inplace(hdg_cmd)                         # wrap_deg_360
    np.copyto(hdg_cmd, c.zero, where=hdg_cmd >= c.c360)
    return nxt


def sync_speed_commands(s: SimState, world: WorldConfig | None) -> SimState:
    """Give ``s.speed_cmd_mps`` the rows ``world`` needs (:func:`~.dynamics.speed_rows`) when
    it has others (a config edited between steps, a restored snapshot of another world): a new
    row takes each aircraft's flown speed as its command; when the limit is lifted, each
    aircraft's speed becomes its kept command (it jumps there, as in the ideal world)."""
    want = speed_rows(world)
    if s.speed_rows == want:
        return s
    if want:
        s.speed_cmd_mps = s.speed_mps[None].copy()
    else:
        np.copyto(s.speed_mps, s.speed_cmd_mps[0], where=s.present)
        s.speed_cmd_mps = np.zeros((0, *s.present.shape))
    return s


def fly(s: SimState, nxt: np.ndarray, live: np.ndarray, acting: np.ndarray,
        c: StepConstants, air: AirspaceConfig, world: WorldConfig | None = None
        ) -> tuple[StepMotion | ResponseMotion, np.ndarray, np.ndarray, np.ndarray]:
    """Steps 1–2: :func:`command`, then the closed-form flight of the aircraft ``acting``
    ``[B, M]`` into ``nxt``.  Returns the step's motion (the *air* track) and the end
    positions ``x1, y1, z1`` ``[B, M]`` (the ground track).

    Under the response option of ``world`` (:func:`~.dynamics.response_on`) the flight is
    :func:`~.dynamics.response_fly_step` (:func:`_fly_response`); otherwise no response code
    runs, bit for bit the ideal flight.

    Under the wind of ``world`` (none: ``None`` or all wind fields 0, and then no wind code
    runs) every aircraft's end position adds its airspace's wind displacement ``w·dt``, ``w``
    = the uniform field + the airspace's gust ``s.wind_gust_mps`` at the step's start; then
    the gusts of the running airspaces advance one step (:func:`~.dynamics.advance_gusts`)."""
    if s.speed_cmd_mps.shape[0] != speed_rows(world):
        sync_speed_commands(s, world)
    if response_on(world):
        motion = _fly_response(s, nxt, live, acting, c, air, world)
        x1, y1 = nxt[FLOAT_ROW["x_m"]], nxt[FLOAT_ROW["y_m"]]
    else:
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


def _fly_response(s: SimState, nxt: np.ndarray, live: np.ndarray, acting: np.ndarray,
                  c: StepConstants, air: AirspaceConfig, world: WorldConfig) -> ResponseMotion:
    """Steps 1–2 under the world's response rates, into ``nxt``: the commands (the speed
    command from ``s.speed_cmd_mps`` under an acceleration limit, kept there for the aircraft
    ``acting``), then :func:`~.dynamics.response_fly_step` from the current state; ``nxt``'s
    speed row is the flown speed at the step's end.  Returns the step's motion."""
    limited = s.speed_rows > 0
    command(s, nxt, live, c, s.speed_cmd_mps[0] if limited else None)
    speed_cmd = nxt[ROW_SPD]
    if limited:
        np.copyto(s.speed_cmd_mps[0], speed_cmd, where=acting)
    motion, x1, y1, z1, h1, v1, vz1 = response_fly_step(
        s.x_m, s.y_m, s.z_m, s.heading_deg, s.speed_mps, nxt[ROW_ALT_CMD], speed_cmd,
        nxt[ROW_HDG_CMD], air, world)
    for row, value in ((FLOAT_ROW["x_m"], x1), (FLOAT_ROW["y_m"], y1), (ROW_Z, z1),
                       (ROW_HDG, h1), (ROW_SPD, v1), (ROW_VZ, vz1)):
        np.copyto(nxt[row], value)
    return motion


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
