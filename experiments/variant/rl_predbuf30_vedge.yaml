# @package _global_
# Screen (round 18, issue 27): rl_predbuf30_long2 run 80 updates longer with the vertical-edge
# clearances observed (obs.vertical_edge, the input layer widened with zero weights, so it
# starts as rl_predbuf30_long2), from the rl_predbuf30_long2 checkpoint of the same seed.
# Hypothesis: the edge step is now priced (the buffered predicted cost) but hard to see (the
# intruder features are scaled by the C1 size, so 600 m and 700 m apart differ by little); in
# round 15 the clearance was in view but unpriced (rl_vedge, dropped), and the two together
# let RL remove the step.
defaults:
  - rl_predbuf30
variant: rl_predbuf30_vedge
training:
  init_from: results/beyond-teacher/checkpoints/gat-rl_predbuf30_long2_seed${seed}.pt
obs:
  vertical_edge: true
