"""Bit-for-bit regression check of the simulation core (a tool for performance work).

``record`` runs a set of fixed, seeded workloads (training traffic with random actions at several
batch sizes, a 24-hour Poisson day slice with slot growth, the IPR prediction path, the
permanent-uncontrollable option, a dense scenario) and stores, per step, every public state
array and every ``StepResult`` field.  ``check`` re-runs them and reports the first difference
(exact comparison; the maximum absolute deviation is printed when not exact).

Run: ``.venv/bin/python benchmarks/golden.py record /tmp/golden.npz`` before an optimisation and
``.venv/bin/python benchmarks/golden.py check /tmp/golden.npz`` after it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from marl_atc.sim import BatchedAirspace, SimConfig, observations  # noqa: E402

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


def workloads():
    """(name, config, n_airspaces, seed, n_steps) of every checked run."""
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


def run_workload(cfg, b, seed, steps):
    sim = BatchedAirspace(cfg, n_airspaces=b)
    sim.reset(seed=seed)
    rng = np.random.default_rng(seed + 1)
    frames = []
    for t in range(steps):
        acts = rng.integers(0, 7, size=(b, 256))[:, :sim.n_slots]
        res = sim.step(acts)
        frame = {f"s.{k}": np.array(getattr(sim, k)) for k in STATE}
        frame.update({f"r.{k}": np.array(getattr(res, k)) for k in RESULT})
        frame["obs"] = observations(sim, cfg.airspace, 4)
        frame["mask"] = sim.action_mask()
        frame["adj"] = np.stack(sim.adjacency())
        frames.append(frame)
        if sim.done.all():
            sim.reset(mask=sim.done)
        elif t % 97 == 50 and b > 1:
            sim.reset(mask=np.arange(b) == 0)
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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=("record", "check"))
    ap.add_argument("path")
    args = ap.parse_args()
    data = {}
    for name, cfg, b, seed, steps in workloads():
        frames, recs = run_workload(cfg, b, seed, steps)
        data.update(flatten(frames, recs, name))
    if args.mode == "record":
        np.savez_compressed(args.path, **data)
        print(f"recorded {len(data)} arrays to {args.path}")
        return
    ref = np.load(args.path, allow_pickle=False)
    bad = 0
    missing = set(ref.files) - set(data)
    extra = set(data) - set(ref.files)
    for k in ref.files:
        if k not in data:
            continue
        a, r = data[k], ref[k]
        if a.shape != r.shape or a.dtype != r.dtype:
            print(f"SHAPE/DTYPE {k}: {a.shape} {a.dtype} vs {r.shape} {r.dtype}")
            bad += 1
        elif not np.array_equal(a, r, equal_nan=a.dtype.kind == "f"):
            if a.dtype.names is None and a.dtype.kind in "fc":
                fin = np.isfinite(r) & np.isfinite(a)
                dev = np.abs(a - r)[fin].max() if fin.any() else np.nan
                print(f"DIFF {k}: max |dev| {dev:.3g}, "
                      f"inf pattern equal {np.array_equal(np.isfinite(a), np.isfinite(r))}")
            else:
                print(f"DIFF {k}")
            bad += 1
        if bad > 20:
            break
    print(f"checked {len(ref.files)} arrays: {bad} differ, {len(missing)} missing, "
          f"{len(extra)} extra")
    sys.exit(1 if bad or missing or extra else 0)


if __name__ == "__main__":
    main()
