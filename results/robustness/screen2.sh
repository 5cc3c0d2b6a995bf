#!/usr/bin/env bash
# Robustness screen 2: 6-hour days, validation seeds 1000-1001, 1x and 2x, every option at two strengths and all together.
set -u
C=results/beyond-teacher/checkpoints/gat-rl_planner_seed0.pt
OUT=results/robustness/screen2
declare -A W=(
  [ideal]=""
  [latency1]="world.command_delay_steps=1"
  [latency2]="world.command_delay_steps=2"
  [noncompliant5]="world.noncompliant_fraction=0.05"
  [noncompliant10]="world.noncompliant_fraction=0.1"
  [wind10]="world.wind_east_mps=10 world.wind_gust_std_mps=2"
  [wind20]="world.wind_east_mps=20 world.wind_gust_std_mps=5"
  [response_bluesky]="world.response_accel_mps2=0.71 world.response_climb_mps=7.6 world.response_turn_dps=1.13"
  [response_double]="world.response_accel_mps2=1.42 world.response_climb_mps=15.2 world.response_turn_dps=2.26"
  [all]="world.command_delay_steps=1 world.noncompliant_fraction=0.05 world.wind_east_mps=10 world.wind_gust_std_mps=2 world.response_accel_mps2=0.71 world.response_climb_mps=7.6 world.response_turn_dps=1.13"
)
for name in ideal latency1 latency2 noncompliant5 noncompliant10 wind10 wind20 response_bluesky response_double all; do
  .venv/bin/python eval/evaluate.py "checkpoints=[$C]" learned_density=all "baselines=[nominal,mvp,mvp_goalhold_inside]" \
      "densities=[1.0,2.0]" "seeds=[1000,1001]" duration_s=21600 ${W[$name]} plots=false out_dir=$OUT/$name > /tmp/runs/robust2_$name.log 2>&1
  echo "$name rc=$?"
done
