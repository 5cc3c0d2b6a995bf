# @package _global_
# Imitation only: DAgger from the MVP resolver on the training scenario (K = 0, the paper's
# observation); one critic-only RL update (the actor is the imitation result).  Use with
# training=grid.
variant: dagger_k0
training:
  n_airspaces: 16
  max_updates: 1
  critic_warmup_updates: 1
  imitation:
    rounds: 4
    steps_per_round: 400
