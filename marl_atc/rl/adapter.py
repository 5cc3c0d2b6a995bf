def fully_connected_adjacency(*a): pass
class PettingZooGraphAdapter: pass
