# @package _global_
# Expert iteration, step 1: DAgger with the look-ahead planner's labels (baselines/planner.py:
# 120 s rollouts over mvp_goalhold_inside) on the student's own states, starting from the shipped
# student (rl_goalhold_inside16m) rather than from scratch: the planner is its rule wherever no
# loss of separation lies ahead, so the new information is in the planner's own choices, which
# override_weight up-weights (0.1-0.2 % of the decisions).  The issue on going beyond the rule.
defaults:
  - distil_goalhold_inside8
variant: distil_planner
training:
  init_from: results/learned-control/checkpoints/gat-rl_goalhold_inside16m_seed${seed}.pt
  imitation:
    expert: planner
    rounds: 4
    override_weight: 10.0
