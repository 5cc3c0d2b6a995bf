# @package _global_
# Screen (round 17, issue 27): rl_predbuf30 with the predicted-intrusion box 400 m higher than C2
# instead of 200 m.  Hypothesis: a third of the students' 2x losses of separation still begin
# with one step into a pair exactly H_C2 apart (round 16).  With the 200 m buffer such a pair
# costs 0.25 of the full rate, with 400 m 0.4 (and pairs up to 1000 m apart cost), so the policy
# keeps such pairs further apart before either aircraft changes level.
defaults:
  - rl_predbuf30
variant: rl_predbuf30_z400
reward:
  predicted_buffer_z_m: 400.0
