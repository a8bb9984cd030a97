"""A finished run directory read back lazily: the reproduction's figures and claims read only this.

Keeping the evidence in files (``summary.json`` + ``timeseries.npz``) rather than in memory
means every number of the report can be recomputed from what is on disk.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

__all__ = ["RunData", "GROUPS", "GROUP_LABEL", "GROUP_STATE", "window"]

GROUPS = ("p1", "p2", "att1", "att2")
GROUP_STATE = {"p1": "pos", "p2": "vel", "att1": "euler", "att2": "omega"}
GROUP_LABEL = {"p1": "position", "p2": "velocity", "att1": "attitude", "att2": "angular rate"}


class RunData:
    """``DIR/runs/<name>/``: ``summary`` (dict) and arrays by name, loaded on first use."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.name = self.path.name
        self.summary: dict = json.loads((self.path / "summary.json").read_text())
        self._npz = None
        self._cache: dict[str, np.ndarray] = {}

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self._cache:
            if self._npz is None:
                self._npz = np.load(self.path / "timeseries.npz")
            self._cache[key] = self._npz[key]
        return self._cache[key]

    def close(self) -> None:
        """Close the npz and drop the cached arrays; the next read opens it again."""
        if self._npz is not None:
            self._npz.close()
            self._npz = None
        self._cache.clear()

    @property
    def t(self) -> np.ndarray:
        """Logged row times [s]."""
        return self["t"]

    @property
    def status(self) -> str:
        """The run's ``summary.json`` status (``ok``, ``diverged``, ``violated`` or ``interrupted``)."""
        return self.summary["status"]

    @property
    def h(self) -> float:
        """The physics step [s], from the summary's simulated time and step count."""
        return self.summary["sim_s"] / max(self.summary["steps"], 1)

    def track_err(self) -> np.ndarray:
        """‖p_i − y_i^d‖, (T, N)."""
        return np.linalg.norm(self["pos"] - self["ref_pos"], axis=2)

    def margin(self, group: str) -> np.ndarray:
        """Distance to the nearer bound, min over axes, (T, N); negative = violated."""
        x = self[GROUP_STATE[group]]
        return np.minimum(self[f"hi_{group}"] - x, x - self[f"lo_{group}"]).min(axis=2)

    def first_exit(self, group: str) -> tuple[float, int] | None:
        """The first logged (t, agent) at which ``group``'s constraint is crossed, or None."""
        bad = self.margin(group) < 0
        if not bad.any():
            return None
        k = int(np.argmax(bad.any(axis=1)))
        return float(self.t[k]), int(np.argmax(bad[k]))

    def first_violation(self) -> tuple[float, int, str] | None:
        """The earliest (t, agent, group) at which any constraint is crossed, from the arrays."""
        best = None
        for g in GROUPS:
            ex = self.first_exit(g)
            if ex is not None and (best is None or ex[0] < best[0]):
                best = (ex[0], ex[1], g)
        return best


def window(t: np.ndarray, start: float) -> np.ndarray:
    """Mask ``t >= start``; on a run too short for ``start``, its second half instead."""
    if t.size == 0:
        return np.zeros(0, bool)
    return t >= min(start, 0.5 * float(t[-1]))
