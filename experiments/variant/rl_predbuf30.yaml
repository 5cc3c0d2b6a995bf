# @package _global_
# Screen (round 16, issue 27): rl_predbuf with the predicted-intrusion cost 30 per step (its box
# 200 m higher than C2).  Hypothesis: the dose matters (3 -> 10 moved the two training seeds'
# 2x validation mean from 82.9 to 84.4 % solved, 1x level), so 30 moves it further.
defaults:
  - rl_predbuf
variant: rl_predbuf30
reward:
  predicted_penalty: -30.0
