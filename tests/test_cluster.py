"""The cluster paths, run for real on this machine: Hydra's Ray launcher (a private local Ray
instance, and a running `ray start --head` cluster), TorchRL's Ray collector backend, and
hydra-submitit-launcher (its local executor, and its SLURM executor against stand-in
`sbatch`/`srun` commands that run the job array here).

Every test is slow and skips unless the extra it needs is installed (`pip install -e .[ray]`,
`pip install -e .[slurm]`).  Run with `python -m pytest tests/test_cluster.py -m slow -p no:xdist`.
"""

from __future__ import annotations

import os
import shutil
import socket
import stat
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from marl_atc.baselines.checkpoint import load_checkpoint

ROOT = Path(__file__).resolve().parents[1]
TRAIN = ROOT / "train" / "train.py"
GRID = ("-m", "seed=0,1", "training=tiny", "training.max_updates=2", "logger.progress_bar=false")
GRID_DIRS = ["seed=0,training.max_updates=2,training=tiny",
             "seed=1,training.max_updates=2,training=tiny"]

pytestmark = pytest.mark.slow


def _env(**extra: str) -> dict[str, str]:
    return {**os.environ, "PYTHONWARNINGS": "ignore", "HYDRA_FULL_ERROR": "1",
            "RAY_USAGE_STATS_ENABLED": "0", **extra}


def _train(cwd: Path, *overrides: str, env: dict[str, str] | None = None,
           timeout: float = 300) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, str(TRAIN), *overrides], cwd=cwd, env=env or _env(),
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-4000:])
    return proc


def _check_grid(sweep: Path) -> None:
    """Both jobs of the two-seed tiny grid ran to the end in their own sweep subdirectory."""
    assert sorted(p.name for p in sweep.iterdir() if p.is_dir() and p.name[0] != ".") == GRID_DIRS
    for seed, name in enumerate(GRID_DIRS):
        state = load_checkpoint(sweep / name / "final.pt")
        assert state["counters"]["updates"] == 2
        assert state["config"]["seed"] == seed
        assert state["config"]["run_dir"] == str(sweep / name)
        assert (sweep / name / "train" / "scalars" / "loss_objective.csv").is_file()


# --------------------------------------------------------------------------- Ray


def test_ray_launcher_local_sweep(tmp_path):
    """`hydra/launcher=ray_local`: a private Ray instance runs the grid; a relative sweep dir
    lands under the caller's working directory."""
    pytest.importorskip("hydra_plugins.hydra_ray_launcher")
    _train(tmp_path, *GRID, "hydra/launcher=ray_local", "hydra.sweep.dir=multirun/ray")
    _check_grid(tmp_path / "multirun" / "ray")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_ray_launcher_against_running_cluster(tmp_path):
    """`ray start --head`, then `hydra/launcher=ray_cluster` with the head's address."""
    pytest.importorskip("hydra_plugins.hydra_ray_launcher")
    ray_cli = Path(sys.executable).parent / "ray"
    if not ray_cli.is_file():
        pytest.skip("no ray command next to this python")
    port = _free_port()
    temp_dir = tempfile.mkdtemp(prefix="rt", dir="/tmp")  # short: Ray's socket paths are long
    head_dir = tmp_path / "head"
    head_dir.mkdir()
    log = (tmp_path / "head.log").open("w")
    head = subprocess.Popen(
        [str(ray_cli), "start", "--head", "--block", f"--port={port}", "--num-cpus=2",
         "--include-dashboard=false", "--disable-usage-stats", f"--temp-dir={temp_dir}"],
        cwd=head_dir, env=_env(), stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 90
        while "Ray runtime started" not in (tmp_path / "head.log").read_text():
            assert head.poll() is None, (tmp_path / "head.log").read_text()[-3000:]
            assert time.monotonic() < deadline, "ray start --head did not come up"
            time.sleep(1)
        sweep = tmp_path / "multirun" / "cluster"
        # The jobs run in the head's working directory: the sweep dir must be absolute.
        _train(tmp_path, *GRID, "hydra/launcher=ray_cluster",
               f"hydra.launcher.ray.init.address=127.0.0.1:{port}", f"hydra.sweep.dir={sweep}")
        _check_grid(sweep)
    finally:
        head.terminate()
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            head.kill()
            head.wait()
        log.close()
        shutil.rmtree(temp_dir, ignore_errors=True)


def test_ray_collector_backend_tiny_run(tmp_path):
    """`training.collector_backend=ray training.num_collectors=2`: two Ray workers each step
    their own batch of airspaces; one update uses both workers' frames."""
    pytest.importorskip("ray")
    run = tmp_path / "run"
    _train(tmp_path, "training=tiny", "training.collector_backend=ray",
           "training.num_collectors=2", "logger.progress_bar=false", f"hydra.run.dir={run}")
    state = load_checkpoint(run / "final.pt")
    t = state["config"]["training"]
    assert state["counters"]["updates"] == t["max_updates"] == 2
    assert state["counters"]["frames"] == 2 * 2 * t["n_airspaces"] * t["steps_per_batch"]
    assert state["counters"]["aircraft_steps"] > state["counters"]["frames"]


def test_ray_collector_workers_receive_updated_weights(tmp_path):
    """After ``update_policy_weights_()`` the workers' policy equals the trained one."""
    ray = pytest.importorskip("ray")
    import torch

    from marl_atc.rl import keys as K
    from marl_atc.training.builders import build_collector, build_env, build_modules
    from marl_atc.training.config import TrainConfig, TrainingConfig

    cfg = TrainConfig(run_dir=str(tmp_path))
    cfg.training = TrainingConfig(n_airspaces=2, steps_per_batch=4, collector_backend="ray",
                                  num_collectors=2)
    env = build_env(cfg, seed=0)
    modules = build_modules(cfg.model, env.observation_spec[K.OBS_KEY].shape[-1], 7)
    collector = build_collector(cfg, lambda: build_env(cfg, seed=0), modules.policy)
    try:
        batch = next(iter(collector))
        assert batch.numel() == 2 * 2 * 4
        with torch.no_grad():
            for p in modules.actor_net.parameters():
                p.add_(1.0)
        collector.update_policy_weights_()
        local = {k: v for k, v in modules.policy.state_dict().items()}
        for worker in collector.remote_collectors:
            remote = ray.get(worker.state_dict.remote())["policy_state_dict"]
            for name, value in local.items():
                assert torch.equal(remote[name].cpu(), value), name
    finally:
        collector.shutdown()
        ray.shutdown()


# --------------------------------------------------------------------------- submitit / SLURM


def test_submitit_local_sweep(tmp_path):
    """`hydra/launcher=submitit_local`: submitit's local executor runs each job as a process."""
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    _train(tmp_path, *GRID, "hydra/launcher=submitit_local", "hydra.launcher.timeout_min=10",
           "hydra.sweep.dir=multirun/local")
    _check_grid(tmp_path / "multirun" / "local")


# Stand-ins for SLURM's commands: `sbatch` keeps the script and runs its array tasks here, in
# the background as a scheduler would (submitit renames the task pickles after sbatch returns);
# `srun` drops its options and runs the command.
SBATCH = """#!/bin/bash
script="$1"
cp "$script" "$FAKE_SLURM_DIR/job.sbatch"
last=$(sed -n 's/^#SBATCH --array=0-\\([0-9]*\\).*/\\1/p' "$script")
(for i in $(seq 0 "${last:-0}"); do
   SLURM_JOB_ID=4242_$i SLURM_ARRAY_JOB_ID=4242 SLURM_ARRAY_TASK_ID=$i SLURM_PROCID=0 \\
   SLURM_LOCALID=0 SLURM_NTASKS=1 SLURM_JOB_NUM_NODES=1 SLURM_NODEID=0 bash "$script"
 done) < /dev/null > "$FAKE_SLURM_DIR/jobs.log" 2>&1 &
echo "Submitted batch job 4242"
"""
SRUN = """#!/bin/bash
while [ $# -gt 0 ]; do
  case "$1" in --output|--error) shift 2 ;; --*) shift ;; *) break ;; esac
done
exec "$@"
"""


def test_slurm_launcher_with_stand_in_scheduler(tmp_path):
    """`hydra/launcher=slurm` with partition, time and CPUs: the sbatch script carries them,
    and the job array it describes runs the grid."""
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for name, text in (("sbatch", SBATCH), ("srun", SRUN)):
        path = bin_dir / name
        path.write_text(text)
        path.chmod(path.stat().st_mode | stat.S_IXUSR)
    env = _env(PATH=f"{bin_dir}{os.pathsep}{os.environ['PATH']}", FAKE_SLURM_DIR=str(tmp_path))
    sweep = tmp_path / "multirun" / "slurm"
    _train(tmp_path, *GRID, "hydra/launcher=slurm", "hydra.launcher.partition=cpu",
           "hydra.launcher.timeout_min=30", "hydra.launcher.cpus_per_task=1",
           f"hydra.sweep.dir={sweep}", env=env)
    script = (tmp_path / "job.sbatch").read_text()
    for flag in ("--partition=cpu", "--time=30", "--cpus-per-task=1", "--mem=4GB",
                 "--array=0-1%2", "--nodes=1", "--ntasks-per-node=1"):
        assert f"#SBATCH {flag}\n" in script, (flag, script)
    _check_grid(sweep)
