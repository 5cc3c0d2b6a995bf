# @package _global_
# distil_goalhold with the 3 own summaries over all intruders (obs.summary): the teacher's hold
# variable (the smallest goal-CPA closeness) is seen even when its intruder is not among the 6
# shown (9 % of the teacher's holds at 1x).
defaults:
  - distil_goalhold
variant: distil_goalhold_sum
obs:
  summary: true
