# @package _global_
# Screen (round 10): rl_planner with a quarter of the maneuver cost (-0.5 instead of -2 per
# maneuver), on the hypothesis that the cost trades safety for fewer maneuvers while the
# extra-maneuver figure (2.5 at 1x) has room below its target (3.5).  docs/variants.md round 10.
defaults:
  - rl_planner
variant: rl_planner_mnvr05
reward:
  maneuver_penalty: -0.5
