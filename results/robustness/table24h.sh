#!/usr/bin/env bash
# The robustness table on the test days: 24-hour days, evaluation seeds 0-4, 1x and 2x, every
# column of worlds.sh; nominal, MVP and the teacher (1 x 5 runs each) and the shipped learned
# policy GAT-rl_planner, training seed 0 (1 x 5 runs: the 5 x 5 for learned rows is not
# flown, see README.md).  ONLY="ideal noise150" flies only those columns.  About 4 minutes per
# column here on one core.
set -u
C=results/beyond-teacher/checkpoints/gat-rl_planner_seed0.pt
OUT=results/robustness/table24h
source results/robustness/worlds.sh
mkdir -p /tmp/runs
for name in ${ONLY:-$COLUMNS}; do
  .venv/bin/python eval/evaluate.py "checkpoints=[$C]" learned_density=all "baselines=[nominal,mvp,mvp_goalhold_inside]" \
      "densities=[1.0,2.0]" plots=false progress=false ${W[$name]} out_dir=$OUT/$name > /tmp/runs/robust24_$name.log 2>&1
  echo "$name rc=$?"
done
