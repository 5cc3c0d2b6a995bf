"""Reliability: a 24-hour PettingZoo soak at 3x density, resume determinism, damaged checkpoints.

* Soak: random valid actions for a whole Poisson day in ``marl_atc.parallel_env``; every step
  checks the API invariants and the aircraft counts, and the resident memory is sampled every
  simulated hour (it must stay flat).  The figures are printed (``pytest -s``).
* Resume: ``marl_atc.training.trainer`` promises that a run stopped after update k and resumed
  equals the run that never stopped (the whole final checkpoint, wall time apart, and the logged
  rows, bit for bit: the checkpoint holds the simulator mid-episode and the collector's state,
  its trajectory ids included), for A2C and PPO, and that two resumes from one checkpoint
  agree; a checkpoint without that state (written before it existed) still resumes
  deterministically, with fresh episodes.  The one private TorchRL attribute this needs is
  checked to be there.
* Damaged checkpoints (truncated to half, garbage, empty): a one-line ``ValueError`` naming the
  file from ``load_checkpoint``, ``training.init_from`` and ``resume``; exit status 2, one line,
  nothing written from ``eval/evaluate.py``.
"""

from __future__ import annotations

import os
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

import marl_atc
from marl_atc.baselines.checkpoint import load_checkpoint
from marl_atc.env.airspace import AGENT_PREFIX
from marl_atc.training import train
from marl_atc.training.config import TrainConfig, TrainingConfig

ROOT = Path(__file__).resolve().parent.parent
EVAL_SCRIPT = ROOT / "eval" / "evaluate.py"


# --------------------------------------------------------------------------- soak

def rss_mb() -> float:
    """Current resident set size (Linux ``/proc``; elsewhere the peak from ``getrusage``)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return peak / 2**20 if sys.platform == "darwin" else peak / 2**10


def soak(duration_s: float, density: float = 3.0, seed: int = 11) -> dict:
    """Fly one Poisson day with random valid actions, checking the invariants at every step."""
    env = marl_atc.parallel_env(traffic="poisson", density=density, duration_s=duration_s)
    space = env.observation_space(env.possible_agents[0])
    low, high = space.low, space.high
    rng = np.random.default_rng(seed)
    sim = env.sim
    t_wall = time.perf_counter()
    obs, infos = env.reset(seed=seed)
    assert set(obs) == set(infos) == set(env.agents)
    seen: set[str] = set(env.agents)      # every name that ever appeared
    departed: set[str] = set()            # names that left (terminated or truncated)
    next_id = len(seen)                   # names count up in entry order
    assert seen == {f"{AGENT_PREFIX}{k}" for k in range(next_id)}
    n_terminated = n_truncated = 0
    steps, peak_agents = 0, len(env.agents)
    rss: list[tuple[float, float]] = [(0.0, rss_mb())]
    next_sample = 3600.0
    while env.agents:
        before = list(env.agents)
        actions = {}
        for a in before:
            allowed = np.flatnonzero(infos[a]["action_mask"])
            actions[a] = int(allowed[rng.integers(allowed.size)])
        obs, rewards, terms, truncs, infos = env.step(actions)
        steps += 1
        keys = set(obs)
        assert keys == set(rewards) == set(terms) == set(truncs) == set(infos)
        new = keys - set(before)
        assert set(before) <= keys
        # newcomers: fresh names, next in entry order, not done, reward 0
        assert not (new & seen), f"agent name reused: {sorted(new & seen)}"
        ids = sorted(int(a[len(AGENT_PREFIX):]) for a in new)
        assert ids == list(range(next_id, next_id + len(ids)))
        next_id += len(ids)
        seen |= new
        for a in new:
            assert not terms[a] and not truncs[a] and rewards[a] == 0.0
        left = {a for a in keys if terms[a] or truncs[a]}
        assert not (left & new)
        assert set(env.agents) == keys - left
        assert not (set(env.agents) & departed)
        departed |= left
        n_terminated += sum(terms.values())
        n_truncated += sum(truncs.values())
        # finite, in-bounds observations; finite rewards
        stacked = np.stack([obs[a] for a in keys]) if keys else np.zeros((0, low.size))
        assert np.isfinite(stacked).all(), "non-finite observation"
        assert (stacked >= low).all() and (stacked <= high).all(), "observation out of bounds"
        assert all(np.isfinite(r) for r in rewards.values()), "non-finite reward"
        # counts: spawned = present + exited + crashed (truncated aircraft stay in the sim)
        exited, crashed, spawned = int(sim.n_exited[0]), int(sim.n_crashed[0]), \
            int(sim.n_spawned[0])
        assert spawned == len(seen) == next_id
        assert spawned == int(sim.present[0].sum()) + exited + crashed
        assert exited + crashed == n_terminated
        assert spawned == len(env.agents) + n_terminated + n_truncated
        peak_agents = max(peak_agents, len(env.agents))
        if env.time_s >= next_sample:
            rss.append((env.time_s, rss_mb()))
            next_sample += 3600.0
    rss.append((env.time_s, rss_mb()))
    assert env.sim_step == env.config.step_limit      # the day ran to its end
    assert departed == seen
    return {"steps": steps, "sim_steps": env.sim_step, "spawned": int(sim.n_spawned[0]),
            "exited": int(sim.n_exited[0]), "crashed": int(sim.n_crashed[0]),
            "truncated": n_truncated, "peak_agents": peak_agents, "rss_mb": rss,
            "peak_rss_mb": max(v for _, v in rss), "wall_s": time.perf_counter() - t_wall}


def report(name: str, f: dict) -> None:
    samples = ", ".join(f"{t / 3600:.0f}h {v:.0f}" for t, v in f["rss_mb"])
    print(f"\n{name}: {f['steps']} env steps ({f['sim_steps']} sim steps), {f['spawned']} "
          f"aircraft spawned ({f['exited']} exited, {f['crashed']} crashed, {f['truncated']} "
          f"truncated), peak {f['peak_agents']} aircraft at once, peak RSS "
          f"{f['peak_rss_mb']:.0f} MB, wall {f['wall_s']:.1f} s; RSS MB by sim hour: {samples}")


def test_soak_one_hour_at_3x_keeps_invariants():
    f = soak(3600.0)
    report("1-hour soak, 3x", f)
    assert f["spawned"] > 100 and f["truncated"] > 0


@pytest.mark.slow
def test_soak_24_hours_at_3x_keeps_invariants_and_flat_memory():
    f = soak(86_400.0)
    report("24-hour soak, 3x", f)
    assert f["sim_steps"] == 17_280 and f["spawned"] > 3000
    after_2h = next(v for t, v in f["rss_mb"] if t >= 2 * 3600.0)
    last = f["rss_mb"][-1][1]
    # relative, and absolute (the RSS includes a few hundred MB of torch libraries)
    assert last <= 1.2 * after_2h, f"memory grew: {after_2h:.0f} MB at 2 h -> {last:.0f} MB"
    assert last - after_2h < 32.0, f"memory grew: {after_2h:.0f} MB at 2 h -> {last:.0f} MB"


# --------------------------------------------------------------------------- resume

def tiny_config(run_dir: Path, max_updates: int, resume: bool = False, **training
                ) -> TrainConfig:
    cfg = TrainConfig(run_dir=str(run_dir))
    cfg.training = TrainingConfig(n_airspaces=2, steps_per_batch=16, max_updates=max_updates,
                                  **training)
    cfg.logger.progress_bar = False
    cfg.checkpoint_every = 1
    cfg.resume = resume
    return cfg


def same_tree(a, b, where: str = "") -> None:
    """Bit-identical nested checkpoint content (tensors, containers, numbers)."""
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b), where
    elif isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), where
        for k in a:
            same_tree(a[k], b[k], f"{where}/{k}")
    elif isinstance(a, (list, tuple)):
        assert type(a) is type(b) and len(a) == len(b), where
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            same_tree(x, y, f"{where}[{k}]")
    else:
        assert a == b, f"{where}: {a!r} != {b!r}"


def without_wall_time(counters: dict) -> dict:
    return {k: v for k, v in counters.items() if k != "wall_time_s"}


#: Checkpoint entries that name the run rather than its state: where it runs and whether it was
#: started with resume=true.
RUN_NAMING = ("run_dir", "resume")


def run_state(ckpt: dict, naming: tuple[str, ...] = RUN_NAMING) -> dict:
    """The whole checkpoint ``ckpt`` but what differs between equal runs by construction: the
    measured wall time and the config's ``naming`` keys."""
    config = {k: v for k, v in ckpt["config"].items() if k not in naming}
    return {**ckpt, "config": config, "counters": without_wall_time(ckpt["counters"])}


def assert_same_run_state(a: dict, b: dict) -> None:
    """Checkpoints ``a`` and ``b`` agree bit for bit, recursively: networks, optimiser, torch
    stream, counters, phases, episode statistics and the collection state (simulator, carrier,
    collector counters and trajectory-id pool)."""
    assert "traj_pool" in a["resume"]["collection"]["collector"]   # the ids are compared
    same_tree(run_state(a), run_state(b), "checkpoint")


N1, N2 = 2, 4


@pytest.fixture(scope="module")
def killed_run(tmp_path_factory):
    """A tiny run stopped after N1 updates (checkpoint_every=1: last.pt is the resume point)."""
    root = tmp_path_factory.mktemp("resume")
    train(tiny_config(root / "killed", N1))
    return root


@pytest.mark.slow
def test_two_resumes_from_one_checkpoint_are_bit_identical(killed_run):
    """The documented guarantee: resuming is deterministic.  Two runs resumed from the same
    last.pt reach bit-identical checkpoints (all of them, wall time apart), and their counters
    continue from the checkpoint's."""
    ckpt = load_checkpoint(killed_run / "killed" / "last.pt")
    assert ckpt["counters"]["updates"] == N1
    finals = []
    for name in ("resume_a", "resume_b"):
        shutil.copytree(killed_run / "killed", killed_run / name)
        summary = train(tiny_config(killed_run / name, N2, resume=True))
        c = summary["counters"]
        assert c["updates"] == N2
        assert c["frames"] == ckpt["counters"]["frames"] + (N2 - N1) * 2 * 16 == N2 * 2 * 16
        assert c["episodes"] >= ckpt["counters"]["episodes"]
        assert c["aircraft_steps"] > ckpt["counters"]["aircraft_steps"]
        assert c["wall_time_s"] >= ckpt["counters"]["wall_time_s"]
        finals.append(load_checkpoint(killed_run / name / "final.pt"))
    a, b = finals
    assert_same_run_state(a, b)
    # the optimiser really moved on from the checkpoint (Adam's step count)
    steps = [s["step"] for s in a["optimizer"]["state"].values() if "step" in s]
    old = [s["step"] for s in ckpt["optimizer"]["state"].values() if "step" in s]
    assert steps and all(float(x) > float(y) for x, y in zip(steps, old, strict=True))


def scalar_rows(run_dir: Path) -> dict[str, str]:
    """Every logged CSV series but the wall-time rates, as text."""
    scalars = run_dir / "train" / "scalars"
    return {p.name: p.read_text() for p in sorted(scalars.glob("*.csv"))
            if not p.stem.endswith("_per_s")}


@pytest.mark.parametrize("algorithm", ["a2c", "ppo"])
def test_resumed_run_equals_the_uninterrupted_run(tmp_path, algorithm):
    """Stopped after N1 updates (budget max_updates=N1), resumed with the budget N2: the final
    checkpoint equals that of a run of N2 updates that never stopped, bit for bit and all of it
    (:func:`assert_same_run_state`: every tensor and counter, the collector's trajectory ids
    included; wall time apart), and so do the logged rows.  Episodes end inside batches
    (step_limit 10), so the stop falls mid-episode."""
    extra = {"algorithm": algorithm, "ppo_epochs": 2, "ppo_minibatches": 2}

    def config(name: str, max_updates: int, resume: bool = False) -> TrainConfig:
        cfg = tiny_config(tmp_path / name, max_updates, resume, **extra)
        cfg.sim.traffic.step_limit = 10
        return cfg

    train(config("straight", N2))
    train(config("stopped", N1))
    assert load_checkpoint(tmp_path / "stopped" / "final.pt")["counters"]["updates"] == N1
    train(config("stopped", N2, resume=True))
    straight = load_checkpoint(tmp_path / "straight" / "final.pt")
    resumed = load_checkpoint(tmp_path / "stopped" / "final.pt")
    assert_same_run_state(straight, resumed)
    assert straight["counters"]["episodes"] > 0
    assert scalar_rows(tmp_path / "straight") == scalar_rows(tmp_path / "stopped")


def test_trainer_state_dict_round_trips_through_a_checkpoint(tmp_path):
    """``Trainer.from_config`` / ``fit`` / ``state_dict``: a trainer that loads a checkpoint
    (read back with ``weights_only=True``) reports that same state, all of it, the mid-episode
    collection state included (its collector is built on it, in ``load_state_dict``), before
    it collects anything."""
    from marl_atc.training import Trainer

    first = Trainer.from_config(tiny_config(tmp_path / "a", N1))
    state = load_checkpoint(first.fit()["final_checkpoint"])
    assert {"collection", "phases_done", "tracker"} <= set(state["resume"])
    second = Trainer.from_config(tiny_config(tmp_path / "b", N1))
    second.load_state_dict(state)
    try:
        assert second.collection.collector is not None
        again = second.state_dict()
        same_tree(run_state(state, ("run_dir",)), run_state(again, ("run_dir",)), "checkpoint")
        assert again["counters"] == state["counters"]
    finally:
        second.collection.close()


def test_torchrl_collector_keeps_its_private_carrier(tmp_path):
    """``marl_atc.training.collection`` reads TorchRL's private ``Collector._carrier`` (no
    public accessor in the pinned torchrl, ``collection.TORCHRL_PINNED``) and the
    ``traj_pool`` entry of its state_dict: this fails, naming them, if an upgrade drops or
    reshapes either."""
    import torchrl
    from tensordict import TensorDictBase

    from marl_atc.rl import keys as K
    from marl_atc.training.builders import (
        build_collector,
        build_env,
        build_modules,
        obs_and_action_dims,
    )
    from marl_atc.training.collection import TORCHRL_PINNED, carrier

    cfg = tiny_config(tmp_path, N1)
    env = build_env(cfg, 0)
    modules = build_modules(cfg.model, *obs_and_action_dims(env), cfg.device, cfg.sim.airspace)
    collector = build_collector(cfg, lambda: env, modules.policy, reuse_batch=True)
    where = f"torchrl {torchrl.__version__} (collection.py is pinned to {TORCHRL_PINNED})"
    try:
        assert hasattr(collector, "_carrier"), f"{where}: Collector._carrier is gone"
        held = carrier(collector)
        assert isinstance(held, TensorDictBase) and held.batch_size == env.batch_size, where
        assert {K.OBS_KEY, ("collector", "traj_ids")} <= set(held.keys(True, True)), where
        assert "traj_pool" in collector.state_dict(), f"{where}: no traj_pool in state_dict"
    finally:
        collector.shutdown()


@pytest.mark.slow
def test_checkpoint_without_resume_state_resumes_with_fresh_episodes(killed_run):
    """A checkpoint written before the resume state existed (simulated by dropping it) still
    resumes: deterministic fresh episodes from an env seeded with ``(seed, updates done)``,
    the same counters' budget, other weights than the uninterrupted run."""
    from marl_atc.checkpoint import save_checkpoint

    shutil.copytree(killed_run / "killed", killed_run / "legacy")
    old = load_checkpoint(killed_run / "legacy" / "last.pt")
    del old["resume"]
    save_checkpoint(killed_run / "legacy" / "last.pt", old)
    train(tiny_config(killed_run / "legacy", N2, resume=True))
    train(tiny_config(killed_run / "straight", N2))
    resumed = load_checkpoint(killed_run / "legacy" / "final.pt")
    straight = load_checkpoint(killed_run / "straight" / "final.pt")
    for key in ("updates", "frames"):
        assert resumed["counters"][key] == straight["counters"][key]
    assert any(not torch.equal(resumed["actor"][k], straight["actor"][k])
               for k in straight["actor"])


# --------------------------------------------------------------------------- damaged files

def damaged_copies(good: Path, where: Path) -> dict[str, Path]:
    data = good.read_bytes()
    where.mkdir(parents=True, exist_ok=True)
    files = {"half": data[: len(data) // 2], "garbage": bytes(range(256)) * 8, "empty": b"",
             "tail_cut": data[:-64]}
    out = {}
    for name, content in files.items():
        p = where / f"{name}.pt"
        p.write_bytes(content)
        out[name] = p
    return out


@pytest.fixture(scope="module")
def damaged(tmp_path_factory):
    root = tmp_path_factory.mktemp("damaged")
    train(tiny_config(root / "run", 1))
    return root, damaged_copies(root / "run" / "final.pt", root / "bad")


def assert_clear(err: BaseException, path: Path) -> None:
    msg = str(err)
    assert str(path) in msg
    assert "\n" not in msg, msg
    assert "weights_only" not in msg     # no advice to unpickle an untrusted file
    assert "corrupt" in msg or "truncated" in msg


def test_load_checkpoint_names_a_damaged_file(damaged):
    _, bad = damaged
    for p in bad.values():
        with pytest.raises(ValueError) as info:
            load_checkpoint(p)
        assert_clear(info.value, p)


def test_init_from_and_resume_name_a_damaged_file(damaged):
    root, bad = damaged
    for name in ("half", "garbage"):
        cfg = tiny_config(root / f"warm_{name}", 1)
        cfg.training.init_from = str(bad[name])
        with pytest.raises(ValueError) as info:
            train(cfg)
        assert_clear(info.value, bad[name])
        assert not (root / f"warm_{name}" / "last.pt").exists()
    # a damaged resume point is reported, not replaced by a fresh run
    run = root / "resume_half"
    run.mkdir()
    shutil.copy(bad["half"], run / "last.pt")
    before = (run / "last.pt").read_bytes()
    with pytest.raises(ValueError) as info:
        train(tiny_config(run, 2, resume=True))
    assert_clear(info.value, run / "last.pt")
    assert (run / "last.pt").read_bytes() == before and not (run / "final.pt").exists()


@pytest.mark.parametrize("kind", ["half", pytest.param("garbage", marks=pytest.mark.slow)])
def test_eval_cli_reports_a_damaged_checkpoint_in_one_line(damaged, kind):
    root, bad = damaged
    out = root / f"eval_{kind}"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, str(EVAL_SCRIPT), f"checkpoints=[{bad[kind]}]",
                           "baselines=[]", f"out_dir={out}", "progress=false"],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert str(bad[kind]) in lines[0] and "weights_only" not in lines[0]
    assert not out.exists()
