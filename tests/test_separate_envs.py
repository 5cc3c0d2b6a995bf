"""MARL libraries whose pins exclude this project's: AgileRL (``train/agilerl_ippo.py``) and
BenchMARL (``train/benchmarl_mappo.py``), each served from its own virtual environment with
this package installed ``--no-deps`` (docs/separate_envs.md).

The library tests skip unless the library is importable, i.e. everywhere but in its own venv::

    /tmp/agilerl-venv/bin/python -m pytest tests/test_separate_envs.py -p no:cacheprovider
    /tmp/benchmarl-venv/bin/python -m pytest tests/test_separate_envs.py -p no:cacheprovider

What makes such a venv possible runs everywhere: the simulator and the PettingZoo env (both
views) import neither TorchRL nor TensorDict nor torch.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
from test_third_party import FIXED_VIEW_ARGS, OFF_GOAL_SCENARIO, _run_script

#: Builds both views and flies a few steps; prints the heavy modules that got imported.
NO_TORCH_PROBE = """
import sys
import marl_atc
for fixed in (True, False):
    env = marl_atc.parallel_env(fixed_agents=fixed, step_limit=5,
                                **({"n_slots": 3} if fixed else {}))
    env.reset(seed=0)
    while env.agents:
        env.step({a: 0 for a in env.agents})
print(",".join(m for m in ("torch", "torchrl", "tensordict") if m in sys.modules))
"""


def test_env_layer_imports_without_torchrl(tmp_path):
    """``import marl_atc`` and both views of ``parallel_env`` (build, reset, step) pull in no
    torch, TorchRL or TensorDict, so a venv with another TorchRL (BenchMARL's) or another
    TensorDict and PettingZoo (AgileRL's) serves the env as it is.  Run outside the checkout,
    so that it imports the installed package, as the scripts do."""
    proc = subprocess.run([sys.executable, "-c", NO_TORCH_PROBE], capture_output=True,
                          text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip() == "", proc.stdout


def _scenario(tmp_path):
    path = tmp_path / "off_goal.yaml"
    path.write_text(OFF_GOAL_SCENARIO)
    return str(path)


def _check_rows(rows, n: int, loss_keys: tuple[str, ...]) -> None:
    """Row 0 (before training) and ``n`` training rows with finite losses and frames that add
    up; the greedy return is flown before training and after the last iteration."""
    assert len(rows) == n + 1
    assert math.isfinite(rows[0]["eval_return"])
    for row in rows[1:]:
        for key in loss_keys:
            assert math.isfinite(row[key]), (key, row)
    assert math.isfinite(rows[-1]["eval_return"])
    frames = [row["frames"] for row in rows[1:]]
    assert frames == [frames[0] * k for k in range(1, n + 1)]


def test_agilerl_ippo_runs_on_the_fixed_agent_view(tmp_path):
    """``train/agilerl_ippo.py`` in AgileRL's venv: two IPPO iterations on the 2-slot scenario,
    the held-out evaluation on one day beside the baselines, metrics.json written."""
    pytest.importorskip("agilerl")
    out = tmp_path / "run"
    rows = _run_script("agilerl_ippo.py", "--scenario", _scenario(tmp_path), *FIXED_VIEW_ARGS,
                       "--iterations", "2", "--learn-step", "48", "--batch-size", "24",
                       "--eval-days", "1", "--out", str(out), first=0)
    _check_rows(rows, 2, ("policy_loss", "value_loss"))
    methods = json.loads((out / "metrics.json").read_text())["evaluation"]["methods"]
    assert {"noop", "mvp", "agilerl_ippo_mlp", "agilerl_ippo_mlp (untrained)"} <= set(methods)


@pytest.mark.slow
def test_agilerl_ippo_learns_on_the_fixed_agent_view(tmp_path):
    """20 iterations of AgileRL's IPPO (a net per slot): the greedy policy's return on 3
    held-out days ends well above the untrained one's and above no action and random.  Seen
    (seed 0, AgileRL 2.58): untrained -1.34, trained 14.0, no action 0.62, random 0.31
    (nominal 26.8); 5-10 s."""
    pytest.importorskip("agilerl")
    out = tmp_path / "run"
    _run_script("agilerl_ippo.py", "--scenario", _scenario(tmp_path), *FIXED_VIEW_ARGS,
                "--iterations", "20", "--learn-step", "48", "--batch-size", "24",
                "--update-epochs", "8", "--lmbda", "0.8", "--entropy-coef", "0",
                "--eval-days", "3", "--out", str(out), first=0)
    methods = json.loads((out / "metrics.json").read_text())["evaluation"]["methods"]
    trained, untrained = methods["agilerl_ippo_mlp"], methods["agilerl_ippo_mlp (untrained)"]
    assert trained["return"] > untrained["return"] + 2.0, methods
    assert trained["return"] > max(methods["noop"]["return"], methods["random"]["return"]) + 0.5, \
        methods


def test_benchmarl_mappo_runs_on_the_fixed_agent_view(tmp_path):
    """``train/benchmarl_mappo.py`` in BenchMARL's venv: two iterations of BenchMARL's MAPPO
    experiment on the 2-slot scenario, through the script's task class and TorchRL's
    ``PettingZooWrapper``."""
    pytest.importorskip("benchmarl")
    rows = _run_script("benchmarl_mappo.py", "--scenario", _scenario(tmp_path), *FIXED_VIEW_ARGS,
                       "--iterations", "2", "--frames-per-batch", "48", "--minibatch-size",
                       "12", first=0)
    _check_rows(rows, 2, ("policy_loss", "value_loss"))
    # 24-step episodes, 48 frames a batch: two episodes end in each
    assert all(math.isfinite(row["mean_return"]) for row in rows[1:])


@pytest.mark.slow
def test_benchmarl_mappo_learns_on_the_fixed_agent_view(tmp_path):
    """20 iterations of BenchMARL's MAPPO: the collected reward per aircraft-step and the
    greedy return on the fixed evaluation episode both rise.  Seen (seed 0, BenchMARL 1.5.2,
    TorchRL 0.11.1): reward per aircraft-step 0.012 -> 0.051, greedy return -2.41 -> 1.95;
    about 20 s."""
    pytest.importorskip("benchmarl")
    rows = _run_script("benchmarl_mappo.py", "--scenario", _scenario(tmp_path), *FIXED_VIEW_ARGS,
                       "--iterations", "20", "--frames-per-batch", "48", "--minibatch-size",
                       "12", "--num-epochs", "8", "--lmbda", "0.8", "--entropy-coef", "0",
                       first=0)
    collected = [row["reward_per_aircraft_step"] for row in rows[1:]]
    assert sum(collected[-3:]) / 3 > collected[0] + 0.01, collected
    assert rows[-1]["eval_return"] > rows[0]["eval_return"] + 1.0, (rows[0], rows[-1])


def test_make_without_pettingzoo_registry(monkeypatch):
    """PettingZoo < 1.27 (AgileRL's pin) has no registry: register() is a no-op and make()
    calls the entry point itself; an unknown id is a clear error."""
    from marl_atc.env import registry
    from marl_atc.env.airspace import AirspaceParallelEnv

    monkeypatch.setattr(registry, "HAS_REGISTRY", False)
    registry.register()
    env = registry.make(density=1.0, max_cycles=5)
    assert isinstance(env, AirspaceParallelEnv)
    env.close()
    with pytest.raises(ValueError, match="no registry"):
        registry.make("other/Env-v0")
