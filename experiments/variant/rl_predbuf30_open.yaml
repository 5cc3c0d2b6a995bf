# @package _global_
# Screen (round 17, issue 27): rl_predbuf30 with the predicted-intrusion cost also paid for pairs
# no longer approaching, at their current separation (reward.predicted_opening).  Hypothesis:
# 15 of rl_predbuf30 seed 0's 18 edge steps (2x validation days 1000-1002) were into pairs
# horizontally inside R_C2, exactly H_C2 apart and opening, which the cost left free; priced, the
# policy holds its level until the pair is clear, as mvp_vbuf does.
defaults:
  - rl_predbuf30
variant: rl_predbuf30_open
reward:
  predicted_opening: true
