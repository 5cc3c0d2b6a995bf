# @package _global_
# dagger_k0 with 4 intruders' CPA features (10 each, ordered by threat).
defaults:
  - dagger_k0
variant: dagger_cpa4
obs:
  n_intruders: 4
  intruder_features: cpa
