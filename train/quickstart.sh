#!/usr/bin/env bash
# The README's first command, on a fresh machine: set up .venv, train a policy that visibly learns
# in about two minutes, and evaluate it beside the shipped best learned policy and the rule-based
# baselines on two hours of 1x traffic.  Writes results/quickstart/{summary.csv,summary.md,
# metrics.md,plots/}.  About 3 minutes on a 2-core laptop, set-up included (~2 of them training,
# well under 1 evaluating).
#
# What the rows are (also appended to summary.md):
#   GAT-dagger_k0      trained here: DAgger imitation of the MVP resolver, the paper's observation
#                      (~2 min). Expect MVP-like navigation (few extra maneuvers, ~95 % correct
#                      exits) but nominal-like safety: imitation alone does not learn avoidance.
#   GAT-rl_planner     shipped (results/beyond-teacher/, 5 training seeds there; seed 0 here):
#                      distilled from the memoryless MVP that resolves only conflicts inside the
#                      sector (mvp_goalhold_inside), then PPO under the safety reward, then
#                      distilled from the look-ahead planner and PPO again. The full 24-hour,
#                      25-run figures are in README "Results".
#   noop, nominal, mvp, mvp_vbuf, mvp_goalhold_inside  the rule-based baselines (no action /
#                      greedy to the goal / MVP resolver / MVP detecting with a 200 m vertical
#                      buffer, the best rule / the memoryless MVP the shipped policy was
#                      distilled from).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
  .venv/bin/pip install -q --upgrade pip
  .venv/bin/pip install -q torch==2.13.0
  .venv/bin/pip install -q -e '.[test]'
fi
run_dir=runs/quickstart
shipped=results/beyond-teacher/checkpoints/gat-rl_planner_ens5.pt
rm -rf "$run_dir"
.venv/bin/python train/train.py variant=dagger_k0 training=grid hydra.run.dir="$run_dir"
.venv/bin/python eval/evaluate.py checkpoints="[$run_dir/final.pt,$shipped]" learned_density=all \
    baselines="[noop,nominal,mvp,mvp_vbuf,mvp_goalhold_inside]" densities="[1.0]" seeds="[0,1]" duration_s=7200 \
    out_dir=results/quickstart overwrite=true
cat >> results/quickstart/summary.md <<'EOF'

## What the rows are

- **GAT-dagger_k0** was trained by this quickstart (~2 minutes): DAgger imitation of the MVP
  resolver with the paper's observation. It learns MVP's navigation (few extra maneuvers, high
  correct-exit rate) but not its avoidance: about the nominal controller's share of conflicts
  solved. That is the known limit of imitation with this observation (docs/variants.md).
- **GAT-rl_planner_ens5** is the shipped learned policy: the five training seeds of the best
  recipe flown as one policy (the mean of their networks' logits; no rule or planner at run
  time). Each network's recipe has four stages, `variant=distil_goalhold_inside8
  training=grid`, `variant=rl_goalhold_inside16m training=avoid_fast`, `variant=distil_planner
  training=grid` and `variant=rl_planner training=avoid_fast`: DAgger from the memoryless MVP
  that resolves only the conflicts inside the sector, PPO under the safety reward with a cost
  per maneuver and per wrong exit, DAgger from the look-ahead planner on the student's own
  states, PPO again. It is the best pure learned row of `results/beyond-teacher/` (92.6 % of
  potential conflicts solved, 1.21 losses of separation per hour, 96.1 % correct exits, 11.2 s
  delay and 2.7 extra maneuvers at 1x on 24-hour days, 5 runs; one network of it: 92.3 %, 1.29
  on 25 runs; MVP 83.8 %, 2.96, 95.6 %, 8.5 s and 2.7; README "Results").
- **noop / nominal / mvp / mvp_vbuf / mvp_goalhold_inside** are the rule-based baselines
  (`mvp_vbuf`: MVP detecting conflicts with a 200 m vertical buffer, since on the 100 m
  altitude grid many pairs sit exactly at the separation zone's edge; the best rule, ahead of
  the shipped policy on the protocol: 94.1 % and 0.92 losses of separation per hour at 1x;
  `mvp_goalhold_inside`: MVP whose hold is decided from the present geometry and that leaves
  alone the conflicts beyond the sector's edge, the teacher the shipped policy was distilled
  from). Two 2-hour days are a demonstration,
  not the protocol: the first hour starts from an empty sky and each day holds only a few
  dozen potential conflicts, so a row here can differ from its 24-hour figure by several
  points either way (on these days the shipped policy solves 92.0 %, MVP 88.4 % and mvp_vbuf 93.2 %; on the
  protocol's 24-hour days the shipped policy solves 8.8 points more).
EOF
echo "results: results/quickstart/summary.csv, summary.md, plots/"
