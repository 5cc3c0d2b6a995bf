"""The fixed-agent view (marl_atc/env/fixed_agents.py): PettingZoo's API test, TorchRL's own
``PettingZooWrapper``, empty slots, an aircraft's life in a slot, and the episode's end."""

from __future__ import annotations

import warnings

import numpy as np
import pettingzoo
import pytest
from pettingzoo.test import parallel_api_test

import marl_atc
from marl_atc.env import ENV_ID
from marl_atc.env.fixed_agents import (
    ACTIVE_INDEX,
    SLOT_INFO_KEYS,
    FixedAgentParallelEnv,
    default_n_slots,
)


def aircraft(x_m: float, y_m: float, heading_deg: float, t_s: float = 0.0) -> dict:
    """A scenario aircraft at FL~262 and 230 m/s that wants to keep its state."""
    return dict(t_s=t_s, x_m=x_m, y_m=y_m, z_m=8000.0, heading_deg=heading_deg,
                speed_mps=230.0, desired_alt_m=8000.0, desired_speed_mps=230.0,
                desired_heading_deg=heading_deg)


#: 1 km inside the border, flying out: it exits in the first step.
LEAVER = aircraft(149_000.0, 0.0, 90.0)
#: In the centre: flies for ~650 s.
STAYER = aircraft(0.0, 0.0, 0.0)


def masked_random(rng: np.random.Generator, infos: dict, agents: list[str]) -> dict[str, int]:
    return {a: int(rng.choice(np.flatnonzero(infos[a]["action_mask"]))) for a in agents}


# --------------------------------------------------------------------------- the API
@pytest.mark.parametrize("kwargs", [{}, {"scenario": [LEAVER, STAYER,
                                                       aircraft(-100e3, 50e3, 90.0, t_s=60.0)]},
                                    {"traffic": "poisson", "duration_s": 1800.0}],
                         ids=["training", "scenario", "poisson"])
def test_parallel_api_test_passes_without_warnings(kwargs):
    env = marl_atc.parallel_env(fixed_agents=True, **kwargs)
    assert isinstance(env, FixedAgentParallelEnv)
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        parallel_api_test(env, num_cycles=2000)
    messages = [str(w.message) for w in record]
    assert not [m for m in messages if "not given" in m or "dead last turn" in m
                or "No agents present" in m], messages


def test_agents_are_the_constant_slots_until_the_episode_ends():
    env = marl_atc.parallel_env(fixed_agents=True, step_limit=200)
    n = default_n_slots(env.config)
    assert n == 20 and env.possible_agents == [f"slot_{k}" for k in range(n)]
    assert env.agents == []                                  # before reset, as PettingZoo says
    rng = np.random.default_rng(0)
    obs, infos = env.reset(seed=0)
    assert set(obs) == set(infos) == set(env.possible_agents)
    steps = 0
    while env.agents:
        assert env.agents == env.possible_agents
        obs, rewards, terms, truncs, infos = env.step(masked_random(rng, infos, env.agents))
        for d in (obs, rewards, terms, truncs, infos):
            assert set(d) == set(env.possible_agents)
        assert all(set(info) == set(SLOT_INFO_KEYS) for info in infos.values())
        steps += 1
        ended = any(terms.values()) or any(truncs.values())
        assert ended == (env.agents == [])                  # all slots end together
    assert steps == 200 and all(truncs.values()) and not any(terms.values())
    assert env.step({}) == ({}, {}, {}, {}, {})


def test_same_traffic_and_returns_as_the_dynamic_env():
    """Slot k is the core's slot k with fixed slots: the same seed and the same action per
    aircraft give every aircraft the same return as in the dynamic env."""
    def returns(fixed: bool) -> dict[str, float]:
        env = marl_atc.parallel_env(fixed_agents=fixed, step_limit=300)
        _, infos = env.reset(seed=4)
        total: dict[str, float] = {}
        step = 0
        while env.agents:
            names = env.occupants if fixed else {a: a for a in env.agents}
            actions = {a: (int(names[a][len("aircraft_"):]) + step) % 7
                       if names[a] is not None and infos[a]["controllable"] else 0
                       for a in env.agents}
            _, rewards, _, _, infos = env.step(actions)
            for a, r in rewards.items():   # newcomers of the dynamic env get 0: skip them
                if names.get(a) is not None:
                    total[names[a]] = total.get(names[a], 0.0) + r
            step += 1
        return total

    dynamic, fixed = returns(False), returns(True)
    assert dynamic.keys() == fixed.keys() and len(dynamic) > 10
    assert all(dynamic[a] == fixed[a] for a in dynamic)


def test_state_is_the_slots_own_features_and_flags():
    env = marl_atc.parallel_env(fixed_agents=True)
    obs, infos = env.reset(seed=1)
    for _ in range(3):
        obs, _, _, _, infos = env.step({})
    state = env.state().reshape(env.n_slots, -1)
    assert env.state_space.contains(env.state())
    for k, slot in enumerate(env.possible_agents):
        assert np.array_equal(state[k, :9], obs[slot][:9])
        assert state[k, 9] == obs[slot][ACTIVE_INDEX]
        assert state[k, 10] == float(infos[slot]["controllable"])


# --------------------------------------------------------------------------- empty slots
def test_empty_slot_observes_zeros_gets_reward_zero_and_may_only_no_op():
    env = marl_atc.parallel_env(fixed_agents=True)
    obs, infos = env.reset(seed=0)
    empty = [s for s in env.agents if infos[s]["aircraft_id"] < 0]
    full = [s for s in env.agents if infos[s]["aircraft_id"] >= 0]
    assert len(full) == 10 and len(empty) == 10
    for s in empty:
        assert obs[s][ACTIVE_INDEX] == 0 and not obs[s].any()
        assert infos[s]["active"] is False and infos[s]["controllable"] is False
        assert infos[s]["action_mask"].tolist() == [1, 0, 0, 0, 0, 0, 0]
        assert env.observation_space(s).contains(obs[s])
    for s in full:
        assert obs[s][ACTIVE_INDEX] == 1 and infos[s]["active"] and infos[s]["entered"]
        assert infos[s]["action_mask"].sum() == 7
    obs, rewards, _, _, infos = env.step(dict.fromkeys(empty, 6))   # ignored, not an error
    still_empty = [s for s in empty if infos[s]["aircraft_id"] < 0]
    assert still_empty
    assert all(rewards[s] == 0.0 and not obs[s].any() for s in still_empty)
    assert all(infos[s]["action_mask"].tolist() == [1, 0, 0, 0, 0, 0, 0] for s in still_empty)


def test_valid_action_for_an_empty_slot_is_ignored_and_invalid_one_rejected():
    """A valid nonzero action of an empty slot changes nothing (it is ignored, as documented);
    a value outside 0–6 raises ValueError whatever the slot, and nothing is stepped."""
    def trajectory(empty_action: int) -> list[np.ndarray]:
        env = marl_atc.parallel_env(fixed_agents=True, step_limit=40)
        rng = np.random.default_rng(3)
        _, infos = env.reset(seed=2)
        out = []
        while env.agents:
            actions = masked_random(rng, infos, env.agents)
            actions.update({s: empty_action for s in env.agents if not infos[s]["active"]})
            obs, rewards, _, _, infos = env.step(actions)
            out.append(np.stack([obs[s] for s in env.possible_agents]))
            out.append(np.array([rewards[s] for s in env.possible_agents]))
        return out

    assert all(np.array_equal(a, b) for a, b in zip(trajectory(0), trajectory(5), strict=True))
    env = marl_atc.parallel_env(fixed_agents=True)
    _, infos = env.reset(seed=0)
    empty = next(s for s in env.agents if not infos[s]["active"])
    for bad in (7, -1, 2.5, float("nan"), "left"):
        with pytest.raises(ValueError, match=f"invalid action for '{empty}'"):
            env.step({empty: bad})
    assert env.sim_step == 0
    with pytest.raises(ValueError, match="not a live agent.*no such slot.*slot_1"):
        env.step({"slot_1x": 0})
    with pytest.raises(ValueError, match="not a live agent"):
        env.step({"aircraft_0": 0})


# --------------------------------------------------------------------------- an aircraft's life
def test_aircraft_end_keeps_the_slot_alive_and_a_newcomer_starts_a_new_life():
    newcomer = aircraft(-100e3, 50e3, 90.0, t_s=60.0)
    scenario = [LEAVER, STAYER, newcomer]
    env = marl_atc.parallel_env(fixed_agents=True, scenario=scenario)
    dyn = marl_atc.parallel_env(scenario=scenario)
    obs, infos = env.reset(seed=0)
    dyn.reset(seed=0)
    assert env.n_slots == 3 and [i["aircraft_id"] for i in infos.values()] == [0, 1, -1]
    obs, rewards, terms, truncs, infos = env.step({})
    _, d_rewards, d_terms, _, _ = dyn.step({})
    assert d_terms["aircraft_0"]                          # the leaver exited in the dynamic env
    assert not any(terms.values()) and not any(truncs.values()) and env.agents
    assert rewards["slot_0"] == d_rewards["aircraft_0"]   # its last reward, in its slot
    info = infos["slot_0"]
    assert info["ended_aircraft_id"] == 0 and info["ended_terminated"]
    assert not info["ended_truncated"] and info["aircraft_id"] == -1 and not info["active"]
    assert not obs["slot_0"].any()
    assert infos["slot_1"]["ended_aircraft_id"] == -1 and infos["slot_1"]["aircraft_id"] == 1
    # the newcomer enters at 60 s (step 12) into the first free slot: a new life in slot_0
    for step in range(2, 13):
        obs, rewards, _, _, infos = env.step({})
        if step < 12:
            assert not obs["slot_0"].any() and rewards["slot_0"] == 0.0
            assert infos["slot_0"]["ended_aircraft_id"] == -1
    info = infos["slot_0"]
    assert info["entered"] and info["aircraft_id"] == 2 and info["active"]
    assert rewards["slot_0"] == 0.0 and obs["slot_0"][ACTIVE_INDEX] == 1
    assert info["ended_aircraft_id"] == -1 and env.occupants["slot_0"] == "aircraft_2"
    obs, _, _, _, infos = env.step({})
    assert not infos["slot_0"]["entered"] and infos["slot_0"]["aircraft_id"] == 2


def test_skip_ahead_ends_and_starts_a_life_in_the_same_step():
    """The sector empties while an arrival is due later: the env skips to it, and the slot
    reports the leaver's end and the newcomer's first observation in one step."""
    scenario = [LEAVER, aircraft(-100e3, 0.0, 90.0, t_s=300.0)]
    env = marl_atc.parallel_env(fixed_agents=True, scenario=scenario)
    dyn = marl_atc.parallel_env(scenario=scenario)
    env.reset(seed=0)
    dyn.reset(seed=0)
    obs, rewards, terms, truncs, infos = env.step({})
    _, d_rewards, _, _, _ = dyn.step({})
    assert env.time_s == 300.0 and env.agents and not any(terms.values())
    info = infos["slot_0"]
    assert info["ended_aircraft_id"] == 0 and info["ended_terminated"]
    assert info["entered"] and info["aircraft_id"] == 1 and obs["slot_0"][ACTIVE_INDEX] == 1
    # the step's reward is the leaver's last one (a newcomer's first reward is 0)
    assert rewards["slot_0"] == d_rewards["aircraft_0"] != 0.0 == d_rewards["aircraft_1"]


def test_episode_end_terminates_or_truncates_every_slot():
    # nothing left to fly: every slot terminated
    env = marl_atc.parallel_env(fixed_agents=True, scenario=[LEAVER])
    env.reset(seed=0)
    _, _, terms, truncs, infos = env.step({})
    assert env.agents == [] and all(terms.values()) and not any(truncs.values())
    assert infos["slot_0"]["ended_terminated"] and infos["slot_0"]["ended_aircraft_id"] == 0
    # the step limit while an aircraft flies: every slot truncated; the flying aircraft keeps
    # its (complete) observation for bootstrapping
    env = marl_atc.parallel_env(fixed_agents=True, scenario=[LEAVER, STAYER], step_limit=5)
    env.reset(seed=0)
    for _ in range(5):
        obs, _, terms, truncs, infos = env.step({})
    assert env.agents == [] and all(truncs.values()) and not any(terms.values())
    info = infos["slot_1"]
    assert info["ended_truncated"] and not info["ended_terminated"]
    assert info["aircraft_id"] == 1 and obs["slot_1"][ACTIVE_INDEX] == 1


# --------------------------------------------------------------------------- construction
def test_construction_options_and_errors():
    env = marl_atc.parallel_env(fixed_agents=True, n_slots=12, obs={"n_intruders": 2})
    assert env.possible_agents[-1] == "slot_11" and env.sim.n_slots == 12
    assert not env.config.grow_slots
    assert env.observation_space("slot_0").shape == (9 + 2 * 7 + 1,)
    assert isinstance(marl_atc.parallel_env(), marl_atc.env.AirspaceParallelEnv)  # the default
    made = pettingzoo.make("parallel", ENV_ID, fixed_agents=True)
    assert isinstance(made, FixedAgentParallelEnv)
    with pytest.raises(ValueError, match="n_slots"):
        marl_atc.parallel_env(fixed_agents=True, n_slots=1)
    with pytest.raises(TypeError, match="n_slots"):
        marl_atc.parallel_env(fixed_agents=True, grow_slots=True)
    with pytest.raises(TypeError, match="fixed_agents"):
        marl_atc.parallel_env(fixed_agents="yes")
    with pytest.raises(ValueError, match="unknown agent"):
        env.observation_space("aircraft_0")


# --------------------------------------------------------------------------- TorchRL
def test_torchrl_pettingzoo_wrapper_check_env_specs_and_rollout(one_torch_thread):
    torch = pytest.importorskip("torch")
    torchrl_pz = pytest.importorskip("torchrl.envs.libs.pettingzoo")
    from torchrl.envs.utils import check_env_specs

    base = marl_atc.parallel_env(fixed_agents=True, step_limit=30)
    env = torchrl_pz.PettingZooWrapper(env=base, seed=0)
    assert list(env.group_map) == ["slot"] and len(env.group_map["slot"]) == base.n_slots
    check_env_specs(env)
    td = env.rollout(45, break_when_any_done=False)           # crosses one auto-reset
    assert td.batch_size == (45,)
    assert int(td["next", "done"].sum()) == 1
    active = td["slot", "observation"][..., ACTIVE_INDEX] > 0   # [T, N] at the step's start
    actions = td["slot", "action"]
    assert (actions[~active] == 0).all()                        # the mask holds empty slots
    assert (td["next", "slot", "reward"][~active] == 0).all()
    mask = td["slot", "action_mask"]
    assert (mask[~active] == torch.tensor([True] + [False] * 6)).all()
    assert active.any(dim=1).all()

