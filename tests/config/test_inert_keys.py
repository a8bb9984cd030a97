"""A key that has no effect under the scenario's other values is an error naming both keys, or a
warning for an on/off switch's settings left in place while it is off (issue 38, item 4).

Before: ``network.neighbours.loss.p = 0.5`` with ``loss.kind = "none"`` and ``network.commands.*``
with ``command_link = "onboard"`` were accepted silently. The pairs are declared once, on the keys
(``schema.Needs``); this test enumerates every one of them from the schema
(``quavmj.config.inert.dependencies``), so a key another branch adds with a ``needs`` is covered
here without a new test.
"""

from __future__ import annotations

import dataclasses
import types
import typing
import warnings
from typing import Any, Literal, get_args, get_origin, get_type_hints

import pytest

import quavmj.cli
from quavmj.config import inert
from quavmj.config.scenario import Scenario, dump_scenario, load_scenario
from quavmj.config.schema import ConfigError

DEPENDENCIES = [d for d in inert.dependencies(Scenario) if "[]" not in d.path]


def _field(path: str) -> tuple[dataclasses.Field, Any]:
    """The dataclass field at ``path`` and its type."""
    cls: Any = Scenario
    parts = path.split(".")
    for i, part in enumerate(parts):
        f = {x.name: x for x in dataclasses.fields(cls)}[part]
        tp = get_type_hints(cls, include_extras=True)[part]
        if i == len(parts) - 1:
            return f, tp
        cls = next(m for m in (get_args(tp) or (tp,)) if dataclasses.is_dataclass(m))
    raise AssertionError(path)


def _default(f: dataclasses.Field) -> Any:
    return f.default_factory() if f.default is dataclasses.MISSING else f.default


def _probe(path: str) -> dict[str, Any]:
    """Overrides that set ``path`` to a valid value other than its default."""
    special = {"airframe.preset": "cf2", "airframe.torque_max": [50.0, 50.0, 50.0],
               "graph.adjacency": [[0, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]],
               "graph.pinning": [1, 0, 0, 0], "airframe.thrust_max": 40.0}
    if path in special:
        return {path: special[path]}
    f, tp = _field(path)
    default = _default(f)
    if dataclasses.is_dataclass(default):  # a table: its first number
        first = next(x for x in dataclasses.fields(default) if isinstance(getattr(default, x.name), float))
        return _probe(f"{path}.{first.name}")
    members = [m for m in (get_args(tp) if get_origin(tp) in (typing.Union, types.UnionType) else (tp,)) if m is not type(None)]
    tp = members[0] if members else tp
    if tp is bool:
        return {path: not default}
    if get_origin(tp) is Literal:
        return {path: next(v for v in get_args(tp) if v != default)}
    if tp is int:
        return {path: max(1, default // 2)}
    if tp is float:
        return {path: 0.01 if default in (0.0, None) else default * 0.5}
    raise AssertionError(f"{path}: no probe value for {tp}")


def _setting(dep: inert.Dependency, on: bool) -> dict[str, Any]:
    """Overrides that make ``dep``'s condition hold (``on``) or not, and enable every switch above it."""
    f, tp = _field(dep.control)
    default = _default(f)
    needs = dep.needs
    if on:
        value = needs.values[0] if needs.values is not None else (0.01 if tp is float else 100.0)
    elif not needs.holds(default):
        value = default
    else:
        options = get_args(tp) if get_origin(tp) is Literal else (False, True) if tp is bool else (0.0,)
        value = next(v for v in options if not needs.holds(v))
    out = {}
    for above in DEPENDENCIES:  # e.g. network.enabled for network.neighbours.loss.kind
        if dep.path.startswith(above.path + ".") or dep.control.startswith(above.path + "."):
            out.update(_setting(above, True))
    out[dep.control] = value
    return out


def _load(overrides: dict) -> tuple[Scenario | None, ConfigError | None, list[str]]:
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        try:
            sc, err = load_scenario("paper", overrides), None
        except ConfigError as e:
            sc, err = None, e
    return sc, err, [str(w.message) for w in seen if issubclass(w.category, inert.InertKeyWarning)]


def test_the_schema_declares_the_known_pairs():
    pairs = {(d.path, d.control) for d in DEPENDENCIES}
    for pair in [("network.neighbours.loss.p", "network.neighbours.loss.kind"),
                 ("network.commands", "network.command_link"), ("network.neighbours", "network.enabled"),
                 ("sensors.mocap", "sensors.enabled"), ("network.neighbours.range.l0", "network.neighbours.range.kind"),
                 ("network.commands.jitter", "network.commands.jitter_dist"), ("output.record_every", "output.record"),
                 ("graph.adjacency", "graph.kind"), ("aerodynamics.ground_z", "aerodynamics.ground_effect")]:
        assert pair in pairs
    assert len(DEPENDENCIES) >= 40


@pytest.mark.parametrize("dep", DEPENDENCIES, ids=[d.path for d in DEPENDENCIES])
def test_every_declared_key_is_refused_or_warned_where_it_has_no_effect(dep):
    probe = _probe(dep.path)
    off = {**_setting(dep, False), **probe}
    _, err, said = _load(off)
    control_name = dep.control.rsplit(".", 1)[-1]
    if dep.needs.warn:
        assert err is None, err
        assert len(said) == 1 and said[0].startswith(f"{dep.path}: has no effect with {dep.control} = ")
    else:
        assert err is not None, f"{off} accepted"
        # the dependent key's path, and the key it depends on (pre-existing checks name it by its last part)
        assert err.path == dep.path or str(err).startswith(dep.path), str(err)
        assert control_name in str(err), str(err)
    on = {**_setting(dep, True), **probe}
    _, err, said = _load(on)
    assert not said and (err is None or "has no effect" not in str(err)), (on, err, said)


@pytest.mark.filterwarnings("default::quavmj.config.inert.InertKeyWarning")  # the suite makes warnings errors
def test_the_issues_cases_end_to_end(tmp_path, capfd):
    code = quavmj.cli.main(["run", "--quiet", "--duration", "0.01", "--out", str(tmp_path / "a"),
                            "--set", "network.enabled=true", "--set", "network.neighbours.loss.p=0.5"])
    err = capfd.readouterr().err
    assert code == 2
    assert err == ("quavmj: error: network.neighbours.loss.p: has no effect with network.neighbours.loss.kind = 'none': "
                   "it applies when network.neighbours.loss.kind is 'bernoulli'; remove it or set "
                   "network.neighbours.loss.kind\n")
    code = quavmj.cli.main(["run", "--quiet", "--duration", "0.01", "--out", str(tmp_path / "b"),
                            "--set", "network.commands.latency=0.02"])
    err = capfd.readouterr().err
    assert code == 0
    assert ("quavmj: warning: network.commands: has no effect with network.command_link = 'onboard': it applies "
            "when network.command_link is 'radio' (ignored)\n") in err


def test_a_key_at_its_default_is_not_flagged_and_a_resolved_file_passes():
    _, err, said = _load({"network.neighbours.loss.p": 0.0, "output.record_every": 2})
    assert err is None and not said
    full = load_scenario("paper", {"network.enabled": True, "network.neighbours.loss.kind": "bernoulli",
                                   "network.neighbours.loss.p": 0.2})
    import tomllib

    again, err, said = _load(tomllib.loads(dump_scenario(full)))
    assert err is None and not said and again == full


def test_the_outermost_inactive_table_is_named_once():
    _, err, said = _load({"network.neighbours.loss.kind": "bernoulli", "network.neighbours.loss.p": 0.3})
    assert err is None  # network.enabled = false: the whole table is ignored, said once
    assert len(said) == 1 and said[0].startswith("network.neighbours: has no effect with network.enabled = false")
