# @package sim.world
# The paper's ideal world (the default): commands take effect at once, every pilot complies, no
# wind.  It sets nothing: every field of WorldConfig (marl_atc/sim/config.py) defaults to off.
