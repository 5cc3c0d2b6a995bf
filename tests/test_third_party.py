"""Third-party MARL libraries on the PettingZoo env: RLlib's multi-agent PPO (``[rllib]`` extra)
on the dynamic env; TorchRL's multi-agent PPO, Stable-Baselines3 PPO through SuperSuit
(``[sb3]`` extra) and skrl's IPPO (``[skrl]`` extra) on the fixed-agent view.

Each library's test skips where it is not installed.  The env's aircraft enter and leave
mid-episode; RLlib sees it through ``marl_atc.env.rllib.RLlibAirspaceEnv``, TorchRL and SB3
through ``marl_atc.parallel_env(..., fixed_agents=True)``.  Run the slow ones with
``python -m pytest tests/test_third_party.py -m slow -p no:xdist``.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_rllib_adapter_has_spaces_for_late_aircraft():
    """Every possible aircraft has the shared spaces, so RLlib's random actions (sampled from
    ``get_action_space(aid)``) are valid for aircraft that enter after reset too."""
    pytest.importorskip("ray.rllib")
    from marl_atc.env.rllib import make_rllib_env

    env = make_rllib_env({"step_limit": 500})
    inner = env.par_env
    assert env.possible_agents == inner.possible_agents
    late = inner.possible_agents[-1]
    assert env.get_action_space(late) == inner.action_space(late)
    assert env.get_observation_space(late) == inner.observation_space(late)
    env.get_action_space(late).seed(0)  # one space object, shared by all aircraft
    obs, _ = env.reset(seed=3)
    at_reset = set(obs)
    assert env.agents == inner.agents == sorted(at_reset, key=lambda a: int(a.split("_")[1]))
    seen, done = set(at_reset), False
    for _ in range(500):
        actions = {a: env.get_action_space(a).sample() for a in env.agents}
        obs, rewards, terms, truncs, infos = env.step(actions)
        seen |= set(obs)
        assert env.agents == inner.agents
        if terms["__all__"] or truncs["__all__"] or not env.agents:
            done = True
            break
    assert done and not env.agents
    assert seen - at_reset, "no aircraft entered mid-episode"


def _run_script(script: str, *args: str, first: int = 1) -> list[dict[str, float]]:
    """Run ``train/<script>`` and parse its ``iteration k: key=value ...`` lines, numbered from
    ``first``."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    proc = subprocess.run([sys.executable, str(ROOT / "train" / script), *args],
                          capture_output=True, text=True, timeout=600, env=env, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-4000:]
    rows = []
    for line in proc.stdout.splitlines():
        m = re.match(r"iteration (\d+): (.*)", line)
        if m:
            assert int(m.group(1)) == len(rows) + first
            rows.append({k: float(v) for k, v in (kv.split("=") for kv in m.group(2).split())})
    return rows


@pytest.mark.slow
def test_rllib_multi_agent_ppo_trains_on_short_episodes(tmp_path):
    """``train/rllib_ppo.py`` as a user runs it: three PPO iterations, one shared policy (RLlib's
    action-masking module), on 10-minute Poisson episodes (one pair at reset, more pairs
    entering all the time), with the held-out evaluation on 2 days after iteration 2 and at the
    end, written to metrics.json."""
    pytest.importorskip("ray.rllib")
    out = tmp_path / "run"
    rows = _run_script("rllib_ppo.py", "--iterations", "3", "--traffic", "poisson",
                       "--density", "2",
                       "--duration-s", "600", "--train-batch-size", "256",
                       "--minibatch-size", "64", "--num-epochs", "2", "--seed", "0",
                       "--num-cpus", "2", "--reward-scale", "0.1", "--eval-every", "2",
                       "--eval-days", "2", "--out", str(out), first=0)
    assert len(rows) == 4
    before, rows = rows[0], rows[1:]
    for row in rows:
        for key in ("total_loss", "policy_loss", "vf_loss", "entropy"):
            assert math.isfinite(row[key]), (key, row)
    losses = [row["total_loss"] for row in rows]
    assert len(set(losses)) == 3, losses                  # the loss moves between iterations
    last = rows[-1]
    assert last["episodes"] >= 2 and math.isfinite(last["episode_return_mean"])
    assert 0 < last["episode_len_mean"] <= 600 / 5
    # aircraft-steps exceed env-steps (several aircraft per step), and more aircraft names than
    # the pair present at reset were sampled: aircraft entering mid-episode were trained on.
    assert last["aircraft_steps"] > 3 * 256
    assert last["aircraft_names"] > 4
    # the fixed evaluation episode: before training, at --eval-every and at the end only
    assert math.isfinite(before["eval_return"])
    assert [math.isfinite(row["eval_return"]) for row in rows] == [False, True, True]
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["learner"] == "rllib_ppo_mlp" and len(metrics["rows"]) == 4
    evaluation = metrics["evaluation"]
    assert evaluation["seeds"] == [1000, 1001]
    assert [p["iteration"] for p in evaluation["curve"]] == [0, 2, 3]
    assert set(evaluation["methods"]) == {"noop", "random", "nominal", "mvp",
                                          "rllib_ppo_mlp (untrained)", "rllib_ppo_mlp"}
    final = evaluation["methods"]["rllib_ppo_mlp"]
    assert final == {k: v for k, v in evaluation["curve"][-1].items() if k != "iteration"}


def _load_script(name: str):
    """``train/<name>.py`` as a module (the scripts are not a package)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(f"{name}_under_test",
                                                  ROOT / "train" / f"{name}.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    return script


#: 10-minute Poisson days at 2x under the safety reward: the RLlib tests' traffic.
RLLIB_TRAFFIC = ("--traffic", "poisson", "--density", "2", "--duration-s", "600",
                 "--reward", "safety")


def test_rllib_adapter_action_mask_and_reward_scale():
    """``action_mask=True``: each observation is RLlib's action-masking dict (the env's
    observation and its ``infos`` mask as float32), inside the observation space;
    ``reward_scale``: the env's rewards times the scale, trajectories unchanged."""
    pytest.importorskip("ray.rllib")
    import numpy as np

    from marl_atc.env.rllib import MASK_KEY, OBS_KEY, make_rllib_env

    cfg = {"traffic": "poisson", "density": 2.0, "duration_s": 600.0, "los_penalty": -100.0}
    plain = make_rllib_env(cfg)
    masked = make_rllib_env({**cfg, "action_mask": True, "reward_scale": 0.01})
    space = masked.get_observation_space(masked.possible_agents[-1])
    assert set(space.spaces) == {MASK_KEY, OBS_KEY}
    assert space[OBS_KEY] == plain.get_observation_space(plain.possible_agents[-1])
    obs_p, _ = plain.reset(seed=5)
    obs_m, infos = masked.reset(seed=5)
    rng, steps, uncontrollable = np.random.default_rng(0), 0, 0
    while plain.agents:
        assert set(obs_m) == set(obs_p)
        for a, o in obs_m.items():
            assert o[MASK_KEY].dtype == np.float32 and space.contains(o)
            np.testing.assert_array_equal(o[OBS_KEY], obs_p[a])
            np.testing.assert_array_equal(o[MASK_KEY], infos[a]["action_mask"])
            uncontrollable += int(o[MASK_KEY][1:].sum() == 0)
        actions = {a: int(rng.integers(7)) for a in plain.agents}
        obs_p, rew_p, *_ = plain.step(actions)
        obs_m, rew_m, _, _, infos = masked.step(actions)
        assert rew_m == pytest.approx({a: 0.01 * r for a, r in rew_p.items()})
        steps += 1
    assert not masked.agents and steps > 50
    assert uncontrollable > 0, "no uncontrollable aircraft: the mask was never exercised"


@pytest.mark.parametrize("action_mask", [True, False])
def test_rllib_held_out_adapter_flies_the_module_as_the_env_does(action_mask):
    """``train/rllib_ppo.py``'s evaluation: the RLModule's greedy (masked) action, flown through
    the fixed-agent view (``greedy_return``) and through the protocol (``evaluate_module``,
    what ``HeldOut`` calls), earns what the same module earns flown on the RLlib env itself;
    no Ray instance needed (a few seconds)."""
    pytest.importorskip("ray.rllib")
    import dataclasses

    import numpy as np
    import torch
    from ray.rllib.algorithms.ppo.torch.default_ppo_torch_rl_module import (
        DefaultPPOTorchRLModule,
    )
    from ray.rllib.core.columns import Columns

    import marl_atc
    from marl_atc.env.rllib import MASK_KEY, OBS_KEY, make_rllib_env
    from marl_atc.env.train_scripts import greedy_return

    script = _load_script("rllib_ppo")
    flags = [*RLLIB_TRAFFIC, "--hidden", "16", "--eval-days", "1"]
    args = script.parse_args(flags + ([] if action_mask else ["--no-action-mask"]))
    env = make_rllib_env(script.env_config(args))
    agent = env.possible_agents[0]
    spec = script.module_spec(args)
    spec = dataclasses.replace(spec, module_class=spec.module_class or DefaultPPOTorchRLModule,
                               observation_space=env.get_observation_space(agent),
                               action_space=env.get_action_space(agent))
    torch.manual_seed(0)
    module = spec.build()
    seed, total, actions_seen = 1000, 0.0, set()
    obs, _ = env.reset(seed=seed)
    while env.agents:
        names = list(obs)
        if action_mask:
            batch = {OBS_KEY: torch.as_tensor(np.stack([obs[a][OBS_KEY] for a in names])),
                     MASK_KEY: torch.as_tensor(np.stack([obs[a][MASK_KEY] for a in names]))}
        else:
            batch = torch.as_tensor(np.stack([obs[a] for a in names]))
        with torch.no_grad():
            logits = module.forward_inference({Columns.OBS: batch})[Columns.ACTION_DIST_INPUTS]
        acts = logits.argmax(-1).tolist()
        actions_seen |= set(acts)
        obs, rewards, *_ = env.step({a: act for a, act in zip(names, acts, strict=True)
                                     if a in env.agents})
        total += sum(rewards.values())
    eval_env = marl_atc.parallel_env(**script.env_kwargs(args), fixed_agents=True)
    act = script.greedy_act(module, action_mask)
    assert greedy_return(eval_env, act, seed) == pytest.approx(total, rel=1e-9, abs=1e-6)
    row = script.evaluate_module(module, action_mask, eval_env, [seed])
    assert set(row) == {"solved_pct", "los_per_h", "return"}
    assert all(math.isfinite(v) for v in row.values()), row


def test_rllib_script_help_and_bad_input_without_ray():
    """``train/rllib_ppo.py --help`` and its argument errors need no Ray."""
    run = [sys.executable, str(ROOT / "train" / "rllib_ppo.py")]
    proc = subprocess.run([*run, "--help"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0
    for flag in ("--reward", "--eval-every", "--eval-days", "--out", "--lmbda", "--action-mask",
                 "--reward-scale"):
        assert flag in proc.stdout, flag
    for bad, message in ((["--iterations", "0"], "positive integer"),
                         (["--reward-scale", "0"], "--reward-scale must be positive"),
                         (["--eval-every", "-1"], "--eval-every must be 0 or more")):
        proc = subprocess.run([*run, *bad], capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2 and message in proc.stderr, (bad, proc.stderr[-500:])


# ------------------------------------------------------------ fixed-agent view: TorchRL, SB3
#: Two aircraft far apart, each off its desired altitude, speed and heading: no conflicts, so a
#: few PPO iterations visibly learn to steer toward the goal (the training traffic's crashes
#: need far more samples before its returns move).
OFF_GOAL_SCENARIO = """\
- {x_m: -60000, y_m: -60000, z_m: 8000, heading_deg: 90, speed_mps: 230,
   desired_alt_m: 8500, desired_speed_mps: 240, desired_heading_deg: 120}
- {x_m: -60000, y_m: 60000, z_m: 8000, heading_deg: 90, speed_mps: 230,
   desired_alt_m: 7500, desired_speed_mps: 220, desired_heading_deg: 60}
"""
#: Shared flags of the two fixed-view tests: 24-step episodes of the scenario above.
FIXED_VIEW_ARGS = ("--n-slots", "2", "--step-limit", "24", "--lr", "3e-3", "--gamma", "0.9",
                   "--seed", "0")


def _check_learns(rows: list[dict[str, float]], loss_keys: tuple[str, ...]) -> None:
    """Losses finite and moving; the return of the batches the policy collected, and its
    greedy return on the fixed evaluation episode (row 0: before training), both rise."""
    before, trained = rows[0], rows[1:]
    for row in trained:
        for key in loss_keys:
            assert math.isfinite(row[key]), (key, row)
    for key in loss_keys:
        assert len({row[key] for row in trained}) == len(trained), (key, trained)
    collected = [row["reward_per_aircraft_step"] for row in trained]
    assert sum(collected[-3:]) / 3 > collected[0] + 0.01, collected
    assert trained[-1]["eval_return"] > before["eval_return"] + 1.0, (before, trained[-1])


@pytest.mark.slow
def test_torchrl_mappo_learns_on_the_fixed_agent_view(tmp_path):
    """``train/torchrl_mappo.py`` as a user runs it: TorchRL's MAPPO (``PettingZooWrapper``,
    ``MultiAgentMLP``, ``ClipPPOLoss``, GAE, collector) on the fixed-agent view."""
    pytest.importorskip("torchrl.envs.libs.pettingzoo")
    scenario = tmp_path / "off_goal.yaml"
    scenario.write_text(OFF_GOAL_SCENARIO)
    rows = _run_script("torchrl_mappo.py", "--scenario", str(scenario), *FIXED_VIEW_ARGS,
                       "--iterations", "6", "--frames-per-batch", "240",
                       "--minibatch-size", "60", "--num-epochs", "4", "--lmbda", "0.8",
                       first=0)
    assert len(rows) == 7
    _check_learns(rows, ("loss_objective", "loss_critic", "loss_entropy"))
    entropy = [-row["loss_entropy"] for row in rows[1:]]   # entropy_coef * entropy
    assert entropy[-1] < entropy[0], entropy               # the policy sharpens


@pytest.mark.slow
def test_sb3_ppo_through_supersuit_learns_on_the_fixed_agent_view(tmp_path):
    """``train/sb3_ppo.py`` as a user runs it: SB3's PPO on SuperSuit's parameter-sharing vector
    env over the fixed-agent view (``[sb3]`` extra)."""
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("supersuit")
    scenario = tmp_path / "off_goal.yaml"
    scenario.write_text(OFF_GOAL_SCENARIO)
    rows = _run_script("sb3_ppo.py", "--scenario", str(scenario), *FIXED_VIEW_ARGS,
                       "--iterations", "12", "--n-steps", "120", "--batch-size", "60",
                       "--n-epochs", "4", first=0)
    assert len(rows) == 13
    _check_learns(rows, ("loss", "policy_loss", "value_loss", "entropy_loss"))
    assert rows[-1]["entropy_loss"] > rows[1]["entropy_loss"]   # -entropy: the policy sharpens


def test_torchrl_return_scale_divides_by_the_running_return_spread():
    """``--normalize-reward``'s ``ReturnScale``: rewards divided by the spread of the occupied
    slots' discounted returns (not centred), each slot's return restarting after its reset."""
    torch = pytest.importorskip("torch")
    import importlib.util

    spec = importlib.util.spec_from_file_location("torchrl_mappo_under_test",
                                                  ROOT / "train" / "torchrl_mappo.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    scale = script.ReturnScale(gamma=0.5, n_slots=2)
    reward = torch.tensor([[1.0, 7.0], [1.0, 7.0], [1.0, 7.0]])
    active = torch.tensor([[True, False], [True, False], [True, True]])
    reset = torch.tensor([[False, False], [True, False], [False, False]])
    out = scale(reward, active, reset)
    # slot 0: returns 1, 1.5 (then reset), 1; slot 1 counted only at t=2: 7 + 3.5 + 1.75
    seen = torch.tensor([1.0, 1.5, 1.0, 12.25], dtype=torch.float64)
    var = seen.var(unbiased=False).item()
    assert scale.var == pytest.approx(var, rel=1e-3)
    torch.testing.assert_close(out, reward / var ** 0.5, rtol=1e-3, atol=0)


@pytest.mark.slow
def test_skrl_ippo_learns_on_the_fixed_agent_view(tmp_path):
    """``train/skrl_ippo.py`` as a user runs it: skrl's IPPO (``wrap_env(env, "pettingzoo")``,
    ``CategoricalMixin`` policy, ``RandomMemory``) on the fixed-agent view, one policy shared
    by both slots.  Beyond the shared checks, the greedy policy's return on the held-out days
    (the scenario under 3 seeds of observation noise) ends well above the untrained policy's
    and above doing nothing and acting at random on the same days.  Seen (seed 0, skrl 2.1.1):
    untrained -2.41, trained 2.24, no action 0.62, random 0.31 (nominal 26.8: far from
    solved, but learning); 15-45 s on 2 busy cores."""
    pytest.importorskip("skrl")
    scenario = tmp_path / "off_goal.yaml"
    scenario.write_text(OFF_GOAL_SCENARIO)
    out = tmp_path / "run"
    rows = _run_script("skrl_ippo.py", "--scenario", str(scenario), *FIXED_VIEW_ARGS,
                       "--iterations", "20", "--rollouts", "48", "--mini-batches", "4",
                       "--learning-epochs", "8", "--lmbda", "0.8", "--entropy-coef", "0",
                       "--eval-days", "3", "--out", str(out), first=0)
    assert len(rows) == 21
    # --eval-every 0: the fixed episode is flown before training and after the last iteration
    assert all(math.isnan(row["eval_return"]) for row in rows[1:-1])
    _check_learns(rows, ("policy_loss", "value_loss"))
    methods = json.loads((out / "metrics.json").read_text())["evaluation"]["methods"]
    trained, untrained = methods["skrl_ippo_mlp"], methods["skrl_ippo_mlp (untrained)"]
    assert trained["return"] > untrained["return"] + 2.0, methods
    assert trained["return"] > max(methods["noop"]["return"], methods["random"]["return"]) + 0.5, \
        methods


@pytest.mark.parametrize("script", ["torchrl_mappo.py", "sb3_ppo.py", "skrl_ippo.py",
                                    "agilerl_ippo.py", "benchmarl_mappo.py"])
def test_fixed_view_scripts_help_and_bad_input(script):
    """``--help`` works without the extras (AgileRL and BenchMARL, which live in venvs of
    their own, included); a bad flag value is a clear argparse error."""
    run = [sys.executable, str(ROOT / "train" / script)]
    proc = subprocess.run([*run, "--help"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "--scenario" in proc.stdout and "--n-slots" in proc.stdout
    proc = subprocess.run([*run, "--iterations", "0"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2 and "positive integer" in proc.stderr
    proc = subprocess.run([*run, "--scenario", "no/such.yaml"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2 and "no such file" in proc.stderr


@pytest.mark.parametrize("fixed_agents", [False, True])
def test_skrl_pettingzoo_wrapper_runs_on_both_views(fixed_agents):
    """skrl's ``wrap_env(env, "pettingzoo")`` (the ``[skrl]`` extra) reads the views' space
    dicts, resets and steps them: observations per live agent, five dicts back per step."""
    pytest.importorskip("skrl")
    import torch
    from skrl.envs.wrappers.torch import wrap_env

    import marl_atc

    env = marl_atc.parallel_env(fixed_agents=fixed_agents, step_limit=30,
                                **({"n_slots": 4} if fixed_agents else {}))
    wrapped = wrap_env(env, "pettingzoo")
    obs, _ = wrapped.reset()
    assert obs and all(v.shape == (1, env.observation_space(a).shape[0]) for a, v in obs.items())
    for _ in range(3):
        acts = {a: torch.zeros((1, 1), dtype=torch.int64) for a in wrapped.agents}
        out = wrapped.step(acts)
        assert len(out) == 5 and all(isinstance(d, dict) for d in out)
