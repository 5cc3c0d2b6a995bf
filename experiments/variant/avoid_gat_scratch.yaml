# @package _global_
# avoid_gat without the committed warm start: the dagger_cpa6_goal imitation phase (DAgger from
# MVP on Poisson 1x traffic, 4 rounds) runs first, then the same PPO fine-tuning.
defaults:
  - avoid_gat
variant: avoid_gat_scratch
training:
  init_from: null
  imitation:
    rounds: 4
    steps_per_round: 720
    epochs: 6
    traffic: poisson
    episode_s: 7200.0
    n_airspaces: 8
