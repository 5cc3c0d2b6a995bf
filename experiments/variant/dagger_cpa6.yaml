# @package _global_
# DAgger from MVP on evaluation-like Poisson traffic (1x, 2-hour episodes, other seeds than any
# evaluation) with 6 intruders' CPA features.  Use with training=grid.
variant: dagger_cpa6
training:
  max_updates: 1
  critic_warmup_updates: 1
  imitation:
    rounds: 4
    steps_per_round: 720
    epochs: 6
    traffic: poisson
    episode_s: 7200.0
    n_airspaces: 8
obs:
  n_intruders: 6
  intruder_features: cpa
