# @package _global_
# Screen (round 16, issue 27): rl_predbuf with the predicted-intrusion cost 10 per step instead of
# 3 (reward.predicted_penalty), its box still 200 m higher than C2.  Hypothesis: rl_predbuf cut
# the steps into pairs exactly H_C2 apart at 2x (27 -> 21 and 26 -> 17 on three validation days
# for training seeds 0 and 1) but not to mvp_vbuf's 0, and left 1x level; a heavier cost teaches
# the whole of the buffer in the same 80 updates.
defaults:
  - rl_predbuf
variant: rl_predbuf10
reward:
  predicted_penalty: -10.0
