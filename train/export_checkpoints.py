"""Copy every final.pt of a training sweep as a small evaluation-only checkpoint.

    python train/export_checkpoints.py multirun/paper-grid results/paper-grid/checkpoints
    python train/export_checkpoints.py runs/variants/x results/variants/checkpoints --variant x
    python train/export_checkpoints.py --ensemble OUT.pt A.pt B.pt C.pt [--variant NAME]

Each copy is named ``<layer>_seed<seed>.pt`` (``<layer>-<variant>_seed<seed>.pt`` for a variant
other than "paper") from its stored config (``--variant`` relabels it first), holds the
actor, critic, config and counters (no optimiser/RNG state: it evaluates but cannot resume),
and is written atomically (``marl_atc.checkpoint.export_policy``).

``--ensemble OUT.pt`` instead writes one checkpoint that flies the listed checkpoints' actors
together (the mean of their logits; ``marl_atc.checkpoint.export_ensemble``), named
``<variant>_ens<K>`` unless ``--variant`` is given.
"""

import argparse
import sys
from pathlib import Path

from marl_atc.baselines.registry import variant_suffix
from marl_atc.checkpoint import export_ensemble, export_policy, load_checkpoint


def main() -> None:
    parser = argparse.ArgumentParser(description="export a sweep's final.pt files")
    parser.add_argument("inputs", nargs="+",
                        help="SWEEP_DIR OUT_DIR, or with --ensemble the member checkpoints")
    parser.add_argument("--variant", default=None,
                        help="store this variant name in the copies (method GAT-<variant>)")
    parser.add_argument("--ensemble", type=Path, default=None, metavar="OUT.pt",
                        help="write one ensemble checkpoint of the given checkpoints here")
    args = parser.parse_args()
    if args.ensemble is not None:
        try:
            dst = export_ensemble(args.inputs, args.ensemble, variant=args.variant)
        except (FileNotFoundError, ValueError) as err:
            print(f"error: {err}", file=sys.stderr)
            sys.exit(2)
        print(f"{len(args.inputs)} members -> {dst} ({dst.stat().st_size / 1e6:.2f} MB)")
        return
    if len(args.inputs) != 2:
        parser.error("give SWEEP_DIR OUT_DIR (or --ensemble OUT.pt with member checkpoints)")
    args.sweep_dir, args.out_dir = args.inputs
    found = sorted(Path(args.sweep_dir).rglob("final.pt"))
    if not found:
        print(f"error: no final.pt under {args.sweep_dir}", file=sys.stderr)
        sys.exit(2)
    for src in found:
        cfg = load_checkpoint(src)["config"]
        if args.variant:
            cfg = {**cfg, "variant": args.variant}
        stem = cfg["model"]["layer"] + variant_suffix(cfg)
        dst = Path(args.out_dir) / f"{stem}_seed{cfg['seed']}.pt"
        if dst.exists():
            print(f"error: {dst} exists (two runs with the same layer and seed?)", file=sys.stderr)
            sys.exit(2)
        export_policy(src, dst, variant=args.variant)
        print(f"{src} -> {dst} ({dst.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
