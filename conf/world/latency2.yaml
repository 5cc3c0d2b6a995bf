# @package sim.world
# Command latency: a command takes effect two decision steps (10 s) after it is given; until
# then the aircraft keeps flying its previous commands (docs/design.md, "World options").
command_delay_steps: 2
