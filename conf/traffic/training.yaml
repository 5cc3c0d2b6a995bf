# @package sim.traffic
# The paper's training scenario (§V.C): at most 10 aircraft at once, 30 per episode.  The run's
# `density` (the evaluation day it belongs to) is stored here too; this traffic ignores it.  The
# mode is the schema's default (TrafficConfig.mode = training).
density: ${density}
