# @package _global_
# distil_goalhold_body with more conflict samples: the teacher resolves so well that its own
# days hold few conflict states (about 6 % of the samples at 1x), and the students agree with it
# on fewer than half of them.  The imitation data is collected at 2x Poisson traffic and the
# resolution samples (teacher's action differs from nominal) weigh 3 times in the loss.
defaults:
  - distil_goalhold_body
variant: distil_goalhold_dense
training:
  imitation:
    density: 2.0
    avoidance_weight: 3.0
