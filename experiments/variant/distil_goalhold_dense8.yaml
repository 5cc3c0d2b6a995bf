# @package _global_
# distil_goalhold_dense6 with two more DAgger rounds (8): the round-7 screen stopped 2.7 points
# below its teacher with the training accuracy still rising (0.965, 0.974, 0.980 in rounds 4-6).
# Round 8 of docs/variants.md.
defaults:
  - distil_goalhold_dense
variant: distil_goalhold_dense8
training:
  imitation:
    rounds: 8
