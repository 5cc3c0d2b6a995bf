# @package _global_
# Screen (round 10): the RL stage of rl_planner run 160 updates longer, from the rl_planner
# checkpoint of the same seed (KL-anchored to it), on the hypothesis that the RL curve had not
# flattened at 160 updates.  Chosen or dropped on validation days (docs/variants.md round 10).
defaults:
  - rl_planner
variant: rl_planner_long
training:
  init_from: results/beyond-teacher/checkpoints/gat-rl_planner_seed${seed}.pt
  max_updates: 160
