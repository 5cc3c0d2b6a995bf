# @package _global_
# dagger_cpa6 plus 2 "goal CPA" features per intruder (obs.intruder_features=cpa_goal): the miss
# the aircraft would have if it flew its desired heading, speed and altitude from now on.  Aimed at
# the measured failure of dagger_cpa6: MVP *holds* until a resolved pair is past CPA, a decision
# made from MVP's memory; whether returning to the goal is safe is observable this way.
defaults:
  - dagger_cpa6
variant: dagger_cpa6_goal
obs:
  intruder_features: cpa_goal
