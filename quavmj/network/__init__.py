"""Links between agents (issue 16): the kernels of the neighbour-state and command channels
(latency, loss, range, capacity: :mod:`quavmj.network.links`) and the reachability of the graph
that the links in range leave (:mod:`quavmj.network.connectivity`)."""
