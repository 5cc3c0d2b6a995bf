# @package _global_
# distil_goalhold_sum with 6 more features per intruder in the own heading frame (relative
# position, relative velocity, horizontal miss vector: along-track and cross-track), so that the
# teacher's turn / speed / climb choice in a conflict is a sign of a feature rather than a
# product of heading and offset (obs.intruder_features=cpa_goal_body).
defaults:
  - distil_goalhold_sum
variant: distil_goalhold_body
obs:
  intruder_features: cpa_goal_body
