# @package _global_
# Best recipe, stage 2 (with training=avoid_fast): PPO from the stage-1 student of the same seed.
defaults:
  - override /training: avoid_ppo
  - override /reward: safety
  - override /traffic: poisson_mixed
variant: rl_goalhold_inside16m
training:
  init_from: results/learned-control/checkpoints/gat-distil_goalhold_inside8_seed${seed}.pt
  max_updates: 240            # about 16 M aircraft-steps per training seed
  lr_actor: 1.0e-4
  anchor_kl_coef: 0.1         # KL anchor to the start policy
obs:
  n_intruders: 6
  intruder_features: cpa_goal_body
  summary: true
  exit_time: true
reward:
  maneuver_penalty: -2.0
  exit_penalty: -20.0
