"""Scenario keys as properties (issue 39, hypothesis): every key the reference lists as a bool
refuses integers (0/1 too), floats and strings with a one-line error naming the key, and takes
true/false; every integer key refuses a bool. The keys come from ``quavmj.config.reference`` (the
generated key table), so a bool key added anywhere is covered without a line here."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quavmj.config import inert, reference
from quavmj.config.scenario import Scenario, load_scenario
from quavmj.config.schema import ConfigError

ROWS = reference.rows()
BOOL_KEYS = [(r.path, r.kind) for r in ROWS if r.type == "bool"]
INT_KEYS = [(r.path, r.kind) for r in ROWS if r.type == "integer"]
NOT_BOOLS = st.one_of(st.integers(), st.sampled_from([0, 1]), st.floats(allow_nan=False), st.text(max_size=8),
                      st.sampled_from(["true", "false", "1", "0", "yes"]))


def _load(path: str, kind: str, value):
    """The paper scenario with ``path = value`` (in a table of ``kind`` where the key lives in one)."""
    if path.startswith("disturbance[]."):
        return load_scenario({"disturbance": [{"kind": kind, path.split(".", 1)[1]: value}]})
    overrides = {path: value}
    if path.startswith("controller.") and kind and kind != "formation":
        overrides = {"controller.kind": kind, **overrides}
    return load_scenario("paper", {**_enabling(path), **overrides})


def _enabling(path: str) -> dict:
    """The keys that give ``path`` an effect (quavmj.config.inert's declared dependencies, followed
    up the chain), so that setting it is a question of its type and not of an inert key."""
    deps = inert.dependencies(Scenario)
    types = {r.path: r.type for r in ROWS}
    out: dict = {}
    todo = [path]
    while todo:
        p = todo.pop()
        for d in deps:
            if (p == d.path or p.startswith(d.path + ".")) and d.control not in out:
                if d.needs.values:
                    out[d.control] = d.needs.values[0]
                else:  # "set": true for a switch, a positive value for a quantity
                    out[d.control] = {"bool": True, "integer": 1}.get(types.get(d.control), 1.0)
                todo.append(d.control)
    return out


def _read(sc, path: str):
    node = sc
    for part in path.replace("[]", ".0").split("."):
        node = node[int(part)] if part.isdigit() else getattr(node, part, None) if not isinstance(node, dict) \
            else node.get(part)
    return node


def test_the_reference_lists_the_bool_keys():
    paths = {p for p, _ in BOOL_KEYS}
    assert {"sensors.enabled", "network.enabled", "aerodynamics.rotor_drag", "graph.allow_cycles",
            "disturbance[].d1", "safety.strict"} <= paths, sorted(paths)


@pytest.mark.parametrize("path, kind", BOOL_KEYS, ids=[p for p, _ in BOOL_KEYS])
def test_a_bool_key_takes_true_and_false(path, kind):
    for value in (True, False):
        try:
            sc = _load(path, kind, value)
        except ConfigError as err:  # a rule between keys may refuse one (downwash needs rotors): not its type
            assert "true or false" not in str(err), f"{path} = {value}: {err}"
            continue
        got = _read(sc, path)
        if got is not None:
            assert got is value, f"{path} = {value} reads back as {got!r}"


@settings(max_examples=8, deadline=None)
@given(value=NOT_BOOLS)
@pytest.mark.parametrize("path, kind", BOOL_KEYS, ids=[p for p, _ in BOOL_KEYS])
def test_a_bool_key_refuses_numbers_and_strings_naming_the_key(path, kind, value):
    try:
        sc = _load(path, kind, value)
    except ConfigError as err:
        key = path.replace("[]", "[0]").split(".")[-1]
        assert key in str(err) and "true or false" in str(err), f"{path} = {value!r}: {err}"
    else:
        pytest.fail(f"{path} = {value!r} accepted (reads back as {_read(sc, path)!r}): a bool key must refuse it")


@settings(max_examples=4, deadline=None)
@given(value=st.booleans())
@pytest.mark.parametrize("path, kind", INT_KEYS, ids=[p for p, _ in INT_KEYS])
def test_an_integer_key_refuses_a_bool(path, kind, value):
    try:
        sc = _load(path, kind, value)
    except ConfigError as err:
        assert path.replace("[]", "[0]").split(".")[-1] in str(err), f"{path} = {value!r}: {err}"
    else:
        pytest.fail(f"{path} = {value!r} accepted (reads back as {_read(sc, path)!r}): an integer key must refuse a bool")
