"""``train/sb3_ppo.py --algo maskable_ppo``: sb3-contrib's MaskablePPO on the fixed-agent view
(``[sb3]`` extra; every test that needs it skips without it).

The masks must reach the policy at rollout (an action the env's ``infos[slot]["action_mask"]``
forbids is never sampled, and the update's buffer holds the same masks) and at evaluation (the
greedy policy picks only allowed actions, and the protocol's adapter sees what the env shows);
a tiny run completes and writes its outputs; bad input is a clear error.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import load_script

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "train" / "sb3_ppo.py"
#: Short Poisson days (10 minutes) of the real traffic: 1x density, the default slot count.
SHORT_POISSON = ("--traffic", "poisson", "--density", "1", "--duration-s", "600")


@pytest.fixture(scope="module")
def sb3_ppo():
    """The script as a module (it imports SB3 only inside its functions)."""
    return load_script(SCRIPT, "sb3_ppo_under_test")


def _needs_contrib():
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("supersuit")
    pytest.importorskip("sb3_contrib")


def _spy_class():
    """A ``VecEnvWrapper`` that records, per step, the actions it is given and the action masks
    the env reported (in ``infos``/``reset_infos``) for the observations they answer."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class MaskSpy(VecEnvWrapper):
        def __init__(self, venv):
            super().__init__(venv)
            self.masks, self.actions, self.active = [], [], []
            self._mask = self._obs = None

        @staticmethod
        def _stack(infos):
            return np.stack([np.asarray(info["action_mask"], bool) for info in infos])

        def reset(self):
            self._obs = self.venv.reset()
            self._mask = self._stack(self.venv.reset_infos)
            return self._obs

        def step_async(self, actions):
            self.masks.append(self._mask)
            self.actions.append(np.asarray(actions).copy())
            self.active.append(self._obs[:, -1] > 0)
            self.venv.step_async(actions)

        def step_wait(self):
            self._obs, rewards, dones, infos = self.venv.step_wait()
            self._mask = self._stack(infos)
            return self._obs, rewards, dones, infos

    return MaskSpy


def test_maskable_ppo_never_samples_a_masked_action(sb3_ppo):
    """Over three rollouts (12 288 slot-steps) of an untrained MaskablePPO (near-uniform, so it
    would hit forbidden actions thousands of times without masks): every sampled action is
    allowed by the env's mask of that observation, empty slots always take no-op, aircraft get
    all seven actions, and the rollout buffer the update trains on holds the env's masks."""
    _needs_contrib()
    args = sb3_ppo.parse_args(["--algo", "maskable_ppo", *SHORT_POISSON, "--n-steps", "64",
                               "--batch-size", "512", "--n-epochs", "1", "--eval-days", "0",
                               "--no-normalize-reward"])
    spy = _spy_class()(sb3_ppo.make_vec_env(args))
    with sb3_ppo.seeded_global_rngs(0):
        model = sb3_ppo.build_model(args, spy)
        for _ in range(3):
            model.learn(total_timesteps=args.n_steps * spy.num_envs,
                        reset_num_timesteps=False, log_interval=None)
    masks, actions = np.stack(spy.masks), np.stack(spy.actions)        # [T, N, 7], [T, N]
    active = np.stack(spy.active)
    assert masks.shape == (3 * args.n_steps, 64, 7)
    allowed = np.take_along_axis(masks, actions[..., None].astype(np.int64), axis=-1)[..., 0]
    assert allowed.all(), f"{int((~allowed).sum())} masked actions were sampled"
    forbidden = int((~masks).sum())
    assert forbidden > 10_000                   # the masks do forbid: empty slots, mostly
    assert not masks[~active][:, 1:].any()      # an empty slot may only take no-op ...
    assert (actions[~active] == 0).all()        # ... and takes it
    assert set(np.unique(actions[active])) == set(range(7))   # aircraft sample freely
    buf = model.rollout_buffer
    assert buf.generator_ready      # train() flattened it entry-major: [entry * step, 7]
    buffered = buf.action_masks.reshape(64, args.n_steps, 7).swapaxes(0, 1).astype(bool)
    assert np.array_equal(buffered, masks[-args.n_steps:])


def test_greedy_actions_respect_the_mask(sb3_ppo):
    """At evaluation the masked argmax picks the one allowed action when only one is allowed
    (for every action index), and no-op where only no-op is allowed."""
    _needs_contrib()
    args = sb3_ppo.parse_args(["--algo", "maskable_ppo", *SHORT_POISSON, "--eval-days", "0"])
    env = sb3_ppo.make_vec_env(args)
    with sb3_ppo.seeded_global_rngs(0):
        model = sb3_ppo.build_model(args, env)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(70, env.observation_space.shape[0])).astype(np.float32)
    only = np.arange(70) % 7
    mask = np.zeros((70, 7), bool)
    mask[np.arange(70), only] = True
    assert np.array_equal(sb3_ppo.greedy_actions(model, obs, mask, masked=True), only)
    env.close()


def test_protocol_adapter_sees_what_the_env_shows(sb3_ppo):
    """The held-out evaluation's ``SB3Policy`` flown by the protocol's ``fly`` on the env's own
    config earns exactly the return that the greedy policy earns on the fixed-agent view with
    the same seed: same observations, masks and reward."""
    _needs_contrib()
    import marl_atc

    args = sb3_ppo.parse_args(["--algo", "maskable_ppo", *SHORT_POISSON, "--eval-days", "0"])
    env = sb3_ppo.make_vec_env(args)
    with sb3_ppo.seeded_global_rngs(0):
        model = sb3_ppo.build_model(args, env)
    eval_env = marl_atc.parallel_env(**sb3_ppo.env_kwargs(args))
    expected = sb3_ppo.greedy_return(
        eval_env, lambda o, m: sb3_ppo.greedy_actions(model, o, m, masked=True), 1000)
    policy = sb3_ppo.SB3Policy(model, eval_env.env.task.config, masked=True, name="m")
    got = sb3_ppo.score_policy(policy, eval_env.config, eval_env.env.task.config, [1000])
    assert got["return"] == pytest.approx(expected, rel=1e-5, abs=1e-4)
    env.close()


@pytest.mark.slow
def test_tiny_maskable_run_writes_its_outputs(tmp_path):
    """A user's tiny run (seconds): two iterations on short Poisson days, then the held-out
    evaluation beside the baselines; metrics.json, model.zip and vecnormalize.pkl are written
    and the saved model loads and acts with masks."""
    _needs_contrib()
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    proc = subprocess.run([sys.executable, str(SCRIPT), "--algo", "maskable_ppo",
                           *SHORT_POISSON, "--iterations", "2", "--n-steps", "32",
                           "--batch-size", "512", "--n-epochs", "2", "--eval-days", "2",
                           "--eval-every", "1", "--out", str(out)],
                          capture_output=True, text=True, timeout=300, env=env, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "held-out evaluation, 2 days (seeds 1000-1001)" in proc.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["args"]["algo"] == "maskable_ppo" and metrics["args"]["gae_lambda"] == 0.5
    assert len(metrics["rows"]) == 3 and metrics["rows"][2]["agent_steps"] == 2 * 32 * 64
    methods = metrics["evaluation"]["methods"]
    assert list(methods) == ["noop", "random", "nominal", "mvp", "maskable_ppo (untrained)",
                             "maskable_ppo"]
    curve = metrics["evaluation"]["curve"]     # iterations 0, 1 (--eval-every 1) and 2 (the end)
    assert [p["iteration"] for p in curve] == [0, 1, 2]
    assert curve[0] == methods["maskable_ppo (untrained)"] | {"iteration": 0}
    assert curve[-1] == methods["maskable_ppo"] | {"iteration": 2}
    for row in methods.values():
        assert math.isfinite(row["los_per_h"]) and math.isfinite(row["return"])
        assert 0 <= row["solved_pct"] <= 100
    # MVP resolves conflicts that doing nothing flies into, on the same days.
    assert methods["mvp"]["los_per_h"] < methods["noop"]["los_per_h"]
    assert (out / "vecnormalize.pkl").is_file()
    from sb3_contrib import MaskablePPO

    model = MaskablePPO.load(out / "model.zip", device="cpu")
    obs = np.zeros((3, model.observation_space.shape[0]), np.float32)
    mask = np.zeros((3, 7), bool)
    mask[:, 0] = True
    assert (model.predict(obs, deterministic=True, action_masks=mask)[0] == 0).all()


def test_side_by_side_airspaces_fly_different_traffic(sb3_ppo):
    """``--num-vec-envs 2``: SuperSuit copies one env per airspace; the script seeds the copies
    apart (seed, seed + 1), so the two airspaces do not fly the same aircraft."""
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("supersuit")
    args = sb3_ppo.parse_args([*SHORT_POISSON, "--num-vec-envs", "2", "--eval-days", "0"])
    env = sb3_ppo.make_vec_env(args)
    obs = env.reset()
    n = obs.shape[0] // 2
    assert n == 64 and not np.array_equal(obs[:n], obs[n:])
    env.close()


def test_bad_algo_and_eval_days_are_clear_errors():
    """An unknown ``--algo`` or a negative ``--eval-days`` is an argparse error (exit 2) that
    names the flag, before anything is built."""
    proc = subprocess.run([sys.executable, str(SCRIPT), "--algo", "a2c"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2
    assert "--algo: invalid choice: 'a2c'" in proc.stderr and "maskable_ppo" in proc.stderr
    proc = subprocess.run([sys.executable, str(SCRIPT), "--eval-days", "-1"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "--eval-days must be 0 or more" in proc.stderr


def test_missing_sb3_contrib_says_how_to_install(sb3_ppo, monkeypatch):
    """Without sb3-contrib, ``--algo maskable_ppo`` stops with the extra to install."""
    monkeypatch.setitem(sys.modules, "sb3_contrib", None)     # import raises ImportError
    with pytest.raises(SystemExit, match=r"pip install -e \.\[sb3\]"):
        sb3_ppo.algo_class("maskable_ppo")
