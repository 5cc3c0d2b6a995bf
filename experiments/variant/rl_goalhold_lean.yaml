# @package _global_
# rl_goalhold_body, fine-tuned further with the efficiency terms of the reward: a cost per
# maneuver (each action other than "no action") and a one-off cost for exiting away from the
# desired state, the two 1x targets (extra maneuvers <= 5, correct exits >= 95 %) that the
# safety reward does not pay for.  Starts from the RL checkpoint of the same seed
# (results/learned-control/checkpoints/gat-rl_goalhold_body_seed<seed>.pt), KL-anchored to it.
# A pure learned controller.  Round 6 of docs/variants.md.
defaults:
  - rl_goalhold_body
variant: rl_goalhold_lean
training:
  init_from: results/learned-control/checkpoints/gat-rl_goalhold_body_seed${seed}.pt
  max_updates: 40
reward:
  maneuver_penalty: -2.0
  exit_penalty: -20.0
