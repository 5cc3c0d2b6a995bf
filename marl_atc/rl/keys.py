"""TensorDict keys shared by the TorchRL environments, the models and the training code.

Per-slot entries live in the ``"aircraft"`` group, whose batch shape is ``[B, M]`` (airspaces ×
slots); episode-level entries live at the root, batch shape ``[B]``.
"""

from __future__ import annotations

GROUP = "aircraft"

#: ``[B, M, F]`` float32 per-slot observation (zeros in empty slots).
OBS_KEY = (GROUP, "observation")
#: ``[B, M]`` bool: the slot holds an aircraft in this state (the ``valid`` mask for GAE/loss).
MASK_KEY = (GROUP, "mask")
#: ``[B, M, 7]`` bool: allowed actions (all True in empty slots, so a masked categorical is finite).
ACTION_MASK_KEY = (GROUP, "action_mask")
#: ``[B, M]`` int64 action index (no one-hot).
ACTION_KEY = (GROUP, "action")
#: ``[B, M, 1]`` float32, found under ``"next"``.
REWARD_KEY = (GROUP, "reward")
#: ``[B, M, 1]`` bool per-slot ends, found under ``"next"``: done = terminated | truncated.
DONE_KEY = (GROUP, "done")
TERMINATED_KEY = (GROUP, "terminated")
TRUNCATED_KEY = (GROUP, "truncated")
#: ``[B, M, M]`` bool adjacency over present aircraft, no self-loops: all / in C1 / in C2.
ADJ_ALL_KEY = (GROUP, "adj_all")
ADJ_C1_KEY = (GROUP, "adj_c1")
ADJ_C2_KEY = (GROUP, "adj_c2")
ADJ_KEYS = (ADJ_ALL_KEY, ADJ_C1_KEY, ADJ_C2_KEY)

#: ``[B, 1]`` bool episode-level ends of each airspace.
EPISODE_DONE_KEY = "done"
EPISODE_TERMINATED_KEY = "terminated"
EPISODE_TRUNCATED_KEY = "truncated"
#: ``[B, 1]`` int64 extras for logging (not part of the fixed contract).
N_AIRCRAFT_KEY = "n_aircraft"
CRASH_EVENTS_KEY = "crash_events"
