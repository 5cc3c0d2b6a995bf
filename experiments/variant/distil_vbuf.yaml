# @package _global_
# Screen (round 15, issue 27): DAgger from the buffered hold rule mvp_goalhold_inside_vbuf (the
# teacher with a 200 m vertical buffer in its conflict detection: on the 100 m altitude grid a
# pair exactly H_C2 apart is no conflict for the C2 box, yet one altitude step from a loss of
# separation), starting from the shipped student rl_planner.  Hypothesis: the buffered teacher
# solves 2.4-8.8 points more than the unbuffered one on the validation days (1x-2x), so its
# labels on the student's own states lift the student by as much; the student already copies
# its teacher to within a point.  Four rounds, as distil_planner.
defaults:
  - distil_goalhold_inside8
variant: distil_vbuf
training:
  init_from: results/beyond-teacher/checkpoints/gat-rl_planner_seed${seed}.pt
  imitation:
    expert: mvp_goalhold_inside_vbuf
    rounds: 4
