# @package _global_
# rl_goalhold_dense run on to the issue-17 budget of >= 10 M aircraft-steps per training seed:
# the same recipe (PPO under the safety reward, maneuver -2, exit -20, KL anchor 0.1, from the
# distil_goalhold_dense6 student of the same seed), 160 updates instead of 100 (about 10.7 M
# aircraft-steps).  A resumed run equals the uninterrupted one, so the published checkpoints were
# made by resuming the 100-update runs (results/learned-control/COMMANDS.md).  A pure learned
# controller.  Round 8 of docs/variants.md.
defaults:
  - rl_goalhold_dense
variant: rl_goalhold_dense10m
training:
  max_updates: 160
