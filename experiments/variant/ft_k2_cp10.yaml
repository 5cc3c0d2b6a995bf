# @package _global_
# ft_cp10 with the 2 nearest intruders' features added to each observation (the warm start
# widens the input layer with zero weights, so training starts from the grid policy's function).
defaults:
  - ft_cp10
variant: ft_k2_cp10
obs:
  n_intruders: 2
