# @package _global_
# dagger_cpa6_rl_dense with the predicted-separation potential (reward.predicted_conflict_potential
# = 2: a maneuver that widens a predicted miss is paid at once) and actor lr 3e-4.
defaults:
  - dagger_cpa6_rl_dense
variant: dagger_cpa6_rl_sep
training:
  lr_actor: 3.0e-4
reward:
  predicted_conflict_potential: 2.0
