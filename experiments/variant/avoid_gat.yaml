# @package _global_
# Learned avoidance, GAT: PPO under the safety reward on mixed 0.5-2x Poisson traffic, with a
# KL anchor to a policy imitated from MVP (training=avoid_ppo), starting from the committed
# DAgger-on-MVP checkpoints of the same seed (results/best-variant/checkpoints/
# gat-dagger_cpa6_goal_seed<seed>.pt: 6 intruders' CPA and goal-CPA features, the
# `dagger_cpa6_goal` recipe; `variant=avoid_gat_scratch` re-runs that imitation first).  A pure
# learned controller: no rule-based resolver acts at run time.
defaults:
  - override /training: avoid_ppo
  - override /reward: safety
  - override /traffic: poisson_mixed
variant: avoid_gat
training:
  init_from: results/best-variant/checkpoints/gat-dagger_cpa6_goal_seed${seed}.pt
obs:
  n_intruders: 6
  intruder_features: cpa_goal
