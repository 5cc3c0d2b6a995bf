# @package _global_
# The shipped policy's last stage (with training=avoid_fast): expert iteration, step 2, the best
# recipe's RL stage (PPO under reward=safety, KL-anchored to its start) from the
# planner-distilled student distil_planner of the same seed, 160 updates (about 10.5 M
# aircraft-steps).  The recipe: distil_goalhold_inside8 -> rl_goalhold_inside16m ->
# distil_planner -> rl_planner (README "Train"; round 9 of docs/variants.md).
defaults:
  - rl_goalhold_inside16m
variant: rl_planner
training:
  init_from: results/beyond-teacher/checkpoints/gat-distil_planner_seed${seed}.pt
  max_updates: 160
