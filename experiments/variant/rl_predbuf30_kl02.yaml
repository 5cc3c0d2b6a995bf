# @package _global_
# Screen (round 18, issue 27): rl_predbuf30_long2 run 80 updates longer with the KL anchor to
# the start 5x weaker (0.02 instead of 0.1), from the rl_predbuf30_long2 checkpoint of the same
# seed.  Hypothesis: the edge step the students keep (an aircraft stepping back to its level
# over another one exactly H_C2 away, round 17 §1) is the imitated teacher's, and the anchor
# holds it: three ways of teaching the step away under the 0.1 anchor did not remove it, and
# under the buffered cost a weaker anchor lets RL trade the teacher's habit for separation
# (round 7's weaker anchor bought exits, under a reward that priced exits).
defaults:
  - rl_predbuf30
variant: rl_predbuf30_kl02
training:
  init_from: results/beyond-teacher/checkpoints/gat-rl_predbuf30_long2_seed${seed}.pt
  anchor_kl_coef: 0.02
