# @package _global_
# Round 4: DAgger from the memoryless MVP whose hold is read off the present geometry
# (baselines/mvp_hold.py, rule "goal": hold only while returning to the goal now would bring an
# intruder within 1.5 R' and 1.5 H').  Every input of that rule is among the cpa_goal intruder
# features, so unlike MVP's memory the teacher is a function of what the student observes.
defaults:
  - dagger_cpa6_goal
variant: distil_goalhold
training:
  imitation:
    expert: mvp_goalhold
