"""PettingZooGraphAdapter: generic dynamic-agent envs, and equality with AirspaceGraphEnv."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv
from torchrl.collectors import Collector
from torchrl.envs.utils import check_env_specs, step_mdp

from marl_atc.rl import (
    ACTION_KEY,
    ACTION_MASK_KEY,
    ADJ_KEYS,
    DONE_KEY,
    GROUP,
    MASK_KEY,
    OBS_KEY,
    REWARD_KEY,
    TERMINATED_KEY,
    TRUNCATED_KEY,
    AirspaceGraphEnv,
    PettingZooGraphAdapter,
)
from marl_atc.sim import ObsSpec, SimConfig, TrafficConfig


class WalkersEnv(ParallelEnv):
    """A toy third-party env: walkers on a line enter one per step and leave at |x| >= 3
    (terminated); the episode is truncated after ``limit`` steps.  Walkers at x >= 2 may not
    step right (``infos[agent]["action_mask"]``); reward = -|x|."""

    metadata = {"name": "walkers_v0"}

    def __init__(self, limit: int = 12):
        self.limit = limit
        self.possible_agents = [f"w{k}" for k in range(limit + 2)]
        self.agents: list[str] = []

    def observation_space(self, agent):
        return spaces.Box(-np.inf, np.inf, (2,), np.float32)

    def action_space(self, agent):
        return spaces.Discrete(3)

    def _obs(self, agent):
        return np.array([self.x[agent], self.age[agent]], np.float32)

    def _info(self, agent):
        return {"action_mask": np.array([1, 1, int(self.x[agent] < 2)], np.int8)}

    def _spawn(self):
        name = f"w{self.n}"
        self.n += 1
        self.x[name] = float(self.rng.integers(-1, 2))
        self.age[name] = 0
        self.agents.append(name)
        return name

    def reset(self, seed=None, options=None):
        if seed is not None or not hasattr(self, "rng"):
            self.rng = np.random.default_rng(seed)
        self.t, self.n, self.x, self.age, self.agents = 0, 0, {}, {}, []
        for _ in range(2):
            self._spawn()
        return {a: self._obs(a) for a in self.agents}, {a: self._info(a) for a in self.agents}

    def step(self, actions):
        self.t += 1
        obs, rew, term, trunc, info = {}, {}, {}, {}, {}
        for agent in list(self.agents):
            self.x[agent] += actions.get(agent, 1) - 1
            self.age[agent] += 1
            obs[agent], info[agent] = self._obs(agent), self._info(agent)
            rew[agent] = -abs(self.x[agent])
            term[agent] = abs(self.x[agent]) >= 3
            trunc[agent] = self.t >= self.limit and not term[agent]
        self.agents = [a for a in self.agents if not (term[a] or trunc[a])]
        if self.t < self.limit:
            new = self._spawn()
            obs[new], info[new], rew[new], term[new], trunc[new] = (
                self._obs(new), self._info(new), 0.0, False, False)
        return obs, rew, term, trunc, info


def test_toy_env_specs_and_collector():
    adapter = PettingZooGraphAdapter(WalkersEnv(), max_slots=16, seed=0)
    assert adapter.batch_size == (1,) and adapter.obs_dim == 2 and adapter.n_actions == 3
    check_env_specs(adapter)
    collector = Collector(adapter, policy=None, frames_per_batch=40, total_frames=120)
    ends = 0
    for data in collector:
        ends += int(data["next", "truncated"].sum())
        assert (data[("next", *REWARD_KEY)].squeeze(-1)[~data[MASK_KEY]] == 0).all()
    collector.shutdown()
    assert ends >= 8


def test_toy_env_slots_masks_and_rewards():
    env = WalkersEnv(limit=30)
    adapter = PettingZooGraphAdapter(env, max_slots=16, seed=1)
    td = adapter.reset()
    gen = torch.Generator().manual_seed(0)
    reused = waited = False
    freed_last: set[int] = set()
    for _ in range(30):
        start = dict(adapter.slot_of)
        assert td[MASK_KEY][0].sum() == len(start) == len(env.agents)
        act = torch.randint(0, 3, (1, 16), generator=gen)
        td.set(ACTION_KEY, act)
        xs = {a: env.x[a] for a in start}
        out = adapter.step(td)
        nxt = out["next"]
        freed = set()
        for agent, slot in start.items():
            x_new = xs[agent] + int(act[0, slot]) - 1
            assert nxt[REWARD_KEY][0, slot].item() == pytest.approx(-abs(x_new))
            gone = abs(x_new) >= 3
            assert nxt[TERMINATED_KEY][0, slot].item() == gone
            if gone:
                freed.add(slot)
                assert not nxt[MASK_KEY][0, slot] and (nxt[OBS_KEY][0, slot] == 0).all()
        for agent, slot in adapter.slot_of.items():
            assert nxt[MASK_KEY][0, slot]
            assert nxt[OBS_KEY][0, slot].tolist() == [env.x[agent], env.age[agent]]
            assert nxt[ACTION_MASK_KEY][0, slot, 2].item() == (env.x[agent] < 2)
            if agent not in start:  # newcomer: never in a slot freed in this step
                assert slot not in freed
                assert nxt[REWARD_KEY][0, slot].item() == 0
                waited |= bool(freed)
                reused |= slot in freed_last
        empty = ~nxt[MASK_KEY][0]
        assert nxt[ACTION_MASK_KEY][0][empty].all()
        shown = nxt[MASK_KEY][0]
        expect = shown[:, None] & shown[None, :] & ~torch.eye(16, dtype=torch.bool)
        for key in ADJ_KEYS:  # default: fully connected over shown agents
            assert nxt[key][0].equal(expect)
        freed_last = freed
        if nxt["done"].item():
            assert nxt["truncated"].item() and not nxt["terminated"].item()
            break
        td = step_mdp(out)
    assert waited and reused


# ---------------------------------------------------------------------- against the native env
def _geometric_adjacency(m: int):
    """A_all / A_C1 / A_C2 from the positions in ``infos`` (the core's definitions)."""

    def fn(env, agents, slot_of, infos):
        air = env.config.airspace
        pos = np.zeros((m, 3))
        shown = np.zeros(m, bool)
        for agent in agents:
            info = infos[agent]
            pos[slot_of[agent]] = (info["x_m"], info["y_m"], info["z_m"])
            shown[slot_of[agent]] = True
        hd = np.hypot(*(pos[:, None, k] - pos[None, :, k] for k in (0, 1)))
        dz = np.abs(pos[:, None, 2] - pos[None, :, 2])
        valid = shown[:, None] & shown[None, :]
        np.fill_diagonal(valid, False)
        c1 = valid & (hd < air.c1_radius_m) & (dz < air.c1_half_height_m)
        c2 = valid & (np.maximum(hd / air.c2_radius_m, dz / air.c2_half_height_m) < 1)
        return valid, c1, c2

    return fn


def _ids_native(env: AirspaceGraphEnv) -> np.ndarray:
    return env.sim.agent_id[0].copy()


def _ids_adapter(adapter: PettingZooGraphAdapter) -> np.ndarray:
    ids = np.full(adapter.n_slots, -1)
    for agent, slot in adapter.slot_of.items():
        ids[slot] = int(agent.split("_")[1])
    return ids


def _assert_same(td_n, td_a, ids_n, ids_a, keys, prefix=()):
    """Compare two states agent by agent (slots may differ)."""
    n = int((ids_n >= 0).sum())
    assert n == int((ids_a >= 0).sum())
    order_n = np.argsort(np.where(ids_n < 0, np.iinfo(np.int64).max, ids_n), kind="stable")[:n]
    order_a = np.argsort(np.where(ids_a < 0, np.iinfo(np.int64).max, ids_a), kind="stable")[:n]
    assert (ids_n[order_n] == ids_a[order_a]).all()
    for key in keys:
        xn, xa = td_n[(*prefix, *key)][0].numpy(), td_a[(*prefix, *key)][0].numpy()
        if key in ADJ_KEYS:
            xn, xa = xn[np.ix_(order_n, order_n)], xa[np.ix_(order_a, order_a)]
        else:
            xn, xa = xn[order_n], xa[order_a]
        np.testing.assert_allclose(xn, xa, atol=1e-5, err_msg=str(key))


def test_adapter_specs_on_our_env():
    marl_atc = pytest.importorskip("marl_atc")
    obs = ObsSpec(n_intruders=1)
    adapter = PettingZooGraphAdapter(marl_atc.parallel_env(obs=obs), max_slots=20, seed=0)
    check_env_specs(adapter)
    native = AirspaceGraphEnv(SimConfig(), n_airspaces=1, obs=obs)
    assert native.full_done_spec == adapter.full_done_spec
    assert native.full_action_spec == adapter.full_action_spec
    assert native.full_reward_spec == adapter.full_reward_spec
    assert native.observation_spec[GROUP] == adapter.observation_spec[GROUP]


@pytest.mark.parametrize("traffic,end", [(dict(step_limit=120), "truncated"),
                                         (dict(max_total=4, step_limit=400), "terminated")])
def test_adapter_matches_native_env(traffic, end):
    marl_atc = pytest.importorskip("marl_atc")
    cfg, obs = SimConfig(traffic=TrafficConfig(**traffic)), ObsSpec(n_intruders=2)
    native = AirspaceGraphEnv(cfg, n_airspaces=1, seed=3, obs=obs)
    m = native.n_slots
    adapter = PettingZooGraphAdapter(marl_atc.parallel_env(config=cfg, obs=obs), max_slots=m,
                                     adjacency_fn=_geometric_adjacency(m), seed=3)
    state_keys = [OBS_KEY, MASK_KEY, ACTION_MASK_KEY, *ADJ_KEYS]
    td_n, td_a = native.reset(), adapter.reset()
    _assert_same(td_n, td_a, _ids_native(native), _ids_adapter(adapter), state_keys)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(300):
        ids_n, ids_a = _ids_native(native), _ids_adapter(adapter)
        by_agent = rng.integers(0, 7, 64)  # the same action for the same aircraft
        td_n.set(ACTION_KEY, torch.as_tensor(np.where(ids_n >= 0, by_agent[ids_n], 0))[None])
        td_a.set(ACTION_KEY, torch.as_tensor(np.where(ids_a >= 0, by_agent[ids_a], 0))[None])
        out_n, out_a = native.step(td_n), adapter.step(td_a)
        # Rows refer to the aircraft present at the step's start (ids before the step); the
        # next state must show the same aircraft as well.
        _assert_same(out_n, out_a, ids_n, ids_a, [REWARD_KEY, DONE_KEY, TERMINATED_KEY,
                                                  TRUNCATED_KEY], prefix=("next",))
        _assert_same(out_n, out_a, _ids_native(native), _ids_adapter(adapter), state_keys,
                     prefix=("next",))
        for key in ("done", "terminated", "truncated", "n_aircraft"):
            assert out_n["next", key].equal(out_a["next", key]), key
        td_n, td_a = step_mdp(out_n), step_mdp(out_a)
        if out_n["next", "done"].item():
            assert out_n["next", end].item()
            ends += 1
            td_n, td_a = native.reset(), adapter.reset()
    assert ends >= 1
