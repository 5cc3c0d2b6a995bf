# @package _global_
# avoid_gat with more freedom for RL: a 5x weaker KL anchor (0.1) and a 3x larger actor lr
# (1e-4), so PPO can move further from the imitated policy.
defaults:
  - avoid_gat
variant: avoid_gat_free
training:
  lr_actor: 1.0e-4
  anchor_kl_coef: 0.1
