#!/usr/bin/env bash
# The robustness table on the test days: 24-hour days, evaluation seeds 0-4, 1x and 2x, every
# column of worlds.sh.  Rows: nominal, MVP, mvp_vbuf and the teacher mvp_goalhold_inside (1 x 5 runs each);
# the shipped learned row GAT-rl_planner_ens5 (one policy, 1 x 5); its five members
# GAT-rl_planner, training seeds 0-4 (5 x 5); and the response-world student GAT-rl_response_cmd
# (training seed 0, 1 x 5; the only seed of that chain trained to the end, README.md).
# ONLY="ideal noise150" flies only those columns; OUT moves the output.  About 12 minutes per
# column on one idle core here.  rl_planner seeds 1-4 are not tracked: COMMANDS.md in
# results/beyond-teacher regenerates them (or `git show 6464239^:<path>` restores them).
set -u
B=results/beyond-teacher/checkpoints
MEMBERS="$B/gat-rl_planner_seed0.pt,$B/gat-rl_planner_seed1.pt,$B/gat-rl_planner_seed2.pt,$B/gat-rl_planner_seed3.pt,$B/gat-rl_planner_seed4.pt"
# WITH_MEMBERS=0 leaves the five members out (about half of a column's compute).
if [ "${WITH_MEMBERS:-1}" = 1 ]; then M="$MEMBERS,"; else M=""; fi
C="$B/gat-rl_planner_ens5.pt,${M}results/robustness/checkpoints/gat-rl_response_cmd_seed0.pt"
OUT=${OUT:-results/robustness/table24h}
source results/robustness/worlds.sh
mkdir -p /tmp/runs
for name in ${ONLY:-$COLUMNS}; do
  .venv/bin/python eval/evaluate.py "checkpoints=[$C]" learned_density=all "baselines=[nominal,mvp,mvp_vbuf,mvp_goalhold_inside]" \
      "densities=[1.0,2.0]" "seeds=[0,1,2,3,4]" duration_s=86400 plots=false progress=false ${W[$name]} \
      out_dir=$OUT/$name > /tmp/runs/robust24_$name.log 2>&1
  echo "$name rc=$?"
done
