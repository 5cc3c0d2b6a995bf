"""Training throughput (collection + GAE + update) in aircraft-steps per second, per graph layer.

    python train/throughput.py [--layers gat gcn] [--updates 8] [--n-airspaces 16] [--steps 32]
                               [--threads 2] [--device cpu]

Runs ``--updates`` A2C updates per layer into a temporary directory and reports the mean over all
updates but the first (start-up, allocator warm-up).  An aircraft-step is one present aircraft in
one 5-s decision step; an airspace-step is one env step of one airspace.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path


def measure(layer: str, updates: int, n_airspaces: int, steps: int, threads: int,
            device: str) -> dict[str, float]:
    """Run ``updates`` updates; return mean aircraft- and airspace-steps/s (first one dropped)."""
    from marl_atc.training import train
    from marl_atc.training.config import TrainConfig, TrainingConfig
    from marl_atc.training.loggers import read_csv_scalar

    with tempfile.TemporaryDirectory() as tmp:
        cfg = TrainConfig(run_dir=tmp, device=device, num_threads=threads,
                          checkpoint_every=10**9)
        cfg.model.layer = layer
        cfg.training = TrainingConfig(n_airspaces=n_airspaces, steps_per_batch=steps,
                                      max_updates=updates)
        cfg.logger.progress_bar = False
        train(cfg)
        out = {}
        for name in ("aircraft_steps_per_s", "airspace_steps_per_s"):
            values = [v for _, v in read_csv_scalar(Path(tmp), cfg.logger.exp_name, name)][1:]
            out[name] = sum(values) / len(values)
    return out


def main() -> None:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layers", nargs="+", default=["gat", "gcn"])
    parser.add_argument("--updates", type=int, default=8)
    parser.add_argument("--n-airspaces", type=int, default=16)
    parser.add_argument("--steps", type=int, default=32)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    if args.updates < 2:
        parser.error("--updates must be >= 2 (the first update is not counted)")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"B={args.n_airspaces} T={args.steps} threads={args.threads} device={args.device} "
          f"updates={args.updates} (load average at start {load:.1f})")
    for layer in args.layers:
        r = measure(layer, args.updates, args.n_airspaces, args.steps, args.threads, args.device)
        print(f"{layer}: {r['aircraft_steps_per_s']:8.0f} aircraft-steps/s "
              f"({r['airspace_steps_per_s']:6.1f} airspace-steps/s)")


if __name__ == "__main__":
    main()
