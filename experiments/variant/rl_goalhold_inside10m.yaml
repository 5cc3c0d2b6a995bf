# @package _global_
# rl_goalhold_dense10m's RL (PPO under the safety reward with maneuver -2 and exit -20, KL
# anchor 0.1, 160 updates, >= 10 M aircraft-steps) from the distil_goalhold_inside8 student of
# the same seed (results/learned-control/checkpoints/gat-distil_goalhold_inside8_seed<seed>.pt),
# whose teacher resolves only the conflicts that begin inside the sector.  A pure learned
# controller.  Round 8 of docs/variants.md.
defaults:
  - rl_goalhold_dense10m
variant: rl_goalhold_inside10m
obs:
  exit_time: true    # the student's own observation
training:
  init_from: results/learned-control/checkpoints/gat-distil_goalhold_inside8_seed${seed}.pt
