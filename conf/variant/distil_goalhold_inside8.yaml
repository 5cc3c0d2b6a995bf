# @package _global_
# distil_goalhold_dense8 from the teacher that resolves only the conflicts that begin inside the
# sector (mvp_goalhold_inside: MVPConfig.inside_only).  That teacher is mvp_goalhold's equal on
# safety at 1x and exits correctly 95.7 % of the time against 94.7 %: the holds and resolutions
# for conflicts predicted after one of the pair has left were the wrong exits a student copied.
# Whether a conflict begins before the own exit is the new teacher's decision variable, so the
# student also observes its exit times (obs.exit_time).
# Round 8 of docs/variants.md.
defaults:
  - distil_goalhold_dense8
variant: distil_goalhold_inside8
obs:
  exit_time: true
training:
  imitation:
    expert: mvp_goalhold_inside
