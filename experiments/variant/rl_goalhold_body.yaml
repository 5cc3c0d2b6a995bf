# @package _global_
# RL after distillation: the fast avoidance PPO path (use with training=avoid_fast) under the
# safety reward on mixed 0.5-2x Poisson traffic, from the distilled student of the memoryless MVP
# of the same seed (results/learned-control/checkpoints/gat-distil_goalhold_body_seed<seed>.pt)
# with its observation, KL anchor 0.1 to it.  A pure learned controller.  Confirmed with 5
# training seeds at 170 updates (≥ 10 M aircraft-steps each; results/learned-control/).
defaults:
  - avoid_gat_free
variant: rl_goalhold_body
training:
  init_from: results/learned-control/checkpoints/gat-distil_goalhold_body_seed${seed}.pt
  max_updates: 170
obs:
  intruder_features: cpa_goal_body
  summary: true
