# @package sim.world
# Non-compliance: each aircraft is drawn at entry, from its airspace's generator, to ignore every
# command with probability 0.1; the controller does not know which (docs/design.md, "World
# options").
noncompliant_fraction: 0.1
