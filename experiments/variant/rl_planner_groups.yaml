# @package _global_
# Screen (round 11): rl_planner on training traffic that also holds groups: 30 % of the arrivals
# are 3-4 aircraft converging on one point (within +-20 s) instead of pairs
# (TrafficConfig.group_fraction).  Hypothesis: the students fail on multi-aircraft encounters
# and in busy sectors because training spawned only pairs; meeting groups in RL teaches the
# resolutions the pairs never need.  docs/variants.md round 11.
defaults:
  - rl_planner
variant: rl_planner_groups
sim:
  traffic:
    group_fraction: 0.3
    group_time_spread_s: 20.0
