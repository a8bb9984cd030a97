"""A validated sweep expanded into its run plan: the random draws, the grid product, the seeds.

Realisation ``j`` draws from ``default_rng([sample_seed, j])``, so the first ``k`` of a
larger ``count`` are the same runs (``--limit`` and resume agree). Every run is a fully
resolved Scenario keyed by :func:`quavmj.config.scenario.scenario_hash`; the sweep file's
schema and its validation are :mod:`quavmj.studies.sweep.spec`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np

from quavmj.config.scenario import Scenario, parse_scenario, scenario_hash, scenario_table
from quavmj.config.schema import ConfigError, replace_path
from quavmj.studies.sweep.definition import RandomDraw, SweepSpec

__all__ = ["PlannedRun", "plan_runs", "resolve_run"]


@dataclass(frozen=True)
class PlannedRun:
    """One run of the plan: its key, the varied values (column -> value) and the scenario table."""

    key: str
    params: dict[str, Any]
    seed: int
    sample: int
    scenario: dict  # fully resolved (to_dict of the Scenario)


def _get_path(table: dict, path: str) -> Any:
    node: Any = table
    for key in path.split("."):
        if isinstance(node, list) and key.isdigit() and int(key) < len(node):
            node = node[int(key)]
        elif isinstance(node, dict) and key in node:
            node = node[key]
        else:
            raise ConfigError(path, "no such key in the base scenario (mode = scale/add needs a value to act on)")
    return node


def resolve_run(spec: SweepSpec, fixed: dict[str, Any], drawn: dict[str, tuple[RandomDraw, np.ndarray]],
                seed: int | None) -> Scenario:
    """The Scenario of one run: the base, its overrides, ``fixed`` grid values, ``drawn`` values."""
    overrides = dict(spec.base_overrides)
    overrides.update(fixed)
    if spec.duration is not None:
        overrides["duration"] = spec.duration
    if seed is not None:
        overrides["seed"] = seed
    if drawn:
        resolved = scenario_table(parse_scenario(spec.base, overrides))
        for path, (r, x) in drawn.items():
            value = x
            if r.mode != "set":
                base_value = np.asarray(_get_path(resolved, path), dtype=float)
                try:
                    value = base_value * x if r.mode == "scale" else base_value + x
                except ValueError:
                    raise ConfigError(path, f"shape {list(x.shape)} does not fit the base value's {list(base_value.shape)}") from None
            value = value.tolist() if isinstance(value, np.ndarray) else value
            replace_path(resolved, path, value)
        return parse_scenario(resolved)
    return parse_scenario(spec.base, overrides)


def plan_runs(spec: SweepSpec, limit: int | None = None) -> list[PlannedRun]:
    """Expand the sweep: realisations x grid product x seeds (in that nesting), first ``limit`` only."""
    runs: list[PlannedRun] = []
    seen: set[str] = set()
    seeds = spec.seeds or (None,)
    points = list(itertools.product(*(g.values for g in spec.grid)))
    samples = range(spec.count) if spec.random else (None,)
    for j in samples:  # realisations outermost: the first `limit` runs cover every grid point
        drawn: dict[str, tuple[RandomDraw, np.ndarray]] = {}
        if j is not None:
            rng = np.random.default_rng([spec.sample_seed, j])
            drawn = {r.path: (r, r.draw(rng)) for r in spec.random}
        for point in points:
            fixed: dict[str, Any] = {}
            for g, values in zip(spec.grid, point):
                fixed.update(zip(g.paths, values))
            for seed in seeds:
                if limit is not None and len(runs) >= limit:
                    return runs
                sc = resolve_run(spec, fixed, drawn, seed)
                key = scenario_hash(sc)
                if key in seen:
                    continue
                seen.add(key)
                table = scenario_table(sc)
                params = {p: _scalar(v) for p, v in fixed.items()}
                for path in drawn:  # the applied value (after mode = scale / add), not the raw draw
                    params.update(_flat(path, np.asarray(_get_path(table, path), dtype=float)))
                runs.append(PlannedRun(key, params, sc.seed, -1 if j is None else j, table))
    return runs


def _scalar(v: Any) -> Any:
    return v if isinstance(v, (bool, int, float, str)) else str(v)


def _flat(path: str, x: np.ndarray) -> dict[str, float]:
    if x.ndim == 0:
        return {path: float(x)}
    return {f"{path}[{','.join(map(str, idx))}]": float(x[idx]) for idx in np.ndindex(x.shape)}
