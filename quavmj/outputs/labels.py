"""How an agent is named wherever a person reads it: one numbering everywhere.

Agents are numbered from 0 — the index of the agent axis of every array, of ``summary.json``'s
``agents`` list, of the CLI's table and of every error message — and where the paper is the
reference (figures, reports, Table 1), its name QUAV i+1 stands beside the number.
"""

from __future__ import annotations

__all__ = ["agent_label"]


def agent_label(i: int) -> str:
    """``agent 1 (QUAV 2)``: the 0-based agent number and the paper's name for it."""
    return f"agent {i} (QUAV {i + 1})"
