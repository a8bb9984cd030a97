"""Leader graph of controllers/README.md §4 and its Assumption-3 validation."""

import numpy as np
import pytest

from quavmj.controllers.graph import GraphCycleWarning, LeaderGraph


def test_paper_graph():
    g = LeaderGraph.paper()
    np.testing.assert_array_equal(g.gamma, [1, 1, 1, 2])
    indptr, indices, weights = g.csr()
    assert indptr.tolist() == [0, 0, 1, 2, 4]
    assert indices.tolist() == [0, 0, 1, 2] and weights.tolist() == [1, 1, 1, 1]


def test_unreachable_agents_are_named():
    a = np.zeros((4, 4))
    a[1, 0] = 1.0  # 2 and 3 listen to each other only
    a[2, 3] = a[3, 2] = 1.0
    with pytest.raises(ValueError, match=r"agents \[2, 3\] cannot receive"):
        LeaderGraph(adjacency=a.tolist(), pinning=[1, 0, 0, 0], allow_cycles=True)
    with pytest.raises(ValueError, match=r"agents \[0, 1, 2, 3\]"):
        LeaderGraph(adjacency=np.zeros((4, 4)).tolist(), pinning=[0, 0, 0, 0])


def test_cycles_rejected_unless_allowed():
    a = np.zeros((3, 3))
    a[1, 0] = a[2, 1] = a[0, 2] = 1.0
    with pytest.raises(ValueError, match=r"cycle through agents"):
        LeaderGraph(adjacency=a.tolist(), pinning=[1, 0, 0])
    with pytest.warns(GraphCycleWarning, match="oscillate"):
        LeaderGraph(adjacency=a.tolist(), pinning=[1, 0, 0], allow_cycles=True)
    with pytest.warns(GraphCycleWarning):
        ring = LeaderGraph.ring(4)
    np.testing.assert_array_equal(ring.gamma, [3, 2, 2, 2])


def test_bad_entries():
    with pytest.raises(ValueError, match=r"adjacency: shape"):
        LeaderGraph(adjacency=[[0, 1]], pinning=[1, 0])
    with pytest.raises(ValueError, match=r"self-loop.*agent 1"):
        LeaderGraph(adjacency=[[0, 0], [0, 1]], pinning=[1, 1])
    with pytest.raises(ValueError, match=r"pinning.*agent 1"):
        LeaderGraph(adjacency=[[0, 0], [0, 0]], pinning=[1, -1])


def test_chain_and_tree_are_acyclic_spanning():
    for g in (LeaderGraph.chain(5), LeaderGraph.tree(9, 2)):
        assert g.n == g.gamma.shape[0]
        np.testing.assert_array_equal(g.gamma, np.ones(g.n))


def test_an_agent_that_only_sends_is_unreachable():
    """a_ij > 0 means i listens to j. Agent 3 sends to 2 (a_23 = 1) but listens to nobody and is
    not pinned: the leader's state never reaches it, whatever direction the edge would allow."""
    a = np.zeros((4, 4))
    a[1, 0] = a[2, 1] = 1.0  # 0 -> 1 -> 2
    a[2, 3] = 1.0  # 3 -> 2 only
    with pytest.raises(ValueError, match=r"agents \[3\] cannot receive the leader's state"):
        LeaderGraph(adjacency=a.tolist(), pinning=[1, 0, 0, 0])
    a[3, 2] = 1.0  # now 3 also listens to 2 (a 2-cycle, allowed on request): reachable
    with pytest.warns(GraphCycleWarning):
        LeaderGraph(adjacency=a.tolist(), pinning=[1, 0, 0, 0], allow_cycles=True)
