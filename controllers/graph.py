"""The leader–follower communication graph (README §4, Assumption 3).

``a_ij > 0``: agent i receives agent j's state; ``b_i > 0``: agent i receives the leader.
Γ_i = Σ_j a_ij + b_i. The per-step path uses the CSR neighbour lists (indptr, indices,
weights) so that the consensus sums of (34) cost O(edges), not O(N²).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ["LeaderGraph", "GraphCycleWarning"]


class GraphCycleWarning(UserWarning):
    """A graph with cycles was allowed; README §4 shows such graphs oscillate."""


@dataclass(frozen=True)
class LeaderGraph:
    """Adjacency a_ij ``(N, N)``, pinning b ``(N,)`` and whether cycles are tolerated.

    Validation (Assumption 3): every agent must be reachable from the leader along
    leader → pinned agent → … edges (a spanning tree rooted at the leader), else ValueError
    naming the unreachable agents. A directed cycle (an undirected edge is a 2-cycle) raises
    ValueError unless ``allow_cycles`` is true, in which case a GraphCycleWarning is issued.
    """

    adjacency: Sequence[Sequence[float]]
    pinning: Sequence[float]
    allow_cycles: bool = False

    def __post_init__(self) -> None:
        a, b = self.arrays()
        n = b.shape[0]
        reach = b > 0
        frontier = list(np.flatnonzero(reach))
        while frontier:  # information flows j → i when a_ij > 0
            j = frontier.pop()
            for i in np.flatnonzero(a[:, j] > 0):
                if not reach[i]:
                    reach[i] = True
                    frontier.append(i)
        if not reach.all():
            raise ValueError(
                "graph: no spanning tree rooted at the leader (Assumption 3); agents "
                f"{np.flatnonzero(~reach).tolist()} cannot receive the leader's state"
            )
        cycle = _find_cycle(a > 0)
        if cycle is not None:
            msg = (f"graph: cycle through agents {cycle}; controllers/README.md §4: graphs with cycles make the "
                   "formation oscillate (use a directed acyclic graph)")
            if not self.allow_cycles:
                raise ValueError(msg + " or set allow_cycles=True")
            warnings.warn(msg, GraphCycleWarning, stacklevel=3)
        del n

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Validated ``(a (N,N), b (N,))`` float arrays."""
        a = np.asarray(self.adjacency, dtype=float)
        b = np.asarray(self.pinning, dtype=float)
        if b.ndim != 1 or b.shape[0] < 1:
            raise ValueError(f"graph.pinning: shape {b.shape}, expected (N,)")
        n = b.shape[0]
        if a.shape != (n, n):
            raise ValueError(f"graph.adjacency: shape {a.shape}, expected ({n}, {n})")
        for name, arr in (("adjacency", a), ("pinning", b)):
            bad = ~np.isfinite(arr) | (arr < 0)
            if bad.any():
                i = np.argwhere(bad)[0][0]
                raise ValueError(f"graph.{name}: entry for agent {i} must be finite and ≥ 0")
        if np.any(np.diag(a) != 0):
            i = int(np.flatnonzero(np.diag(a) != 0)[0])
            raise ValueError(f"graph.adjacency: self-loop a_ii for agent {i}")
        return a, b

    @property
    def n(self) -> int:
        """Number of followers N (the length of ``pinning``)."""
        return len(self.pinning)

    @property
    def gamma(self) -> np.ndarray:
        """Γ_i = Σ_j a_ij + b_i ``(N,)``."""
        a, b = self.arrays()
        return a.sum(axis=1) + b

    def csr(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Row i's in-neighbours: ``indices[indptr[i]:indptr[i+1]]`` with ``weights`` a_ij."""
        a, _ = self.arrays()
        rows, cols = np.nonzero(a)
        indptr = np.zeros(a.shape[0] + 1, dtype=np.int64)
        np.add.at(indptr, rows + 1, 1)
        return np.cumsum(indptr), cols.astype(np.int64), a[rows, cols].astype(float)

    # ---- constructors -------------------------------------------------------------------
    @classmethod
    def paper(cls) -> "LeaderGraph":
        """README §4: Leader → Q1 → {Q2, Q3} → Q4; Γ = (1, 1, 1, 2)."""
        a = np.zeros((4, 4))
        a[1, 0] = a[2, 0] = a[3, 1] = a[3, 2] = 1.0
        return cls(adjacency=a.tolist(), pinning=[1.0, 0.0, 0.0, 0.0])

    @classmethod
    def chain(cls, n: int) -> "LeaderGraph":
        """Directed chain L → 0 → 1 → … → N−1 (README §4: also works)."""
        a = np.zeros((n, n))
        a[np.arange(1, n), np.arange(n - 1)] = 1.0
        return cls(adjacency=a.tolist(), pinning=[1.0] + [0.0] * (n - 1))

    @classmethod
    def tree(cls, n: int, branching: int = 2) -> "LeaderGraph":
        """Directed tree: agent i > 0 listens to agent (i−1)//branching; the leader pins agent 0."""
        a = np.zeros((n, n))
        i = np.arange(1, n)
        a[i, (i - 1) // branching] = 1.0
        return cls(adjacency=a.tolist(), pinning=[1.0] + [0.0] * (n - 1))

    @classmethod
    def undirected_path(cls, n: int) -> "LeaderGraph":
        """Undirected path 0 – 1 – … – N−1, leader pins agent 0 (errata study; oscillates)."""
        a = np.zeros((n, n))
        a[np.arange(1, n), np.arange(n - 1)] = 1.0
        a = a + a.T
        return cls(adjacency=a.tolist(), pinning=[1.0] + [0.0] * (n - 1), allow_cycles=True)

    @classmethod
    def ring(cls, n: int) -> "LeaderGraph":
        """Undirected ring, leader pins agent 0 (errata study of README §4; oscillates)."""
        a = np.zeros((n, n))
        i = np.arange(n)
        a[i, (i + 1) % n] = 1.0
        a[(i + 1) % n, i] = 1.0
        np.fill_diagonal(a, 0.0)
        return cls(adjacency=a.tolist(), pinning=[1.0] + [0.0] * (n - 1), allow_cycles=True)


def _find_cycle(adj: np.ndarray) -> list[int] | None:
    """A directed cycle of the 'i listens to j' relation, as a list of agents, or None."""
    n = adj.shape[0]
    colour = np.zeros(n, dtype=np.int8)  # 0 new, 1 on stack, 2 done
    for root in range(n):
        if colour[root]:
            continue
        stack = [(root, iter(np.flatnonzero(adj[root])))]
        path = [root]
        colour[root] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                colour[node] = 2
                stack.pop()
                path.pop()
            elif colour[nxt] == 1:
                return [int(x) for x in path[path.index(nxt):]]
            elif colour[nxt] == 0:
                colour[nxt] = 1
                stack.append((nxt, iter(np.flatnonzero(adj[nxt]))))
                path.append(int(nxt))
    return None
