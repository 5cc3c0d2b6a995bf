#!/usr/bin/env bash
# The README's first command: set up a virtual environment, train a GAT policy briefly, evaluate
# it beside the MVP and no-action baselines on two hours of 1x traffic, and write the CSVs and
# plots to results/quickstart/.  About 5 minutes on a 2-core laptop.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
  .venv/bin/pip install -q --upgrade pip
  .venv/bin/pip install -q torch==2.13.0
  .venv/bin/pip install -q -e '.[test]'
fi
run_dir=runs/quickstart
rm -rf "$run_dir"
.venv/bin/python train/train.py training=quick training.lr_actor=1e-3 training.max_updates=300 \
    hydra.run.dir="$run_dir"
.venv/bin/python eval/evaluate.py checkpoints="[$run_dir/final.pt]" learned_density=all \
    baselines="[noop,mvp]" densities="[1.0]" seeds="[0,1]" duration_s=7200 \
    out_dir=results/quickstart overwrite=true
echo "results: results/quickstart/summary.csv, summary.md, plots/"
