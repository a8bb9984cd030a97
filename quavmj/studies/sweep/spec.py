"""Sweep files: what varies around a base scenario, parsed and validated into a :class:`SweepSpec`.

A sweep is a TOML table (schema in :data:`SWEEP_KEYS`)::
    name = "sensitivity"
    base = "paper"                 # built-in name or a scenario TOML, relative to the sweep file
    duration = 20.0                # optional: overrides every run's duration
    seeds = [0]                    # optional: scenario seeds (default: the base's seed)
    count = 1                      # random realisations per grid point (with [[random]])
    sample_seed = 1                # seed of the random draws
    metrics = ["max_track_err.max", "rate_att.agent1"]   # default: every summary metric

    [base_overrides]               # {"key.path" = value} applied to the base first
    "controller.trigger" = "aetm"

    [[grid]]                       # grids combine as a product
    path = "controller.filters.eta_p"
    values = [0.02, 0.05]
    [[grid]]                       # several paths varied together (zipped)
    path = ["controller.trigger_att.chi", "controller.trigger_att.threshold"]
    values = [[0.03, 0.03], [0.3, 0.3]]

    [[random]]                     # drawn per realisation, per element of `shape`
    path = "disturbance.0.a1"
    dist = "uniform"               # uniform (low, high) | normal (mean, std) | lognormal (mean, std of log)
    low = 0.7
    high = 1.3
    shape = [4, 3]
    mode = "scale"                 # set (default) | scale (x base value) | add (+ base value)

Its expansion into runs is :mod:`quavmj.studies.sweep.plan`, the metric columns
:mod:`quavmj.studies.sweep.metrics`; both are re-exported here.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from quavmj.config.scenario import BUILTINS, parse_scenario, read_toml
from quavmj.config.schema import ConfigError
from quavmj.studies.sweep.metrics import flatten_summary, metric_names
from quavmj.studies.sweep.plan import PlannedRun, plan_runs, resolve_run

__all__ = ["SweepSpec", "PlannedRun", "load_sweep", "parse_sweep", "plan_runs", "metric_names", "flatten_summary"]

from quavmj.config.scenario import PluginControllerSpec, builtin_table
from quavmj.studies.sweep.definition import (  # noqa: F401 (the schema's names, re-exported)
    DISTS,
    GRID_KEYS,
    MODES,
    RANDOM_KEYS,
    SWEEP_KEYS,
    GridAxis,
    RandomDraw,
    SweepSpec,
)


def type_name(value: Any) -> str:
    """The TOML name of a parsed value's type, for error messages."""
    return {dict: "table", list: "array", str: "string", bool: "boolean", int: "integer", float: "float"}.get(
        type(value), type(value).__name__
    )


def number(value: Any, key: str, integer: bool = False) -> float | int:
    """``value`` as a number (an integer with ``integer``), or a ConfigError naming ``key`` and what it got."""
    ok = isinstance(value, int) if integer else isinstance(value, (int, float))
    if isinstance(value, bool) or not ok:
        raise ConfigError(key, f"expected {'an integer' if integer else 'a number'}, got {type_name(value)}")
    if not integer and not math.isfinite(value):
        raise ConfigError(key, f"must be finite, got {value}")
    return value


def unknown_keys(table: dict, allowed: set[str], where: str) -> None:
    """A ConfigError naming the first key of ``table`` (at ``where``) that is not in ``allowed``."""
    for key in table:
        if key not in allowed:
            path = f"{where}.{key}" if where else key
            raise ConfigError(path, f"unknown key (allowed: {', '.join(sorted(allowed))})")


def _paths(value: Any, key: str) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value or not all(isinstance(p, str) and p for p in value):
        raise ConfigError(key, "expected a key path string or a non-empty array of them")
    return tuple(value)


def _grid(entry: Any, i: int) -> GridAxis:
    where = f"grid[{i}]"
    if not isinstance(entry, dict):
        raise ConfigError(where, f"expected a table, got {type_name(entry)}")
    unknown_keys(entry, GRID_KEYS, where)
    if "path" not in entry:
        raise ConfigError(f"{where}.path", "missing")
    paths = _paths(entry["path"], f"{where}.path")
    values = entry.get("values")
    if not isinstance(values, list):
        raise ConfigError(f"{where}.values", "missing" if values is None else f"expected an array, got {type_name(values)}")
    if not values:
        raise ConfigError(f"{where}.values", "empty")
    points = []
    for j, v in enumerate(values):
        if len(paths) == 1:
            points.append((v,))
        elif not isinstance(v, list) or len(v) != len(paths):
            raise ConfigError(f"{where}.values[{j}]", f"expected an array of {len(paths)} values (one per path)")
        else:
            points.append(tuple(v))
    name = entry.get("name", "+".join(paths))
    if not isinstance(name, str):
        raise ConfigError(f"{where}.name", f"expected a string, got {type_name(name)}")
    return GridAxis(name, paths, tuple(points))


def _random(entry: Any, i: int) -> RandomDraw:
    where = f"random[{i}]"
    if not isinstance(entry, dict):
        raise ConfigError(where, f"expected a table, got {type_name(entry)}")
    unknown_keys(entry, RANDOM_KEYS, where)
    if not isinstance(entry.get("path"), str) or not entry["path"]:
        raise ConfigError(f"{where}.path", "missing" if "path" not in entry else "expected a key path string")
    dist = entry.get("dist", "uniform")
    if dist not in DISTS:
        raise ConfigError(f"{where}.dist", f"expected one of {', '.join(DISTS)}, got {dist!r}")
    a_key, b_key = DISTS[dist]
    for other in ("low", "high", "mean", "std"):
        if other in (a_key, b_key):
            continue
        if other in entry:
            raise ConfigError(f"{where}.{other}", f"not a parameter of dist = {dist!r} (use {a_key}, {b_key})")
    for k in (a_key, b_key):
        if k not in entry:
            raise ConfigError(f"{where}.{k}", f"missing (dist = {dist!r} needs {a_key} and {b_key})")
    a, b = number(entry[a_key], f"{where}.{a_key}"), number(entry[b_key], f"{where}.{b_key}")
    if dist == "uniform" and not b >= a:
        raise ConfigError(f"{where}.high", f"must be >= low = {a}, got {b}")
    if dist != "uniform" and not b >= 0:
        raise ConfigError(f"{where}.std", f"must be >= 0, got {b}")
    shape = entry.get("shape", [])
    if not isinstance(shape, list) or not all(isinstance(s, int) and not isinstance(s, bool) and s > 0 for s in shape):
        raise ConfigError(f"{where}.shape", "expected an array of positive integers (e.g. [4, 3]; [] for a scalar)")
    mode = entry.get("mode", "set")
    if mode not in MODES:
        raise ConfigError(f"{where}.mode", f"expected one of {', '.join(MODES)}, got {mode!r}")
    return RandomDraw(entry["path"], dist, float(a), float(b), tuple(shape), mode)


def base_table(base: Any, root: Path | None) -> tuple[dict, str]:
    """A study's ``base`` (a built-in name or a TOML path relative to ``root``) as ``(table, label)``."""
    if not isinstance(base, str) or not base:
        raise ConfigError("base", f"expected a built-in name or a scenario path, got {type_name(base)}")
    if base in BUILTINS:
        return builtin_table(base), base
    path = Path(base)
    if not path.is_absolute() and root is not None:
        path = root / path
    if not path.exists():
        raise ConfigError("base", f"no such scenario file: {path} (built-ins: {', '.join(BUILTINS)})")
    try:
        return read_toml(path), str(path)
    except ConfigError as err:
        raise ConfigError("base", err.detail) from None


def parse_sweep(data: dict, root: str | Path | None = None) -> SweepSpec:
    """Validate a sweep table; ``root`` is the folder a relative ``base`` path is read from.

    Every parameter path is checked by resolving one scenario per grid value and one draw
    per random entry, so a typo fails here, naming the sweep key, before anything runs.
    """
    if not isinstance(data, dict):
        raise ConfigError("sweep", f"expected a table, got {type_name(data)}")
    unknown_keys(data, SWEEP_KEYS, "")
    root = Path(root) if root is not None else None
    base, label = base_table(data.get("base", "paper"), root)
    overrides = data.get("base_overrides", {})
    if not isinstance(overrides, dict):
        raise ConfigError("base_overrides", f"expected a table of key paths, got {type_name(overrides)}")
    overrides = flatten_overrides(overrides)
    try:
        base_sc = parse_scenario(base, overrides)
    except ConfigError as err:
        raise ConfigError(f"base_overrides: {err.path}", err.detail) from None
    name = data.get("name", "sweep")
    if not isinstance(name, str):
        raise ConfigError("name", f"expected a string, got {type_name(name)}")
    duration = data.get("duration")
    if duration is not None:
        duration = float(number(duration, "duration"))
        if not duration > 0:
            raise ConfigError("duration", f"must be > 0 s, got {duration}")
    seeds = data.get("seeds")
    if seeds is not None:
        if not isinstance(seeds, list):
            raise ConfigError("seeds", f"expected an array of integers, got {type_name(seeds)}")
        if not seeds:
            raise ConfigError("seeds", "empty")
        seeds = tuple(int(number(s, f"seeds[{i}]", integer=True)) for i, s in enumerate(seeds))
    count = int(number(data.get("count", 1), "count", integer=True))
    if count < 1:
        raise ConfigError("count", f"must be >= 1, got {count}")
    sample_seed = int(number(data.get("sample_seed", 0), "sample_seed", integer=True))
    if sample_seed < 0:  # numpy's own message ("expected non-negative integer") names no key
        raise ConfigError("sample_seed", f"must be an integer >= 0, got {sample_seed}")
    for key in ("grid", "random"):
        if key in data and not isinstance(data[key], list):
            raise ConfigError(key, f"expected an array of tables ([[{key}]]), got {type_name(data[key])}")
    grid = tuple(_grid(e, i) for i, e in enumerate(data.get("grid", [])))
    rand = tuple(_random(e, i) for i, e in enumerate(data.get("random", [])))
    metrics = data.get("metrics")
    if metrics is not None:
        if not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics):
            raise ConfigError("metrics", "expected an array of metric names")
        if not metrics:
            raise ConfigError("metrics", "empty")
        known = metric_names(base_sc.n, _loops_of(base_sc))
        for i, m in enumerate(metrics):
            if m not in known:
                raise ConfigError(f"metrics[{i}]", f"unknown metric {m!r} (e.g. {', '.join(known[:4])}, ...)")
        metrics = tuple(metrics)
    spec = SweepSpec(name, base, label, overrides, duration, seeds, count, sample_seed, grid, rand, metrics)
    _check_paths(spec)
    return spec


def flatten_overrides(table: dict, prefix: str = "") -> dict:
    """``{"a.b" = 1}`` and ``[base_overrides.a] b = 1`` both mean ``{"a.b": 1}`` (tables merge)."""
    out = {}
    for k, v in table.items():
        path = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            out.update(flatten_overrides(v, path))
        else:
            out[path] = v
    return out


def _check_paths(spec: SweepSpec) -> None:
    """Resolve one scenario per grid value and one per random entry; errors name the sweep key."""
    for i, g in enumerate(spec.grid):
        for j, point in enumerate(g.values):
            try:
                resolve_run(spec, dict(zip(g.paths, point)), {}, spec.seeds[0] if spec.seeds else None)
            except ConfigError as err:
                raise ConfigError(f"grid[{i}].values[{j}]", f"{err}") from None
    for i, r in enumerate(spec.random):
        rng = np.random.default_rng([spec.sample_seed, 0])
        try:
            resolve_run(spec, {}, {r.path: (r, r.draw(rng))}, None)
        except ConfigError as err:
            raise ConfigError(f"random[{i}].path", f"{err}") from None


def read_study_table(source: str | Path | dict, what: str) -> tuple[dict, Path]:
    """A study file's table (sweep or robustness) and the folder its relative ``base`` is read from:
    the file's own, or the cwd for a table; errors name ``what``."""
    if isinstance(source, dict):
        return source, Path.cwd()
    path = Path(source)
    if not path.exists():
        raise ConfigError(what, f"no such file: {path}")
    try:
        return read_toml(path), path.parent
    except ConfigError as err:
        raise ConfigError(what, err.detail) from None


def load_sweep(source: str | Path | dict) -> SweepSpec:
    """A SweepSpec from a TOML path or a table (a relative ``base`` is read from the cwd then)."""
    return parse_sweep(*read_study_table(source, "sweep"))


def _loops_of(sc) -> tuple[str, ...]:
    """The transmitted loops of a scenario's controller (a plugin class declares ``loops``)."""

    if not isinstance(sc.controller, PluginControllerSpec):
        return ("p", "att")
    from quavmj.config.controller_kinds import resolve

    loops = getattr(resolve(sc.controller.kind), "loops", ())
    return tuple(loops) if isinstance(loops, (tuple, list)) else ()
