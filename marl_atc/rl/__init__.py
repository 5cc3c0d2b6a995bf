"""TorchRL environments in the graph layout of :mod:`marl_atc.rl.keys`.

- :class:`AirspaceGraphEnv`: the batched simulator, ``batch_size=[B]``;
- :class:`PettingZooGraphAdapter`: the same layout from any PettingZoo ``ParallelEnv`` whose
  agents come and go (``batch_size=[1]``).
"""

from .adapter import PettingZooGraphAdapter, default_episode_end
from .env import AirspaceGraphEnv, default_max_slots
from .keys import (
    ACTION_KEY,
    ACTION_MASK_KEY,
    ADJ_ALL_KEY,
    ADJ_C1_KEY,
    ADJ_C2_KEY,
    ADJ_KEYS,
    CRASH_EVENTS_KEY,
    DONE_KEY,
    EPISODE_DONE_KEY,
    EPISODE_TERMINATED_KEY,
    EPISODE_TRUNCATED_KEY,
    GROUP,
    MASK_KEY,
    N_AIRCRAFT_KEY,
    OBS_KEY,
    REWARD_KEY,
    TERMINATED_KEY,
    TRUNCATED_KEY,
)

__all__ = [
    "ACTION_KEY", "ACTION_MASK_KEY", "ADJ_ALL_KEY", "ADJ_C1_KEY", "ADJ_C2_KEY", "ADJ_KEYS",
    "CRASH_EVENTS_KEY", "DONE_KEY", "EPISODE_DONE_KEY", "EPISODE_TERMINATED_KEY",
    "EPISODE_TRUNCATED_KEY", "GROUP", "MASK_KEY", "N_AIRCRAFT_KEY", "OBS_KEY", "REWARD_KEY",
    "TERMINATED_KEY", "TRUNCATED_KEY", "AirspaceGraphEnv", "PettingZooGraphAdapter",
    "default_episode_end", "default_max_slots",
]
