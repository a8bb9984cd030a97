"""Assumption 3 on a time-varying graph: does every agent still hear the leader?

The consensus (34) needs a spanning tree rooted at the leader (controllers/README.md §4,
Assumption 3). With links out of range gone from the graph, :func:`leader_reaches_all` checks,
on the in-neighbour CSR lists of the formation graph with a ``live`` flag per edge, whether every
agent is reached from the leader (pinned agents, then along live edges j -> i).
"""

from __future__ import annotations

import numba

__all__ = ["leader_reaches_all"]


@numba.njit(cache=True)
def leader_reaches_all(indptr, indices, live, pin, seen) -> bool:
    """True when every agent is reached from the leader; ``seen (N,) bool`` is scratch.

    Relaxation over the in-edges until nothing changes: O(E · depth), run only when a link's
    liveness changes."""
    n = pin.shape[0]
    for i in range(n):
        seen[i] = pin[i] > 0
    changed = True
    while changed:
        changed = False
        for i in range(n):
            if seen[i]:
                continue
            for e in range(indptr[i], indptr[i + 1]):
                if live[e] > 0 and seen[indices[e]]:
                    seen[i] = True
                    changed = True
                    break
    for i in range(n):
        if not seen[i]:
            return False
    return True
