# @package _global_
# Control (round 16, issue 27): rl_predbuf30's weight (predicted-intrusion cost 30 per step)
# without its buffer (the C2 box).  Is rl_predbuf30's gain the buffer, or only a heavier cost
# on predicted intrusions?
defaults:
  - rl_planner
variant: rl_pred30
training:
  init_from: results/beyond-teacher/checkpoints/gat-rl_planner_seed${seed}.pt
  max_updates: 80
reward:
  predicted_penalty: -30.0
