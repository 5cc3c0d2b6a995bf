# @package _global_
# Screen (round 10): the RL stage of rl_planner on denser training traffic (up to 20 aircraft at
# once, 60 an episode, instead of 10 and 30), from the planner-distilled student of the same
# seed, on the hypothesis that learning gains most where the rules fail (2x-3x).  Chosen or
# dropped on validation days (docs/variants.md round 10).
defaults:
  - rl_planner
variant: rl_planner_dense
sim:
  traffic:
    max_concurrent: 20
    max_total: 60
