"""The formation a baseline is built for, checked and turned into the arrays its kernel reads."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from quavmj.controllers.interface import Formation

__all__ = ["FormationArrays", "formation_arrays"]


class FormationArrays(NamedTuple):
    """The checked formation a baseline kernel reads: offsets, the dense adjacency and its CSR in-neighbour
    lists."""

    offsets: np.ndarray  # (N,3) m, C-contiguous
    adjacency: np.ndarray  # (N,N) a_ij ≥ 0, zero diagonal
    indptr: np.ndarray  # (N+1,) int64, CSR in-neighbour lists of the adjacency
    indices: np.ndarray  # (E,) int64
    weights: np.ndarray  # (E,) a_ij


def formation_arrays(owner: str, formation: Formation | None, consensus: float) -> FormationArrays:
    """Validate ``formation`` for controller ``owner`` (ValueError naming the field and agent):
    finite (N,3) offsets, a finite non-negative (N,N) adjacency, and with ``consensus`` = 1 an
    in-neighbour for every agent (it would have no position reference)."""
    if formation is None:
        raise ValueError(f"{owner}.formation: required (offsets, adjacency, pinning), got None")
    offsets = np.asarray(formation.offsets, dtype=float)
    if offsets.ndim != 2 or offsets.shape[1] != 3 or offsets.shape[0] < 1:
        raise ValueError(f"{owner}.formation.offsets: shape {offsets.shape}, expected (N, 3)")
    if not np.all(np.isfinite(offsets)):
        i = int(np.argwhere(~np.isfinite(offsets))[0][0])
        raise ValueError(f"{owner}.formation.offsets: agent {i}: must be finite, got {offsets[i].tolist()!r}")
    n = offsets.shape[0]
    adj = np.asarray(formation.adjacency, dtype=float)
    if adj.shape != (n, n):
        raise ValueError(f"{owner}.formation.adjacency: shape {adj.shape}, expected ({n}, {n})")
    if not (np.all(np.isfinite(adj)) and np.all(adj >= 0)):
        i, j = np.argwhere(~(np.isfinite(adj) & (adj >= 0)))[0]
        raise ValueError(f"{owner}.formation.adjacency: a[{i},{j}] must be finite and ≥ 0, got {float(adj[i, j])!r}")
    adj = adj.copy()
    np.fill_diagonal(adj, 0.0)  # a_ii contributes (p_i − χ_i) − (p_i − χ_i) = 0 anyway
    if consensus == 1.0 and np.any(adj.sum(axis=1) == 0):
        i = int(np.argmax(adj.sum(axis=1) == 0))
        raise ValueError(f"{owner}.consensus: 1 leaves agent {i} (no in-neighbours) without a position "
                         f"reference, got {consensus!r}")
    rows, cols = np.nonzero(adj)  # row-major: grouped by row
    indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=n))]).astype(np.int64)
    return FormationArrays(np.ascontiguousarray(offsets), adj, indptr, cols.astype(np.int64),
                           adj[rows, cols].astype(float))
