# @package _global_
# RL after the denser distillation: the round-5 recipe (PPO under the safety reward on mixed
# 0.5-2x Poisson traffic, KL anchor 0.1 to the start) with round 6's efficiency terms (a cost per
# maneuver and per wrong exit), from the distil_goalhold_dense6 student of the same seed
# (results/learned-control/checkpoints/gat-distil_goalhold_dense6_seed<seed>.pt), which is within
# about 3 points of its teacher before any RL.  A pure learned controller.  Round 7 of
# docs/variants.md.
defaults:
  - rl_goalhold_body
variant: rl_goalhold_dense
training:
  init_from: results/learned-control/checkpoints/gat-distil_goalhold_dense6_seed${seed}.pt
  # 100 updates = 6.7 M aircraft-steps (the seed-0 screen): fewer than round 5's 170, because the
  # student starts within about 3 points of its teacher
  max_updates: 100
reward:
  maneuver_penalty: -2.0
  exit_penalty: -20.0
