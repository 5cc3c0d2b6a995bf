# @package _global_
# distil_goalhold_dense with 6 DAgger rounds instead of 4: the imitation data is collected at 2x
# Poisson traffic and the resolution samples (teacher's action differs from nominal) weigh 3
# times in the loss.  The 1x students of distil_goalhold_body agree with their teacher on about
# a third of its conflict steps: at 1x the teacher resolves so well that its days hold few
# conflict states (about 6 % of the samples).  Round 7 of docs/variants.md.
defaults:
  - distil_goalhold_dense
variant: distil_goalhold_dense6
training:
  imitation:
    rounds: 6
