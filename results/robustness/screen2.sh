#!/usr/bin/env bash
# Robustness screen 2: 6-hour days, validation seeds 1000-1001, 1x and 2x, every option at two strengths and all together.
# Surveillance noise (surveillance.*) reaches every controller, rules included; all_noise is all with noise150.
# ONLY="noise150 noise500" bash results/robustness/screen2.sh flies only those columns.
set -u
C=results/beyond-teacher/checkpoints/gat-rl_planner_seed0.pt
OUT=results/robustness/screen2
source results/robustness/worlds.sh
for name in ${ONLY:-$COLUMNS}; do
  .venv/bin/python eval/evaluate.py "checkpoints=[$C]" learned_density=all "baselines=[nominal,mvp,mvp_goalhold_inside]" \
      "densities=[1.0,2.0]" "seeds=[1000,1001]" duration_s=21600 ${W[$name]} plots=false out_dir=$OUT/$name > /tmp/runs/robust2_$name.log 2>&1
  echo "$name rc=$?"
done
