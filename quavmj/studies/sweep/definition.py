"""What a sweep file says, once validated: its grid axes, its random draws and the sweep itself.

The types only: :mod:`quavmj.studies.sweep.spec` parses and validates a file into them and
:mod:`quavmj.studies.sweep.plan` expands them into runs (both import this module, neither the other's
types through the other).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from quavmj.config.schema import to_dict

__all__ = ["GridAxis", "RandomDraw", "SweepSpec", "SWEEP_KEYS", "GRID_KEYS", "RANDOM_KEYS", "DISTS", "MODES"]

SWEEP_KEYS = {"name", "base", "base_overrides", "duration", "seeds", "count", "sample_seed", "grid", "random", "metrics"}
GRID_KEYS = {"path", "values", "name"}
RANDOM_KEYS = {"path", "dist", "low", "high", "mean", "std", "shape", "mode"}
DISTS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "lognormal": ("mean", "std")}
MODES = ("set", "scale", "add")


@dataclass(frozen=True)
class GridAxis:
    """One ``[[grid]]`` entry: ``paths`` varied together through ``values`` (one tuple per point)."""

    name: str
    paths: tuple[str, ...]
    values: tuple[tuple[Any, ...], ...]


@dataclass(frozen=True)
class RandomDraw:
    """One ``[[random]]`` entry (see the module docstring)."""

    path: str
    dist: str
    a: float  # low or mean
    b: float  # high or std
    shape: tuple[int, ...]
    mode: str

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        """Draw one value of ``shape`` from ``rng``: uniform on [a, b], normal (a, b) or lognormal (a, b) of
        the underlying normal."""
        if self.dist == "uniform":
            return rng.uniform(self.a, self.b, self.shape)
        if self.dist == "normal":
            return rng.normal(self.a, self.b, self.shape)
        return rng.lognormal(self.a, self.b, self.shape)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep (the resolved form is written to ``DIR/sweep.toml``)."""

    name: str
    base: dict  # the base scenario table with base_overrides applied (not yet resolved)
    base_label: str
    base_overrides: dict
    duration: float | None
    seeds: tuple[int, ...] | None
    count: int
    sample_seed: int
    grid: tuple[GridAxis, ...]
    random: tuple[RandomDraw, ...]
    metrics: tuple[str, ...] | None

    def to_table(self) -> dict:
        """The sweep as a TOML-ready table (``DIR/sweep.toml``)."""
        out: dict[str, Any] = {"name": self.name, "base": self.base_label, "count": self.count,
                               "sample_seed": self.sample_seed}
        if self.duration is not None:
            out["duration"] = self.duration
        if self.seeds is not None:
            out["seeds"] = list(self.seeds)
        if self.metrics is not None:
            out["metrics"] = list(self.metrics)
        if self.base_overrides:
            out["base_overrides"] = to_dict(self.base_overrides)
        out["grid"] = [
            {"name": g.name, "path": list(g.paths) if len(g.paths) > 1 else g.paths[0],
             "values": [list(v) if len(g.paths) > 1 else v[0] for v in g.values]}
            for g in self.grid
        ]
        ab = {"uniform": ("low", "high"), "normal": ("mean", "std"), "lognormal": ("mean", "std")}
        out["random"] = [
            {"path": r.path, "dist": r.dist, ab[r.dist][0]: r.a, ab[r.dist][1]: r.b, "shape": list(r.shape), "mode": r.mode}
            for r in self.random
        ]
        for k in ("grid", "random"):
            if not out[k]:
                del out[k]
        return out

    @property
    def n_runs(self) -> int:
        """Runs of the plan: grid points × (``count`` random draws if any) × seeds."""
        points = math.prod(len(g.values) for g in self.grid)
        return points * (self.count if self.random else 1) * len(self.seeds or (0,))


# --------------------------------------------------------------------------------------------
# Validation
