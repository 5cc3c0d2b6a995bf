"""Layout of the core's stacked per-slot state buffers: which row holds which quantity.

Per-slot state of :class:`~marl_atc.sim.core.BatchedAirspace` lives in a few stacked buffers,
float ``[len(FLOAT_SLOTS), B, M]``, int64 ``[len(INT_SLOTS), B, M]``, bool
``[len(BOOL_SLOTS), B, M]`` and the pair state bool ``[len(PAIR_SLOTS), B, M, M]``; the public
attributes (``x_m``, ``present``, ``lock``, …) are views of their rows.  Row order matters:
``[x, y, z]`` are gathered together for the pair geometry, ``[z, heading, speed]`` and the
desired values are subtracted in one pass, rows ``speed, alt_cmd, heading_cmd`` take the action
deltas in one pass, ``[z, heading]`` take ``[alt_cmd, heading_cmd]`` in one copy, and the dynamic
state (``DYN_SLOTS``, the first rows) is written back in one ``copyto`` per step.  The code
reaches these row groups only through the named slices below, which :func:`rows` checks when
this module is imported.
"""

from __future__ import annotations

import numpy as np

from .traffic import SPAWN_FIELDS

DYN_SLOTS = ("x_m", "y_m", "z_m", "heading_deg", "speed_mps", "alt_cmd_m", "heading_cmd_deg",
             "vz_mps")
FLOAT_SLOTS = DYN_SLOTS + ("desired_alt_m", "desired_heading_deg", "desired_speed_mps",
                           "entry_time_s", "entry_x_m", "entry_y_m", "entry_z_m",
                           "entry_heading_deg", "entry_speed_mps")
#: float-buffer row of each name
FLOAT_ROW = {name: k for k, name in enumerate(FLOAT_SLOTS)}
# ``last_action``: the action given to the aircraft at the previous decision step (0 for a
# newcomer and while uncontrollable), which an observer may show a policy as memory
# (ObsSpec.prev_action).  It is the controller's choice: under command latency or
# non-compliance (``WorldConfig``) the aircraft may not (yet) fly it.
INT_SLOTS = ("agent_id", "pair_id", "entry_step", "n_actions", "n_conflicts", "crash_with",
             "last_action")
INT_START = {"agent_id": -1, "pair_id": -1, "entry_step": 0, "n_actions": 0, "n_conflicts": 0,
             "crash_with": -1, "last_action": 0}     # value of an empty slot
#: ``[len(INT_SLOTS), 1, 1]``: the int buffer of empty slots, broadcastable over ``[B, M]``
INT_INIT = np.array([INT_START[name] for name in INT_SLOTS], np.int64)[:, None, None]
INT_ROW = {name: k for k, name in enumerate(INT_SLOTS)}
# ``noncompliant``: drawn at entry (``WorldConfig.noncompliant_fraction``), the aircraft ignores
# every command; last, so that the record rows ``records.B_REC`` stay where they are.
BOOL_SLOTS = ("present", "ever_in_c2", "ever_in_partner_c2", "noncompliant")
BOOL_ROW = {name: k for k, name in enumerate(BOOL_SLOTS)}
#: Pair state kept from step to step (cleared for leavers); in_c1/in_c2 are recomputed each step.
PAIR_SLOTS = ("lock", "los_ever", "predicted_ever")


def rows(index: dict[str, int], *names: str, limit: int | None = None) -> slice:
    """The buffer rows of ``names`` (``index``: a name → row map) as one slice, so that a
    one-pass operation on a row group is a view; raises at import time unless the rows are
    contiguous and in the order given (and, with ``limit``, all below it), so reordering a slot
    tuple cannot silently make the step read or write the wrong rows."""
    lo = index[names[0]]
    hi = lo + len(names)
    if [index[n] for n in names] != list(range(lo, hi)) or (limit is not None and hi > limit):
        within = f", within the first {limit}" if limit is not None else ""
        raise AssertionError(f"state rows {names} must be contiguous and in this order{within}")
    return slice(lo, hi)


# The next dynamic state (``BatchedAirspace._next``) has the rows of ``DYN_SLOTS`` only: the
# slices marked "dyn" index it as well as the float buffer, so they must lie within ``DYN``.
N_DYN = len(DYN_SLOTS)
DYN = rows(FLOAT_ROW, *DYN_SLOTS)
if DYN.start != 0:
    raise AssertionError("FLOAT_SLOTS must start with DYN_SLOTS")
XY = rows(FLOAT_ROW, "x_m", "y_m", limit=N_DYN)                            # dyn
XYZ = rows(FLOAT_ROW, "x_m", "y_m", "z_m", limit=N_DYN)                    # dyn
Z_HDG = rows(FLOAT_ROW, "z_m", "heading_deg", limit=N_DYN)                 # dyn
#: rows that take the action deltas (``StepConstants.action_delta``), in this order
CMD_SLOTS = ("speed_mps", "alt_cmd_m", "heading_cmd_deg")
CMD = rows(FLOAT_ROW, *CMD_SLOTS, limit=N_DYN)                             # dyn
CMD_Z_HDG = rows(FLOAT_ROW, "alt_cmd_m", "heading_cmd_deg", limit=N_DYN)   # dyn, as Z_HDG
ROW_Z, ROW_HDG, ROW_SPD = FLOAT_ROW["z_m"], FLOAT_ROW["heading_deg"], FLOAT_ROW["speed_mps"]
ROW_ALT_CMD, ROW_HDG_CMD = FLOAT_ROW["alt_cmd_m"], FLOAT_ROW["heading_cmd_deg"]
ROW_VZ = FLOAT_ROW["vz_mps"]
# The goal diff stack (``BatchedAirspace._diff_stack``): desired − current of (altitude,
# heading, speed), in this order; ``D_ALT`` … index its rows.
GOAL_SLOTS = (("desired_alt_m", "z_m"), ("desired_heading_deg", "heading_deg"),
              ("desired_speed_mps", "speed_mps"))
DESIRED = rows(FLOAT_ROW, *(want for want, _ in GOAL_SLOTS))
ACTUAL = rows(FLOAT_ROW, *(have for _, have in GOAL_SLOTS))
D_ALT, D_HDG, D_SPD = (FLOAT_ROW[have] - ACTUAL.start
                       for have in ("z_m", "heading_deg", "speed_mps"))

# Float-buffer row of each spawn-table column written at entry (entry_time_s is the clock):
# ``float_buffer[SPAWN_DST] = spawn_table[:, SPAWN_SRC].T``.
_SPAWN_ROWS = [(FLOAT_ROW[dst], SPAWN_FIELDS.index(src)) for dst, src in (
    ("x_m", "x_m"), ("y_m", "y_m"), ("z_m", "z_m"), ("speed_mps", "speed_mps"),
    ("heading_deg", "heading_deg"), ("alt_cmd_m", "z_m"), ("heading_cmd_deg", "heading_deg"),
    ("desired_alt_m", "desired_alt_m"), ("desired_speed_mps", "desired_speed_mps"),
    ("desired_heading_deg", "desired_heading_deg"), ("entry_x_m", "x_m"),
    ("entry_y_m", "y_m"), ("entry_z_m", "z_m"), ("entry_heading_deg", "heading_deg"),
    ("entry_speed_mps", "speed_mps"))]
SPAWN_DST = np.array([d for d, _ in _SPAWN_ROWS])
SPAWN_SRC = np.array([s for _, s in _SPAWN_ROWS])
