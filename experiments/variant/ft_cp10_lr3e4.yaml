# @package _global_
# ft_cp10 with the specification's actor lr (3e-4) and twice the updates.  Use with training=grid.
defaults:
  - ft_cp10
variant: ft_cp10_lr3e4
training:
  lr_actor: 3.0e-4
  max_updates: 5000
