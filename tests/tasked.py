"""A simulator and a task stepped together, as the faces step them, for the tests of the reward:
``step`` returns the simulator's ``StepResult`` with the task's ``reward`` ``[B, M]`` beside it;
``phi`` is the task's Φ, ``reward_config`` its reward; everything else is the simulator's."""

from __future__ import annotations

import dataclasses

import numpy as np

from marl_atc.sim.core import BatchedAirspace, StepResult
from marl_atc.task import RewardConfig, Task, TaskConfig


@dataclasses.dataclass
class RewardedStep(StepResult):
    """A ``StepResult`` and the task's reward of it."""

    reward: np.ndarray | None = None


class TaskedSim:
    """``sim`` (already reset or not) under the task of ``reward`` (default: the paper's)."""

    def __init__(self, sim: BatchedAirspace, reward: RewardConfig | None = None):
        self.sim = sim
        self.task = Task(TaskConfig(reward=reward if reward is not None else RewardConfig()))
        self.task.sync(sim)

    @property
    def phi(self) -> np.ndarray:
        return self.task.phi

    @property
    def reward_config(self) -> RewardConfig:
        return self.task.reward

    def reset(self, *args, **kwargs) -> np.ndarray:
        spawned = self.sim.reset(*args, **kwargs)
        self.task.sync(self.sim)
        return spawned

    def step(self, actions: np.ndarray, **kwargs) -> RewardedStep:
        self.task.begin_step(self.sim)
        res = self.sim.step(actions, **kwargs)
        reward = self.task.rewards(self.sim, res)
        return RewardedStep(**vars(res), reward=reward)

    def __getattr__(self, name: str):
        return getattr(self.sim, name)
