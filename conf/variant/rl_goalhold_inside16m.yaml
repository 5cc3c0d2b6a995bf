# @package _global_
# rl_goalhold_inside10m run on to 240 PPO updates (about 16 M aircraft-steps per training seed):
# the round-8 screen of whether more RL lowers the losses of separation further (round 8 of
# docs/variants.md).  A resumed run equals the uninterrupted one, so the screen resumes the
# 160-update runs.  A pure learned controller.
defaults:
  - rl_goalhold_inside10m
variant: rl_goalhold_inside16m
training:
  max_updates: 240
