# @package _global_
# Screen (round 16, issue 27): rl_predbuf30 with the crash penalty scaled as its cost was
# (-5000 instead of -500).  Hypothesis: rl_predbuf30 crashes in dense traffic (3 of 25 test runs
# at 3x) because a cost of 30 per step on a deep predicted intrusion, paid until the pair
# separates, exceeds the 500 of a crash within 17 steps, and a crash ends the aircraft's costs;
# with the crash ten times dearer that never pays, and the crashes go.
defaults:
  - rl_predbuf30
variant: rl_predbuf30_crash
reward:
  crash_penalty: -5000.0
