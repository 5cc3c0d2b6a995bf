"""Vectorised simulation core: dynamics, traffic, separation, records (no RL-library imports)."""

from .config import AirspaceConfig, SimConfig, TrafficConfig
from .core import BatchedAirspace
from .dynamics import ACTION_NAMES, N_ACTIONS
from .records import OUTCOME_CRASH, OUTCOME_EXIT, OUTCOME_TRUNCATED, RECORD_DTYPE

__all__ = ["ACTION_NAMES", "N_ACTIONS", "OUTCOME_CRASH", "OUTCOME_EXIT", "OUTCOME_TRUNCATED",
           "RECORD_DTYPE", "AirspaceConfig", "BatchedAirspace", "SimConfig",
           "TrafficConfig"]

from .obs_spec import ObsSpec  # noqa: E402
from .observation import obs_dim, observations  # noqa: E402

__all__ += ["ObsSpec", "obs_dim", "observations"]
