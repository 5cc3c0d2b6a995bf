# @package _global_
# Screen (round 10): the RL stage of rl_planner on denser training traffic: one-hour Poisson
# episodes whose density is drawn in [1x, 3x] instead of [0.5x, 2x], from the planner-distilled
# student of the same seed, on the hypothesis that learning gains most where the rules fail
# (2x-3x) and that training above the test density helps (issue on going beyond the rule).
# Chosen or dropped on validation days (docs/variants.md round 10).
defaults:
  - rl_planner
variant: rl_planner_dense
sim:
  traffic:
    density: 1.0
    density_max: 3.0
