"""The PettingZoo face (marl_atc.env): API conformance, agent life cycle, errors, seeding."""

from __future__ import annotations

import csv
import subprocess
import sys
import warnings

import numpy as np
import pettingzoo
import pytest
import yaml
from pettingzoo.test import api_test, parallel_api_test, state_test
from pettingzoo.utils.conversions import parallel_to_aec

import marl_atc
from marl_atc.env import ENV_ID, INFO_KEYS, AirspaceParallelEnv, max_agents, parallel_env
from marl_atc.sim import ObsSpec, SimConfig

# Head-on at the same level, 30 km apart: they enter each other's C2 after ~9 steps and, with
# no action, crash at ~65 s.
HEAD_ON = [
    {"x_m": 0.0, "y_m": -15_000.0, "z_m": 8000.0, "heading_deg": 0.0, "speed_mps": 230.0,
     "desired_alt_m": 8500.0, "desired_speed_mps": 230.0, "desired_heading_deg": 10.0},
    {"x_m": 0.0, "y_m": 15_000.0, "z_m": 8000.0, "heading_deg": 180.0, "speed_mps": 230.0,
     "desired_alt_m": 7000.0, "desired_speed_mps": 240.0, "desired_heading_deg": 180.0},
]


def masked_random(rng: np.random.Generator, infos: dict, agents: list[str]) -> dict[str, int]:
    """A seeded random policy that respects each agent's action mask."""
    return {a: int(rng.choice(np.flatnonzero(infos[a]["action_mask"]))) for a in agents}


def run_episode(env, seed: int, n_steps: int, policy_seed: int = 0):
    """Trajectory of (obs, rewards, terminations, truncations, infos) under masked_random."""
    rng = np.random.default_rng(policy_seed)
    obs, infos = env.reset(seed=seed)
    traj = [(obs, infos)]
    for _ in range(n_steps):
        if not env.agents:
            break
        out = env.step(masked_random(rng, infos, env.agents))
        infos = out[4]
        traj.append(out)
    return traj


def same_trajectory(a, b) -> bool:
    if len(a) != len(b):
        return False
    for step_a, step_b in zip(a, b, strict=True):
        for da, db in zip(step_a, step_b, strict=True):
            if da.keys() != db.keys():
                return False
            for key in da:
                va, vb = da[key], db[key]
                if isinstance(va, dict):
                    if va.keys() != vb.keys() or any(
                            not np.array_equal(va[k], vb[k]) for k in va):
                        return False
                elif not np.array_equal(va, vb):
                    return False
    return True


def _dict_warnings(record) -> list[str]:
    """PettingZoo's parallel_api_test only *warns* about dict-key errors; collect those."""
    return [str(w.message) for w in record
            if "not given" in str(w.message) or "dead last turn" in str(w.message)]


# --------------------------------------------------------------------------- construction
def test_top_level_import_is_light_and_exposes_parallel_env():
    assert marl_atc.__version__ == "0.1.0"
    probe = ("import sys, marl_atc; heavy = {'torch', 'pettingzoo', 'matplotlib'} & "
             "set(sys.modules); assert not heavy, heavy")
    subprocess.run([sys.executable, "-c", probe], check=True)
    # The env itself pulls in neither torch nor matplotlib until something is rendered.
    probe = ("import sys, marl_atc; env = marl_atc.parallel_env(); env.reset(seed=0); "
             "env.step({}); heavy = {'torch', 'matplotlib'} & set(sys.modules); "
             "assert not heavy, heavy")
    subprocess.run([sys.executable, "-c", probe], check=True)
    env = marl_atc.parallel_env()
    assert isinstance(env, pettingzoo.ParallelEnv)
    assert isinstance(env, AirspaceParallelEnv)


def test_registered_with_pettingzoo_registry():
    env = pettingzoo.make("parallel", ENV_ID, density=1.5, traffic="poisson")
    assert isinstance(env, AirspaceParallelEnv)
    assert env.config.traffic.density == 1.5
    # PettingZoo's max_cycles reaches the env as step_limit.
    env = pettingzoo.make("parallel", "marl_atc/Airspace", max_cycles=25)
    assert env.config.traffic.step_limit == 25
    aec = pettingzoo.make("aec", ENV_ID)
    assert isinstance(aec, pettingzoo.AECEnv)
    assert isinstance(marl_atc.env.make(), AirspaceParallelEnv)


def test_flat_overrides_reach_the_sub_configs_and_leave_config_untouched():
    base = SimConfig()
    env = parallel_env(config=base, density=1.5, traffic="poisson", obs=ObsSpec(n_intruders=3),
                       c2_radius_m=9000, gamma=0.9)
    cfg = env.config
    assert (cfg.traffic.mode, cfg.traffic.density, env.obs.n_intruders) == ("poisson", 1.5, 3)
    assert (cfg.airspace.c2_radius_m, env.task.reward.gamma) == (9000.0, 0.9)
    assert not hasattr(cfg, "reward")             # the reward is the task's, not the simulator's
    assert base.traffic.mode == "training"
    assert env.observation_space("aircraft_0").shape == (9 + 7 * 3,)
    # The plain-data form (RLlib's env_config, pettingzoo.make) builds the same spec.
    assert parallel_env(obs={"n_intruders": 3}).obs == env.obs
    assert parallel_env().obs == ObsSpec()
    assert parallel_env(scenario=HEAD_ON).config.traffic.mode == "scenario"


@pytest.mark.parametrize("kwargs, match", [
    ({"densty": 1}, "densty.*density"),
    ({"n_intruders": 2}, r"obs=ObsSpec\(n_intruders="),       # the pre-ObsSpec keyword
    ({"intruder_features": "cpa"}, r"obs=ObsSpec\(intruder_features="),
    ({"obs": {"n_intruder": 2}}, "n_intruder"),
    ({"obs": 2}, "ObsSpec"),
    ({"density": -1.0}, "density"),
    ({"obs": {"n_intruders": -1}}, "n_intruders"),
    ({"obs": {"intruder_features": "fancy"}}, "intruder_features.*fancy"),
    ({"c2_radius_m": 0.0}, "c2_radius_m"),
    ({"c1_radius_m": -5.0}, "c1_radius_m"),
    ({"traffic": "rush_hour"}, "mode"),
    ({"density": "high"}, "density"),
    ({"obs": {"n_intruders": 2.5}}, "n_intruders"),
    ({"traffic": "poisson", "step_limit": 10}, "duration_s"),
    ({"traffic": "training", "scenario": HEAD_ON}, "scenario"),
    ({"render_mode": "ascii"}, "render_mode"),
    ({"scenario": [{"x_m": 0.0}]}, "missing field"),
])
def test_invalid_arguments_raise_clear_errors(kwargs, match):
    with pytest.raises((TypeError, ValueError), match=match):
        parallel_env(**kwargs)


def test_spaces_and_possible_agents():
    env = parallel_env(obs=ObsSpec(n_intruders=2))
    assert env.possible_agents == [f"aircraft_{k}" for k in range(30)]
    obs_space = env.observation_space("aircraft_5")
    assert obs_space.dtype == np.float32 and obs_space.shape == (23,)
    assert env.observation_space("aircraft_7") is obs_space
    assert env.action_space("aircraft_0").n == 7
    assert env.state_space.shape == (30 * 11,)
    with pytest.raises(ValueError, match="aircraft_99"):
        env.observation_space("aircraft_99")
    obs, _ = env.reset(seed=0)
    assert all(obs_space.contains(o) for o in obs.values())
    state = env.state()
    assert env.state_space.contains(state)
    rows = state.reshape(30, 11)
    assert rows[:10, 9].all() and not rows[10:].any()  # aircraft 0–9 present, none later
    assert len(parallel_env(scenario=HEAD_ON).possible_agents) == 2


def test_poisson_cap_bounds_the_queue_and_is_stable():
    env = parallel_env(traffic="poisson", density=1.5, duration_s=7200)
    cap = len(env.possible_agents)
    assert cap == max_agents(env.config) > 0
    for seed in range(3):
        env.reset(seed=seed)
        assert env.sim.queues[0].table.shape[0] <= cap
        assert len(env.possible_agents) == cap
    assert parallel_env(traffic="poisson", density=0.0).possible_agents == []


# --------------------------------------------------------------------------- PettingZoo's own
@pytest.mark.parametrize("kwargs", [{}, {"traffic": "poisson", "duration_s": 3600.0},
                                    {"scenario": HEAD_ON, "obs": ObsSpec(n_intruders=2)}])
def test_parallel_api(kwargs):
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        parallel_api_test(parallel_env(**kwargs), num_cycles=1000)
    assert not _dict_warnings(record)


def test_aec_api():
    api_test(parallel_to_aec(parallel_env(obs=ObsSpec(n_intruders=3))), num_cycles=200)


@pytest.mark.parametrize("kind", ["basic", "cpa", "cpa_goal"])
def test_api_and_state_tests_see_finite_bounds(kind):
    """The observation and state spaces have finite bounds: PettingZoo's api and state tests do
    not warn about infinite ones (and their containment checks pass)."""
    kwargs = {"obs": ObsSpec(n_intruders=3, intruder_features=kind)}
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        api_test(parallel_to_aec(parallel_env(**kwargs)), num_cycles=200)
        state_test(parallel_to_aec(parallel_env(**kwargs)), parallel_env(**kwargs))
    assert not [str(w.message) for w in record if "infinity" in str(w.message)]
    space = parallel_env(**kwargs).observation_space("aircraft_0")
    assert np.isfinite(space.low).all() and np.isfinite(space.high).all()


@pytest.mark.parametrize("kind", ["basic", "cpa", "cpa_goal"])
def test_every_observation_of_a_dense_day_lies_in_the_declared_space(kind):
    """A random-policy hour of 3x Poisson traffic (crowded sectors, conflicts, exits):
    every observation, final ones included, and every state lie inside the declared spaces."""
    env = parallel_env(traffic="poisson", density=3.0, duration_s=3600.0,
                       obs=ObsSpec(n_intruders=4, intruder_features=kind))
    space, state_space = env.observation_space("aircraft_0"), env.state_space
    rng = np.random.default_rng(0)
    obs, infos = env.reset(seed=0)
    seen, n_steps = list(obs.values()), 0
    while env.agents:
        obs, _, _, _, infos = env.step(masked_random(rng, infos, env.agents))
        seen += obs.values()
        assert state_space.contains(env.state())
        n_steps += 1
    assert n_steps >= 700
    seen = np.stack(seen)
    assert seen.dtype == np.float32 and seen.shape[1] == space.shape[0]
    outside = ~((seen >= space.low) & (seen <= space.high))
    assert not outside.any(), f"features outside the bounds: {np.unique(np.nonzero(outside)[1])}"
    assert all(space.contains(o) for o in seen[::97])
    # The day exercises the bounds: final observations past the border, many valid intruders.
    assert np.abs(seen[:, :2]).max() > 1.0
    assert seen[:, 9 + 6].mean() > 0.5                  # the first intruder's "valid" flag


# --------------------------------------------------------------------------- seeding
def test_multi_step_determinism():
    # PettingZoo's parallel_seed_test compares a single step only (docs/model.md §11).
    a = run_episode(parallel_env(obs=ObsSpec(n_intruders=2)), seed=7, n_steps=500)
    b = run_episode(parallel_env(obs=ObsSpec(n_intruders=2)), seed=7, n_steps=500)
    assert len(a) == 501
    assert same_trajectory(a, b)
    # Another seed differs (prefixes suffice: the traffic differs from the reset on).
    c = run_episode(parallel_env(obs=ObsSpec(n_intruders=2)), seed=8, n_steps=50)
    assert not same_trajectory(a[:51], c)
    # Re-seeding a used env reproduces it too.
    env = parallel_env(obs=ObsSpec(n_intruders=2))
    run_episode(env, seed=1, n_steps=50)
    assert same_trajectory(run_episode(env, seed=7, n_steps=150), a[:151])


# --------------------------------------------------------------------------- actions
@pytest.mark.parametrize("value, match", [(7, "7"), (-1, "-1"), (float("nan"), "nan"),
                                          (2.5, "2.5"), ("left", "left"), ([1, 2], "1, 2")])
def test_bad_action_values_raise(value, match):
    env = parallel_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=rf"aircraft_3.*{match}"):
        env.step({"aircraft_3": value})
    assert env.sim_step == 0  # nothing was stepped


def test_unknown_or_departed_agent_raises():
    env = parallel_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="aircarft_1.*aircraft_1"):
        env.step({"aircarft_1": 0})
    with pytest.raises(ValueError, match="aircraft_25.*not entered"):
        env.step({"aircraft_25": 0})
    env = parallel_env(scenario=HEAD_ON)
    env.reset(seed=0)
    while env.agents:
        env.step({})
    with pytest.raises(ValueError, match="aircraft_0.*already left"):
        env.step({"aircraft_0": 0})


def test_missing_action_is_no_action():
    explicit, missing = parallel_env(), parallel_env()
    obs, _ = explicit.reset(seed=3)
    missing.reset(seed=3)
    for _ in range(40):
        out_e = explicit.step(dict.fromkeys(explicit.agents, 0))
        # Half the agents omitted, the other half given None or numpy zeros.
        acts = {a: (None if k % 2 else np.int32(0)) for k, a in enumerate(missing.agents)
                if k % 3}
        out_m = missing.step(acts)
        assert same_trajectory([out_e], [out_m])
    accepted = parallel_env()
    accepted.reset(seed=3)
    accepted.step({a: v for a, v in zip(accepted.agents, [np.int64(1), 2.0, np.array(3)],
                                        strict=False)})


# --------------------------------------------------------------------------- agent life cycle
def test_spawned_agent_appears_in_that_steps_dicts():
    late = dict(HEAD_ON[0], x_m=100_000.0, y_m=0.0, heading_deg=90.0, t_s=50.0)
    env = parallel_env(scenario=[HEAD_ON[0], late])
    env.reset(seed=0)
    assert env.agents == ["aircraft_0"]
    for step in range(1, 11):
        out = env.step({})
        if step < 10:
            assert env.agents == ["aircraft_0"]
    assert env.time_s == 50.0 and env.agents == ["aircraft_0", "aircraft_1"]
    for d in out:
        assert "aircraft_1" in d
    obs, rew, term, trunc, info = out
    assert rew["aircraft_1"] == 0.0 and not term["aircraft_1"] and not trunc["aircraft_1"]
    assert info["aircraft_1"]["x_m"] == 100_000.0


def test_empty_sector_is_skipped_until_the_next_entry():
    # aircraft_0 leaves after one step; aircraft_1 is due at 300 s. The step in which 0 exits
    # also delivers 1, so `while env.agents:` never stops early.
    leaving = dict(HEAD_ON[0], x_m=0.0, y_m=149_900.0, heading_deg=0.0)
    later = dict(HEAD_ON[0], t_s=300.0)
    env = parallel_env(scenario=[leaving, later])
    env.reset(seed=0)
    _, _, term, _, info = env.step({})
    assert term == {"aircraft_0": True, "aircraft_1": False}
    assert env.agents == ["aircraft_1"] and env.time_s == 300.0
    assert info["aircraft_0"]["y_m"] > 150_000.0
    # A late first entry is skipped to at reset.
    env = parallel_env(scenario=[later])
    obs, _ = env.reset(seed=0)
    assert list(obs) == ["aircraft_0"] and env.time_s == 300.0


def test_uncontrollable_aircraft_mask_and_crash_termination():
    env = parallel_env(scenario=HEAD_ON)
    _, infos = env.reset(seed=0)
    for info in infos.values():
        assert set(INFO_KEYS) <= set(info)
        assert info["action_mask"].dtype == np.int8 and info["action_mask"].shape == (7,)
    seen_uncontrollable = False
    while env.agents:
        was_uncontrollable = {a for a in env.agents if not infos[a]["controllable"]}
        alt_before = {a: infos[a]["z_m"] for a in env.agents}
        # Climb (action 1) only where the mask forbids it: ignored, not an error.
        obs, rew, term, trunc, infos = env.step(
            {a: 0 if infos[a]["controllable"] else 1 for a in env.agents})
        for agent, info in infos.items():
            assert set(INFO_KEYS) <= set(info)
            if not term[agent] and not info["controllable"]:
                seen_uncontrollable = True
                assert info["action_mask"].tolist() == [1, 0, 0, 0, 0, 0, 0]
            elif not term[agent]:
                assert info["action_mask"].tolist() == [1] * 7
            if agent in was_uncontrollable and not term[agent]:
                assert rew[agent] == 0.0  # its action was ignored: no reward either
                assert info["z_m"] == alt_before[agent]
    assert seen_uncontrollable
    # Nobody climbed, so the head-on ends in a crash: both terminated, episode over.
    assert term == {"aircraft_0": True, "aircraft_1": True}
    assert not any(trunc.values())
    assert all(r <= -99.0 for r in rew.values())
    assert env.sim.n_crashed[0] == 2 and env.agents == []
    assert env.step({}) == ({}, {}, {}, {}, {})


def test_names_never_revived_and_terminations_remove_agents():
    env = parallel_env(max_total=20)
    rng = np.random.default_rng(0)
    _, infos = env.reset(seed=2)
    finished: set[str] = set()
    seen = set(env.agents)
    while env.agents:
        before = set(env.agents)
        _, _, term, trunc, infos = env.step(masked_random(rng, infos, env.agents))
        assert before <= set(term)
        for agent in term:
            assert agent not in finished
            assert not (term[agent] and trunc[agent])
            if term[agent] or trunc[agent]:
                finished.add(agent)
                assert agent not in env.agents
        seen |= set(term)
        assert not finished & set(env.agents)
    assert seen == finished == set(env.possible_agents)
    assert sorted(int(a.split("_")[1]) for a in seen) == list(range(20))


def test_step_limit_truncates_everyone():
    env = parallel_env(step_limit=30)
    env.reset(seed=0)
    for _ in range(29):
        _, _, term, trunc, _ = env.step({})
        assert not any(trunc.values())
    live = list(env.agents)
    obs, _, term, trunc, _ = env.step({})
    assert live and set(trunc) == set(live)
    assert all(trunc.values()) and not any(term.values())
    assert all(np.any(obs[a] != 0) for a in live)  # bootstrap observations are real
    assert env.agents == [] and env.sim_step == 30


# --------------------------------------------------------------------------- scenarios
def _write_scenarios(tmp_path):
    yaml_path = tmp_path / "head_on.yaml"
    yaml_path.write_text(yaml.safe_dump({"aircraft": HEAD_ON}))
    csv_path = tmp_path / "head_on.csv"
    with csv_path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(HEAD_ON[0]))
        writer.writeheader()
        writer.writerows(HEAD_ON)
    return yaml_path, csv_path


def test_user_scenario_replays_identically_from_list_yaml_and_csv(tmp_path):
    yaml_path, csv_path = _write_scenarios(tmp_path)
    obs = ObsSpec(n_intruders=1)
    trajectories = [run_episode(parallel_env(scenario=src, obs=obs), seed=5, n_steps=200)
                    for src in (HEAD_ON, str(yaml_path), csv_path, HEAD_ON)]
    assert all(same_trajectory(trajectories[0], t) for t in trajectories[1:])
    obs0, info0 = trajectories[0][0]
    assert info0["aircraft_1"]["y_m"] == 15_000.0 and info0["aircraft_1"]["heading_deg"] == 180
    assert info0["aircraft_0"]["pair_id"] == 0 and info0["aircraft_1"]["pair_id"] == 1


# --------------------------------------------------------------------------- the day loop
def test_day_loop_until_agents_empty():
    """The evaluation-day loop (2 h instead of 24 h to stay fast) with masked random actions."""
    env = parallel_env(traffic="poisson", density=1.5, duration_s=7200.0,
                       obs=ObsSpec(n_intruders=2))
    obs_space = env.observation_space(env.possible_agents[0])
    rng = np.random.default_rng(0)
    obs, infos = env.reset(seed=11)
    last = None
    n_steps = 0
    while env.agents:
        last = env.step(masked_random(rng, infos, env.agents))
        obs, _, term, trunc, infos = last
        assert all(obs_space.contains(o) for o in obs.values())
        n_steps += 1
    limit = env.config.step_limit
    assert limit == 1440 and env.sim_step <= limit and n_steps <= env.sim_step
    _, _, term, trunc, _ = last
    if env.sim_step == limit:  # ended at the step limit: whoever still flew is truncated
        flying = [a for a in trunc if not term[a]]
        assert all(trunc[a] for a in flying)
    else:
        assert not any(trunc.values())
    assert env.sim.n_spawned[0] == len(env.sim.finished_records(0)) > 50


def test_pettingzoo_observation_carries_the_previous_action():
    """Memory in the PettingZoo face: with ``obs.prev_action`` the last 7 entries of an
    aircraft's observation are the one-hot of the action it took at the previous step."""
    from marl_atc.sim import ObsSpec

    env = marl_atc.parallel_env(obs=ObsSpec(n_intruders=2, intruder_features="cpa_goal",
                                            summary=True, prev_action=True))
    obs, infos = env.reset(seed=4)
    # one-hot, or all 0 for an aircraft that has not flown a step yet
    assert all(o[-7:].sum() in (0.0, 1.0) for o in obs.values())
    rng = np.random.default_rng(0)
    for _ in range(5):
        acts = {a: int(rng.choice(np.flatnonzero(infos[a]["action_mask"]))) for a in env.agents}
        obs, _, term, trunc, infos = env.step(acts)
        for a, act in acts.items():
            if a in obs and not (term[a] or trunc[a]):
                assert obs[a][-7:].tolist() == [float(k == act) for k in range(7)]


def test_observation_and_action_space_dicts_on_both_views():
    """PettingZoo's ``observation_spaces`` / ``action_spaces`` dicts (read by skrl's wrapper and
    others) hold, for every possible agent, the space its method returns."""
    for env in (parallel_env(), parallel_env(fixed_agents=True, n_slots=4)):
        assert set(env.observation_spaces) == set(env.possible_agents) == set(env.action_spaces)
        for agent in env.possible_agents[:3] + env.possible_agents[-1:]:
            assert env.observation_spaces[agent] == env.observation_space(agent)
            assert env.action_spaces[agent] == env.action_space(agent)
