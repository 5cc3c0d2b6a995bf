# @package _global_
# Screen (round 10): rl_planner with twice the penalty per loss of separation (-200 instead of
# -100 once per entry into another aircraft's C2), on the hypothesis that the RL stage still
# weighs separation too lightly against the goal and efficiency terms.  docs/variants.md round 10.
defaults:
  - rl_planner
variant: rl_planner_los200
reward:
  los_penalty: -200.0
