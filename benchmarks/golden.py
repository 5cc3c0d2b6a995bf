"""Bit-for-bit regression check of the simulation core (a tool for performance work).

``record`` runs a set of fixed, seeded workloads (training traffic with random actions at several
batch sizes, a 24-hour Poisson day slice with slot growth, the IPR prediction path, the
permanent-uncontrollable option, a dense scenario) and stores, per step, every public state
array and every ``StepResult`` field.  ``check`` re-runs them and reports the first difference
(exact comparison; the maximum absolute deviation is printed when not exact).

Run: ``.venv/bin/python benchmarks/golden.py record /tmp/golden.npz`` before an optimisation and
``.venv/bin/python benchmarks/golden.py check /tmp/golden.npz`` after it.

``--small`` records the same kinds of workload with fewer airspaces and steps (about a second, a
recording under 1 MB, each array packed over the steps of its workload):
``tests/data/golden_small.npz`` is such a recording, checked by ``tests/test_golden.py``.
``check`` tells the two layouts apart by the file, so ``--small`` is only needed to record.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from marl_atc.sim import BatchedAirspace, SimConfig, observations  # noqa: E402
from marl_atc.task import Task  # noqa: E402

STATE = ("x_m", "y_m", "z_m", "heading_deg", "speed_mps", "vz_mps", "alt_cmd_m",
         "heading_cmd_deg", "phi", "nearest_c2_norm", "agent_id", "pair_id", "n_actions",
         "n_conflicts", "crash_with", "present", "controllable", "ever_in_c2",
         "ever_in_partner_c2", "any_c1", "in_c1", "in_c2", "lock", "los_ever", "hdist_m",
         "dz_abs_m", "predicted_ever", "step_count", "n_spawned", "n_exited", "n_crashed",
         "crash_events", "los_events", "los_pairs", "predicted_pairs", "done")
RESULT = ("reward", "terminated", "truncated", "crashed", "exited", "was_present",
          "was_controllable", "spawned", "episode_terminated", "episode_truncated")


def _dense_scenario(n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    r = 60_000.0 * np.sqrt(rng.uniform(size=n))
    th = rng.uniform(0, 2 * np.pi, n)
    out = []
    for k in range(n):
        z = float(6000 + 100 * rng.integers(0, 41))
        h = float(5 * rng.integers(0, 72))
        s = float(215 + 5 * rng.integers(0, 8))
        out.append({"x_m": float(r[k] * np.sin(th[k])), "y_m": float(r[k] * np.cos(th[k])),
                    "z_m": z, "heading_deg": h, "speed_mps": s,
                    "desired_alt_m": float(6000 + 100 * rng.integers(0, 41)),
                    "desired_speed_mps": s, "desired_heading_deg": h, "pair": k // 2})
    return out


def _edge_scenario(seed: int) -> list[dict]:
    """16 aircraft for the small recording: 4 leaving at the edge within a few steps (2 at their
    desired state), 2 head-on pairs 4 km apart at the same altitude (a collision within 2 steps
    unless the random actions avoid it), 8 dense ones entering over the first 60 s."""
    rng = np.random.default_rng(seed)
    out = []
    for k, th in enumerate((20.0, 110.0, 200.0, 290.0)):
        r, z = 146_000.0, 8000.0
        out.append({"x_m": r * np.sin(np.radians(th)), "y_m": r * np.cos(np.radians(th)),
                    "z_m": z, "heading_deg": th, "speed_mps": 230.0,
                    "desired_alt_m": z if k < 2 else z + 500.0, "desired_speed_mps": 230.0,
                    "desired_heading_deg": th, "pair": 100 + k // 2})
    for k, (x, t) in enumerate(((-80_000.0, 0.0), (80_000.0, 20.0))):
        for side in (-1, 1):
            out.append({"t_s": t, "x_m": x + 2000.0 * side, "y_m": 0.0, "z_m": 7000.0,
                        "heading_deg": 270.0 if side > 0 else 90.0, "speed_mps": 230.0,
                        "desired_alt_m": 7000.0, "desired_speed_mps": 230.0,
                        "desired_heading_deg": 270.0 if side > 0 else 90.0, "pair": 200 + k})
    for a in _dense_scenario(8, seed):
        out.append({**a, "t_s": float(rng.integers(0, 13)) * 5.0})
    return out


def workloads(small: bool = False):
    """(name, config, n_airspaces, seed, n_steps) of every checked run.

    ``small``: the same kinds of run, smaller (fewer airspaces and steps; the Poisson run starts
    with 4 slots so that it grows them within its 80 steps; :func:`_edge_scenario`, with exits
    and crashes within a few steps, ends and restarts after 30 steps)."""
    if small:
        return _small_workloads()
    out = []
    for b, steps in ((1, 400), (8, 400), (64, 200)):
        out.append((f"train_b{b}", SimConfig(), b, 100 + b, steps))
    cfg = SimConfig()
    cfg.traffic.mode = "poisson"
    cfg.traffic.density = 3.0
    cfg.track_predicted_conflicts = True
    out.append(("poisson3x_ipr", cfg, 2, 7, 1500))
    cfg = SimConfig()
    cfg.airspace.uncontrollable_permanent = True
    cfg.track_predicted_conflicts = True
    out.append(("train_perm_ipr", cfg, 4, 3, 400))
    cfg = SimConfig(initial_slots=4)
    cfg.traffic.mode = "scenario"
    cfg.traffic.scenario = _dense_scenario(60, 0)
    cfg.traffic.step_limit = 300
    out.append(("scenario60", cfg, 2, 0, 300))
    return out


def _small_workloads():
    out = [(f"train_b{b}", SimConfig(), b, 100 + b, steps) for b, steps in ((1, 50), (3, 55))]
    cfg = SimConfig(initial_slots=4)
    cfg.traffic.mode = "poisson"
    cfg.traffic.density = 3.0
    cfg.track_predicted_conflicts = True
    out.append(("poisson3x_ipr", cfg, 1, 7, 80))
    cfg = SimConfig()
    cfg.airspace.uncontrollable_permanent = True
    cfg.track_predicted_conflicts = True
    out.append(("train_perm_ipr", cfg, 2, 3, 55))
    cfg = SimConfig(initial_slots=4)
    cfg.traffic.mode = "scenario"
    cfg.traffic.scenario = _edge_scenario(0)
    cfg.traffic.step_limit = 30
    out.append(("scenario_edge", cfg, 1, 0, 40))
    return out


def run_workload(cfg, b, seed, steps):
    sim = BatchedAirspace(cfg, n_airspaces=b)
    task = Task()                       # the paper's reward, over the state after each step
    sim.reset(seed=seed)
    task.sync(sim)
    rng = np.random.default_rng(seed + 1)
    frames = []
    for t in range(steps):
        acts = rng.integers(0, 7, size=(b, 256))[:, :sim.n_slots]
        task.begin_step(sim)
        res = sim.step(acts)
        reward = task.rewards(sim, res)
        frame = {f"s.{k}": np.array(task.phi if k == "phi" else getattr(sim, k)) for k in STATE}
        frame.update({f"r.{k}": np.array(reward if k == "reward" else getattr(res, k))
                      for k in RESULT})
        frame["obs"] = observations(sim, cfg.airspace, 4)
        frame["mask"] = sim.action_mask()
        frame["adj"] = np.stack(sim.adjacency())
        frames.append(frame)
        if sim.done.all():
            sim.reset(mask=sim.done)
            task.sync(sim)
        elif t % 97 == 50 and b > 1:
            sim.reset(mask=np.arange(b) == 0)
            task.sync(sim)
    recs = [sim.finished_records(i) for i in range(b)]
    return frames, recs


def flatten(frames, recs, prefix):
    out = {}
    for t, fr in enumerate(frames):
        for k, v in fr.items():
            if v is not None:
                out[f"{prefix}/{t}/{k}"] = v
    for i, r in enumerate(recs):
        out[f"{prefix}/rec{i}"] = r
    return out


def pack(frames, recs, prefix):
    """The small layout: per key, the frames' arrays raveled and concatenated over the steps
    (``<prefix>/<key>``) with every frame's shape (``<prefix>/<key>.shape``, ``[n_steps, ndim]``)
    — a few dozen arrays per workload instead of a few dozen per step."""
    out = {}
    for k in frames[0]:
        vals = [fr[k] for fr in frames]
        if any(v is None for v in vals):  # (none is today) an empty array for that step
            like = next((v for v in vals if v is not None), np.zeros(0))
            vals = [np.zeros(0, like.dtype) if v is None else v for v in vals]
        out[f"{prefix}/{k}"] = np.concatenate([np.ravel(v) for v in vals])
        out[f"{prefix}/{k}.shape"] = np.array([np.shape(v) for v in vals], np.int64)
    for i, r in enumerate(recs):
        out[f"{prefix}/rec{i}"] = r
    return out


#: Key marking a recording of the small layout.
SMALL_KEY = "_layout/small"


def compute(small: bool = False) -> dict[str, np.ndarray]:
    """Every array of the recording, run now."""
    data = {}
    for name, cfg, b, seed, steps in workloads(small):
        frames, recs = run_workload(cfg, b, seed, steps)
        data.update((pack if small else flatten)(frames, recs, name))
    if small:
        data[SMALL_KEY] = np.array(True)
    return data


def record(path, small: bool = False) -> int:
    """Run the workloads and write them to ``path`` (compressed); returns the array count."""
    data = compute(small)
    np.savez_compressed(path, **data)
    return len(data)


def check(path, max_report: int = 20) -> tuple[list[str], int]:
    """Re-run the workloads of the recording at ``path`` (small or full layout, from the file)
    and compare every array exactly.  Returns ``(problems, n_checked)``: one line per differing,
    missing or extra array (differences stop being reported after ``max_report``); empty when
    everything is bit for bit equal."""
    with np.load(path, allow_pickle=False) as z:
        ref = {k: z[k] for k in z.files}
    data = compute(small=SMALL_KEY in ref)
    problems = []
    bad = 0
    for k, r in ref.items():
        if k not in data:
            continue
        a = data[k]
        if a.shape != r.shape or a.dtype != r.dtype:
            problems.append(f"SHAPE/DTYPE {k}: {a.shape} {a.dtype} vs {r.shape} {r.dtype}")
            bad += 1
        elif not np.array_equal(a, r, equal_nan=a.dtype.kind == "f"):
            if a.dtype.names is None and a.dtype.kind in "fc":
                fin = np.isfinite(r) & np.isfinite(a)
                dev = np.abs(a - r)[fin].max() if fin.any() else np.nan
                problems.append(f"DIFF {k}: max |dev| {dev:.3g}, inf pattern equal "
                                f"{np.array_equal(np.isfinite(a), np.isfinite(r))}")
            else:
                problems.append(f"DIFF {k}")
            bad += 1
        if bad > max_report:
            break
    problems += [f"MISSING {k}" for k in sorted(set(ref) - set(data))]
    problems += [f"EXTRA {k}" for k in sorted(set(data) - set(ref))]
    return problems, len(ref)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=("record", "check"))
    ap.add_argument("path")
    ap.add_argument("--small", action="store_true",
                    help="record the small workloads (check reads the layout from the file)")
    args = ap.parse_args()
    if args.mode == "record":
        n = record(args.path, small=args.small)
        print(f"recorded {n} arrays to {args.path}")
        return
    problems, n = check(args.path)
    bad = [p for p in problems if p.startswith(("DIFF", "SHAPE"))]
    missing = [p for p in problems if p.startswith("MISSING")]
    extra = [p for p in problems if p.startswith("EXTRA")]
    for p in bad:
        print(p)
    print(f"checked {n} arrays: {len(bad)} differ, {len(missing)} missing, "
          f"{len(extra)} extra")
    sys.exit(1 if problems else 0)


if __name__ == "__main__":
    main()
