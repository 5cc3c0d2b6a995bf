# @package _global_
# Screen (round 17, issue 27): rl_predbuf30_long run 80 updates longer again, from the
# rl_predbuf30_long checkpoint of the same seed (240 updates under the buffered cost in all).
# Hypothesis: the second 80 updates still bought separation (round 17 §1), so the curve has not
# flattened.
defaults:
  - rl_predbuf30
variant: rl_predbuf30_long2
training:
  init_from: results/beyond-teacher/checkpoints/gat-rl_predbuf30_long_seed${seed}.pt
