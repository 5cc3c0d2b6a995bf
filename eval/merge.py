"""Merge evaluation jobs:  python eval/merge.py OUT_DIR IN_DIR [IN_DIR ...] [--overwrite]

Recomputes summary.csv / summary.md / box plots from the union of the inputs' runs.csv (see
``marl_atc.evaluation.merge``).  To redraw only the box plots of a results directory, use
``eval/plot.py``.
"""

import argparse
import sys

from marl_atc.evaluation.merge import merge_results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir")
    parser.add_argument("inputs", nargs="+")
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args()
    try:
        out = merge_results(args.inputs, args.out_dir, overwrite=args.overwrite)
    except (FileNotFoundError, FileExistsError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
