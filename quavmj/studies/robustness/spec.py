"""The robustness study's file (``experiments/robustness.toml``), parsed into a :class:`StudySpec`.

A study asks, for every controller, where it breaks along one axis at a time from the base
scenario, and on a few crossed grids::

    name = "robustness"
    base = "paper"            # built-in name or a scenario TOML (relative to the study file)
    duration = 40.0           # s, every run
    settle_s = 10.0           # s, tracking metrics after this time
    seeds = 10                # Monte-Carlo seeds per cell, shared by every controller (paired)
    sample_seed = 2026        # seed of the per-seed disturbance phases
    hold_fraction = 0.9       # a value "holds" a verdict when at least this fraction of seeds holds it
    tracking_tol = 0.1        # m, a run holds its tracking when its error after settling is at most this
    precision = 0.1           # bisect each breaking point to within this fraction of its value
    max_rounds = 8            # bisection rounds at most
    set = { "output.log_every" = 100 }      # scenario keys for every run

    [[controller]]            # each at its default gains, the same in every cell
    name = "AETM"
    set = { "controller.trigger" = "aetm" }
    designed_for_bounds = true   # designed for the scenario's constraints (the paper's TBLF); default false

    [[axis]]                  # a scenario key (or keys: the same value to each) ...
    name = "command latency"
    key = "network.commands.latency"
    unit = "ms"
    to_si = 0.001             # value [unit] x to_si = the key's SI value
    values = [1, 2, 5, 10, 20, 50, 100]
    spacing = "log"           # log: bisect at the geometric mean; linear: at the mean
    quantum = 1               # values are multiples of this (latencies are whole 1 ms steps)
    set = { "network.enabled" = true, "network.command_link" = "radio" }

    [[axis]]                  # ... or a study knob (KNOBS), which sets several keys from one value
    name = "formation size"
    knob = "formation_size"

    [[cross]]                 # a crossed grid of two axes (their values unless given), not bisected
    axes = ["command latency", "packet loss"]
    values = [[1, 5, 20], [0.0, 0.1, 0.3]]

Every run's disturbance is the paper's sinusoids (its amplitudes x ``disturbance_scale``) with
phases drawn per seed from ``default_rng([sample_seed, seed])``, the scenario's ``seed`` is the
study seed (link losses, gusts, sensor noise), so seed ``j`` is the same world for every
controller. The cells and the knobs' expansion are :mod:`quavmj.studies.robustness.cells`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from quavmj.config.scenario import parse_scenario
from quavmj.config.schema import ConfigError
from quavmj.studies.sweep.spec import base_table, flatten_overrides, number, read_study_table, type_name, unknown_keys

__all__ = ["StudySpec", "Controller", "Axis", "Cross", "KNOBS", "load_study", "parse_study"]

STUDY_KEYS = {"name", "base", "duration", "settle_s", "seeds", "sample_seed", "hold_fraction", "precision",
              "max_rounds", "set", "tracking_tol", "controller", "axis", "cross", "wind", "burst", "formation"}
AXIS_KEYS = {"name", "key", "knob", "unit", "to_si", "values", "spacing", "quantum", "set", "controllers"}

#: Study knobs: one axis value that sets several scenario keys (robustness.cells._knob).
KNOBS = {
    "disturbance_scale": "factor on the paper's disturbance amplitudes (phases still drawn per seed)",
    "wind_speed": "mean wind along x [m/s] with Dryden gusts ([wind] sigma) on the drag model ([wind] drag_lin, drag_quad)",
    "burst_loss": "long-run loss fraction of a Gilbert-Elliott channel with bursts of [burst] packets (both channels)",
    "formation_size": "number of agents N on a square grid ([formation] spacing) with the binary tree graph",
}


@dataclass(frozen=True)
class Controller:
    """One compared controller: its name in the report and the scenario keys that select it."""

    name: str
    set: dict[str, Any]
    designed_for_bounds: bool = False  # designed for the scenario's constraints (the report says which)


@dataclass(frozen=True)
class Axis:
    """One axis: a scenario key (or knob) walked through ``values`` in ``unit`` (x ``to_si``)."""

    name: str
    keys: tuple[str, ...]  # scenario keys, or () for a knob
    knob: str | None
    unit: str
    to_si: float
    values: tuple[float, ...]
    spacing: str  # log | linear
    quantum: float  # 0: continuous
    set: dict[str, Any]
    controllers: tuple[str, ...] = ()  # the controllers run on this axis (empty: every one)

    def runs(self, controller: str) -> bool:
        """Whether ``controller`` is run along this axis."""
        return not self.controllers or controller in self.controllers

    def snap(self, value: float) -> float:
        """``value`` on the axis's lattice (a multiple of ``quantum``), as a plain float or int."""
        if self.quantum > 0:
            value = round(value / self.quantum) * self.quantum
            value = round(value, 12)
        return int(value) if self.knob == "formation_size" else float(value)


@dataclass(frozen=True)
class Cross:
    """A crossed grid of two axes (the cells are every pair of their values)."""

    name: str
    axes: tuple[str, str]
    values: tuple[tuple[float, ...], tuple[float, ...]]


@dataclass(frozen=True)
class StudySpec:
    """A validated study; ``to_table`` is what ``DIR/study.toml`` holds."""

    name: str
    base: dict
    base_label: str
    duration: float
    settle_s: float
    seeds: int
    sample_seed: int
    hold_fraction: float
    precision: float
    max_rounds: int
    set: dict[str, Any]
    controllers: tuple[Controller, ...]
    axes: tuple[Axis, ...]
    crosses: tuple[Cross, ...]
    wind: dict[str, Any] = field(default_factory=dict)
    burst: dict[str, Any] = field(default_factory=dict)
    formation: dict[str, Any] = field(default_factory=dict)
    tracking_tol: float = 0.1  # m, the tracking verdict's bound on the error after settling

    def axis(self, name: str) -> Axis:
        """The axis called ``name``."""
        return next(a for a in self.axes if a.name == name)

    def quick(self) -> StudySpec:
        """The quick form: 3 seeds, 4 values per axis (ends and two between), 10 s runs."""
        axes = tuple(replace(a, values=_subset(a.values, 4)) for a in self.axes)
        crosses = tuple(replace(c, values=(_subset(c.values[0], 3), _subset(c.values[1], 3))) for c in self.crosses)
        return replace(self, name=f"{self.name}-quick", duration=10.0, settle_s=min(self.settle_s, 5.0),
                       seeds=min(self.seeds, 3), axes=axes, crosses=crosses)

    def to_table(self) -> dict:
        """The study as a TOML-ready table (``DIR/study.toml``): a run of the same table resumes the
        directory, another is refused."""
        table: dict[str, Any] = {
            "name": self.name, "base": self.base_label, "duration": self.duration, "settle_s": self.settle_s,
            "seeds": self.seeds, "sample_seed": self.sample_seed, "hold_fraction": self.hold_fraction,
            "precision": self.precision, "max_rounds": self.max_rounds, "tracking_tol": self.tracking_tol,
            "set": dict(self.set),
            "wind": dict(self.wind), "burst": dict(self.burst), "formation": dict(self.formation),
            "controller": [{"name": c.name, "set": dict(c.set), "designed_for_bounds": c.designed_for_bounds}
                           for c in self.controllers],
            "axis": [], "cross": [],
        }
        for a in self.axes:
            entry: dict[str, Any] = {"name": a.name, "unit": a.unit, "to_si": a.to_si, "values": list(a.values),
                                     "spacing": a.spacing, "quantum": a.quantum, "set": dict(a.set)}
            if a.controllers:
                entry["controllers"] = list(a.controllers)
            entry.update({"knob": a.knob} if a.knob else {"key": list(a.keys)})
            table["axis"].append(entry)
        for c in self.crosses:
            table["cross"].append({"name": c.name, "axes": list(c.axes), "values": [list(v) for v in c.values]})
        return table


def _subset(values: tuple[float, ...], k: int) -> tuple[float, ...]:
    """``k`` of ``values``, evenly spread, both ends kept."""
    if len(values) <= k:
        return values
    idx = sorted({round(i * (len(values) - 1) / (k - 1)) for i in range(k)})
    return tuple(values[i] for i in idx)


# --------------------------------------------------------------------------------------------
# Defaults of the knobs' tables

#: The drag model's own defaults (quavmj.physics.wind.C1_DEFAULT, C2_DEFAULT: a 1.4 kg, 450 mm quad) and
#: the Dryden term's default gust intensity.
WIND_DEFAULTS = {"sigma": [1.0, 1.0, 0.5], "drag_lin": [0.25, 0.25, 0.1], "drag_quad": [0.03, 0.03, 0.06]}
BURST_DEFAULTS = {"packets": 10.0}
FORMATION_DEFAULTS = {"spacing": 2.0, "graph": "tree"}


def _table(data: dict, key: str, defaults: dict) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ConfigError(key, f"expected a table, got {type_name(value)}")
    unknown_keys(value, set(defaults), key)
    return {**defaults, **value}


def _set_table(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ConfigError(where, f"expected a table of scenario key paths, got {type_name(value)}")
    return flatten_overrides(value)


def _controller(entry: Any, i: int) -> Controller:
    where = f"controller[{i}]"
    if not isinstance(entry, dict):
        raise ConfigError(where, f"expected a table, got {type_name(entry)}")
    unknown_keys(entry, {"name", "set", "designed_for_bounds"}, where)
    name = entry.get("name")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{where}.name", "missing" if name is None else "expected a non-empty string")
    designed = entry.get("designed_for_bounds", False)
    if not isinstance(designed, bool):
        raise ConfigError(f"{where}.designed_for_bounds", f"expected true or false, got {type_name(designed)}")
    return Controller(name, _set_table(entry.get("set", {}), f"{where}.set"), designed)


def _axis(entry: Any, i: int) -> Axis:
    where = f"axis[{i}]"
    if not isinstance(entry, dict):
        raise ConfigError(where, f"expected a table, got {type_name(entry)}")
    unknown_keys(entry, AXIS_KEYS, where)
    name = entry.get("name")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{where}.name", "missing" if name is None else "expected a non-empty string")
    if ("key" in entry) == ("knob" in entry):
        raise ConfigError(where, "expected exactly one of key (a scenario key path) and knob "
                                 f"({', '.join(KNOBS)})")
    keys: tuple[str, ...] = ()
    knob = None
    if "key" in entry:
        raw = entry["key"]
        raw = [raw] if isinstance(raw, str) else raw
        if not isinstance(raw, list) or not raw or not all(isinstance(k, str) and k for k in raw):
            raise ConfigError(f"{where}.key", "expected a key path string or a non-empty array of them")
        keys = tuple(raw)
    else:
        knob = entry["knob"]
        if knob not in KNOBS:
            raise ConfigError(f"{where}.knob", f"unknown knob {knob!r} (known: {', '.join(KNOBS)})")
    values = entry.get("values")
    if not isinstance(values, list):
        raise ConfigError(f"{where}.values", "missing" if values is None else f"expected an array, got {type_name(values)}")
    if not values:
        raise ConfigError(f"{where}.values", "empty: an axis needs at least one value")
    vals = tuple(float(number(v, f"{where}.values[{j}]")) for j, v in enumerate(values))
    for j in range(1, len(vals)):
        if not vals[j] > vals[j - 1]:
            raise ConfigError(f"{where}.values[{j}]", f"values must increase (harder along the axis), got {vals[j]} after {vals[j - 1]}")
    spacing = entry.get("spacing", "linear")
    if spacing not in ("log", "linear"):
        raise ConfigError(f"{where}.spacing", f"expected log or linear, got {spacing!r}")
    if spacing == "log" and vals[0] <= 0:
        raise ConfigError(f"{where}.values[0]", f"spacing = 'log' needs values > 0, got {vals[0]}")
    quantum = float(number(entry.get("quantum", 1 if knob == "formation_size" else 0), f"{where}.quantum"))
    if quantum < 0:
        raise ConfigError(f"{where}.quantum", f"must be >= 0, got {quantum}")
    to_si = float(number(entry.get("to_si", 1.0), f"{where}.to_si"))
    if not to_si > 0:
        raise ConfigError(f"{where}.to_si", f"must be > 0, got {to_si}")
    unit = entry.get("unit", "")
    if not isinstance(unit, str):
        raise ConfigError(f"{where}.unit", f"expected a string, got {type_name(unit)}")
    only = entry.get("controllers", [])
    if not isinstance(only, list) or not all(isinstance(c, str) and c for c in only):
        raise ConfigError(f"{where}.controllers", "expected an array of controller names")
    return Axis(name, keys, knob, unit, to_si, vals, spacing, quantum, _set_table(entry.get("set", {}), f"{where}.set"),
                tuple(only))


def _cross(entry: Any, i: int, axes: dict[str, Axis]) -> Cross:
    where = f"cross[{i}]"
    if not isinstance(entry, dict):
        raise ConfigError(where, f"expected a table, got {type_name(entry)}")
    unknown_keys(entry, {"name", "axes", "values"}, where)
    names = entry.get("axes")
    if not isinstance(names, list) or len(names) != 2 or not all(isinstance(n, str) for n in names):
        raise ConfigError(f"{where}.axes", "expected the names of two axes")
    for n in names:
        if n not in axes:
            raise ConfigError(f"{where}.axes", f"no axis named {n!r} (axes: {', '.join(axes)})")
    if names[0] == names[1]:
        raise ConfigError(f"{where}.axes", "expected two different axes")
    values = entry.get("values", [list(axes[n].values) for n in names])
    if not isinstance(values, list) or len(values) != 2 or not all(isinstance(v, list) and v for v in values):
        raise ConfigError(f"{where}.values", "expected two non-empty arrays (one per axis)")
    vals = tuple(tuple(float(number(x, f"{where}.values[{k}][{j}]")) for j, x in enumerate(v)) for k, v in enumerate(values))
    name = entry.get("name", f"{names[0]} x {names[1]}")
    if not isinstance(name, str):
        raise ConfigError(f"{where}.name", f"expected a string, got {type_name(name)}")
    return Cross(name, (names[0], names[1]), (vals[0], vals[1]))


def parse_study(data: dict, root: str | Path | None = None) -> StudySpec:
    """Validate a study table; every axis key is checked against the resolved base scenario here,
    so a key that does not exist fails before anything runs (naming ``axis[i].key``). A value
    the scenario rejects is not an error here: that cell is reported as rejected and the rest runs."""
    if not isinstance(data, dict):
        raise ConfigError("study", f"expected a table, got {type_name(data)}")
    unknown_keys(data, STUDY_KEYS, "")
    root = Path(root) if root is not None else None
    base, label = base_table(data.get("base", "paper"), root)
    name = data.get("name", "robustness")
    if not isinstance(name, str) or not name:
        raise ConfigError("name", "expected a non-empty string")
    duration = float(number(data.get("duration", 40.0), "duration"))
    settle_s = float(number(data.get("settle_s", 10.0), "settle_s"))
    if not duration > 0:
        raise ConfigError("duration", f"must be > 0 s, got {duration}")
    if not 0 <= settle_s < duration:
        raise ConfigError("settle_s", f"must be in [0, duration = {duration}) s, got {settle_s}")
    seeds = int(number(data.get("seeds", 10), "seeds", integer=True))
    if seeds < 1:
        raise ConfigError("seeds", f"must be >= 1, got {seeds}")
    sample_seed = int(number(data.get("sample_seed", 0), "sample_seed", integer=True))
    if sample_seed < 0:
        raise ConfigError("sample_seed", f"must be an integer >= 0, got {sample_seed}")
    hold = float(number(data.get("hold_fraction", 0.9), "hold_fraction"))
    if not 0 < hold <= 1:
        raise ConfigError("hold_fraction", f"must be in (0, 1], got {hold}")
    precision = float(number(data.get("precision", 0.1), "precision"))
    if not precision > 0:
        raise ConfigError("precision", f"must be > 0, got {precision}")
    tracking_tol = float(number(data.get("tracking_tol", 0.1), "tracking_tol"))
    if not (math.isfinite(tracking_tol) and tracking_tol > 0):
        raise ConfigError("tracking_tol", f"must be > 0 m, got {tracking_tol}")
    max_rounds = int(number(data.get("max_rounds", 8), "max_rounds", integer=True))
    if max_rounds < 0:
        raise ConfigError("max_rounds", f"must be >= 0, got {max_rounds}")
    common = _set_table(data.get("set", {}), "set")
    for key in ("controller", "axis"):
        if not isinstance(data.get(key), list) or not data[key]:
            raise ConfigError(key, f"expected at least one [[{key}]] table")
    controllers = tuple(_controller(e, i) for i, e in enumerate(data["controller"]))
    axes = tuple(_axis(e, i) for i, e in enumerate(data["axis"]))
    for kind, items in (("controller", controllers), ("axis", axes)):
        names = [x.name for x in items]
        dup = next((n for n in names if names.count(n) > 1), None)
        if dup is not None:
            raise ConfigError(kind, f"two entries are named {dup!r}")
    if "cross" in data and not isinstance(data["cross"], list):
        raise ConfigError("cross", f"expected an array of tables ([[cross]]), got {type_name(data['cross'])}")
    known = {c.name for c in controllers}
    for i, a in enumerate(axes):
        for c in a.controllers:
            if c not in known:
                raise ConfigError(f"axis[{i}].controllers", f"no controller named {c!r} (controllers: {', '.join(known)})")
    by_name = {a.name: a for a in axes}
    crosses = tuple(_cross(e, i, by_name) for i, e in enumerate(data.get("cross", [])))
    spec = StudySpec(name, base, label, duration, settle_s, seeds, sample_seed, hold, precision, max_rounds, common,
                     controllers, axes, crosses, _table(data, "wind", WIND_DEFAULTS), _table(data, "burst", BURST_DEFAULTS),
                     _table(data, "formation", FORMATION_DEFAULTS), tracking_tol)
    _check(spec)
    return spec


def base_overrides(spec: StudySpec) -> dict[str, Any]:
    """The keys every run of the study has: the study's ``set``, its duration and settling time."""
    return {**spec.set, "duration": spec.duration, "output.settle_s": spec.settle_s}


def _check(spec: StudySpec) -> None:
    """The base with the common keys resolves, each controller's keys resolve, and every axis
    key exists in the resolved scenario (with the axis's own ``set`` applied)."""
    try:
        parse_scenario(spec.base, base_overrides(spec))
    except ConfigError as err:
        raise ConfigError(f"set: {err.path}", err.detail) from None
    for i, c in enumerate(spec.controllers):
        try:
            parse_scenario(spec.base, {**base_overrides(spec), **c.set})
        except ConfigError as err:
            raise ConfigError(f"controller[{i}].set: {err.path}", err.detail) from None
    for i, a in enumerate(spec.axes):
        try:
            parse_scenario(spec.base, {**base_overrides(spec), **a.set})
        except ConfigError as err:
            raise ConfigError(f"axis[{i}].set: {err.path}", err.detail) from None
        for key in a.keys:  # an unknown key is an error of the study; a rejected value is one cell's
            try:
                parse_scenario(spec.base, {**base_overrides(spec), **a.set, key: a.values[0] * a.to_si})
            except ConfigError as err:
                if err.detail.startswith("unknown key"):
                    raise ConfigError(f"axis[{i}].key", f"{key!r} is not a scenario key ({err.path}: {err.detail})") from None
    for key in ("packets",):
        v = spec.burst[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v >= 1:
            raise ConfigError(f"burst.{key}", f"must be a number >= 1 (mean burst length in packets), got {v!r}")
    sp = spec.formation["spacing"]
    if isinstance(sp, bool) or not isinstance(sp, (int, float)) or not (math.isfinite(sp) and sp > 0):
        raise ConfigError("formation.spacing", f"must be a number > 0 m, got {sp!r}")
    if spec.formation["graph"] not in ("tree", "chain"):
        raise ConfigError("formation.graph", f"expected tree or chain, got {spec.formation['graph']!r}")


def load_study(source: str | Path | dict) -> StudySpec:
    """A StudySpec from a TOML path or a table (a relative ``base`` is then read from the cwd)."""
    return parse_study(*read_study_table(source, "study"))
