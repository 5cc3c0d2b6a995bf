# @package _global_
# Screen (round 16, issue 27): rl_predbuf with the predicted-intrusion cost 100 per step (its
# box 200 m higher than C2).  Hypothesis: the dose still matters (3 -> 10 -> 30 moved the two
# training seeds' 2x validation mean from 82.9 to 84.4 to 85.7 % solved, 1x level).
defaults:
  - rl_predbuf
variant: rl_predbuf100
reward:
  predicted_penalty: -100.0
