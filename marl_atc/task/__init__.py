"""Tasks over the simulator: the reward and the observation settings (no RL-library imports)."""

from .config import RewardConfig, TaskConfig
from .task import Task

__all__ = ["RewardConfig", "Task", "TaskConfig"]
