# @package sim.world
# Response: speed, climb/descent and turn reach their commands at BlueSky's rates instead of
# within a decision step (docs/design.md, "World options").  The numbers are those that
# eval/bluesky_probe.py measured on BlueSky 1.1.1's B744 at 8000 m and 230 m/s TAS
# (docs/bluesky.md, "What transfers and what does not"):
#   +5 m/s TAS in 7.0 s           -> 5 / 7.0 ≈ 0.71 m/s²
#   peak climb rate 7.6 m/s       -> 100 m in 13.2 s here (BlueSky: 15.5 s), 600 m in 79 s (81 s)
#   turn rate 1.13 °/s            -> 5° in 4.4 s (BlueSky: 4.5 s)
response_accel_mps2: 0.71
response_climb_mps: 7.6
response_turn_dps: 1.13
