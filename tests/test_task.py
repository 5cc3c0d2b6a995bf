"""The task outside the physics: the reward and the observation over the simulator's state."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from marl_atc.env import parallel_env
from marl_atc.sim import BatchedAirspace, ObsSpec, SimConfig
from marl_atc.task import RewardConfig, Task, TaskConfig


def _fly(sim: BatchedAirspace, task: Task, steps: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        task.begin_step(sim)
        res = sim.step(rng.integers(0, 7, (sim.n_airspaces, sim.n_slots)))
        out.append(task.rewards(sim, res))
        if sim.done.any():
            sim.reset(mask=sim.done)
            task.sync(sim)
    return out


def test_the_simulator_holds_no_reward():
    assert not any(f.name == "reward" for f in dataclasses.fields(SimConfig))
    sim = BatchedAirspace(SimConfig(), 2)
    sim.reset(seed=0)
    res = sim.step(np.zeros((2, sim.n_slots), np.int64))
    assert not hasattr(res, "reward") and not hasattr(sim.state, "phi")


def test_phi_is_a_function_of_the_state():
    """What the task keeps (Φ of the last update) equals Φ recomputed from the state, so a
    task synced on any state continues the same rewards."""
    cfg = SimConfig(initial_slots=2)
    cfg.traffic.mode, cfg.traffic.density = "poisson", 3.0   # slots grow during steps
    sims = [BatchedAirspace(cfg, 2) for _ in range(2)]
    tasks = [Task(TaskConfig(reward=RewardConfig(predicted_conflict_potential=1.0,
                                                 los_penalty=-5.0))) for _ in range(2)]
    for sim, task in zip(sims, tasks, strict=True):
        sim.reset(seed=4)
        task.sync(sim)
    a = _fly(sims[0], tasks[0], 60, 1)
    kept = tasks[0].phi.copy()
    tasks[0].sync(sims[0])
    np.testing.assert_array_equal(tasks[0].phi, kept)
    b = _fly(sims[1], tasks[1], 60, 1)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert sims[0].n_slots > 2


def test_task_state_round_trips():
    sim = BatchedAirspace(SimConfig(), 2)
    sim.reset(seed=1)
    task = Task()
    task.sync(sim)
    _fly(sim, task, 10, 0)
    twin = Task()
    twin.load_state_dict(task.state_dict())
    np.testing.assert_array_equal(twin.phi, task.phi)
    with pytest.raises(ValueError, match="gamma"):
        Task(TaskConfig(reward=RewardConfig(gamma=1.5)))


def test_faces_take_a_task_or_its_parts():
    reward = RewardConfig(goal_reward=2.0, maneuver_penalty=-0.5)
    obs = ObsSpec(n_intruders=2)
    by_task = parallel_env(task=TaskConfig(reward=reward, obs=obs))
    by_parts = parallel_env(obs=obs, goal_reward=2.0, maneuver_penalty=-0.5)
    assert by_task.task.config == by_parts.task.config
    out = []
    for env in (by_task, by_parts):
        env.reset(seed=3)
        rewards = []
        for _ in range(20):
            _, r, _, _, _ = env.step({a: 1 for a in env.agents})
            rewards.append(r)
        out.append(rewards)
    assert out[0] == out[1]
    with pytest.raises(TypeError, match="task="):
        parallel_env(task=TaskConfig(), goal_reward=2.0)
    with pytest.raises(TypeError, match="task="):
        parallel_env(task=TaskConfig(), obs=obs)


def test_torchrl_env_snapshot_carries_the_task():
    from marl_atc.rl import AirspaceGraphEnv

    env = AirspaceGraphEnv(SimConfig(), n_airspaces=2, seed=0,
                           task=TaskConfig(reward=RewardConfig(los_penalty=-3.0)))
    td = env.reset()
    for _ in range(5):
        td["aircraft", "action"] = td["aircraft", "action_mask"].long().argmax(-1) * 0 + 1
        td = env.step(td)["next"]
    snap = env.snapshot()
    assert "task" in snap and snap["task"]["phi"].shape == (2, env.n_slots)
    twin = AirspaceGraphEnv(SimConfig(), n_airspaces=2, seed=9,
                            task=TaskConfig(reward=RewardConfig(los_penalty=-3.0)))
    twin.reset()
    twin.restore(snap)
    np.testing.assert_array_equal(twin.task.phi, env.task.phi)
