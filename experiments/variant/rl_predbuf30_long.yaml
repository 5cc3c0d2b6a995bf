# @package _global_
# Screen (round 17, issue 27): rl_predbuf30 run 80 updates longer, from the rl_predbuf30
# checkpoint of the same seed (KL-anchored to it).  Hypothesis: round 16 stopped at 80 updates
# with the return still rising, and under the buffered cost more RL buys separation (round 10's
# rl_planner_long, under the unbuffered cost, bought fewer maneuvers instead).
defaults:
  - rl_predbuf30
variant: rl_predbuf30_long
training:
  init_from: results/beyond-teacher/checkpoints/gat-rl_predbuf30_seed${seed}.pt
