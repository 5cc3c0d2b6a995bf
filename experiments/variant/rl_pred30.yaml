# @package _global_
# Control (round 16, issue 27): rl_predbuf30 without its buffer (the predicted-intrusion cost
# 30 per step, measured in the C2 box).  Is rl_predbuf30's gain the buffer, or only a heavier
# cost on predicted intrusions?
defaults:
  - rl_predbuf30
variant: rl_pred30
reward:
  predicted_buffer_z_m: 0.0
