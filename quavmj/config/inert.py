"""Keys that have no effect under the scenario's other values: an error naming both keys, or a
warning for an on/off switch whose settings are commonly left in place while it is off.

Why: ``network.neighbours.loss.p = 0.5`` with ``loss.kind = "none"``, or ``network.commands.*``
with ``command_link = "onboard"``, were accepted silently: the run did not do what its file said.
Each such dependency is declared once, on the key itself (``schema.key(..., needs=Needs(...))`` or
``schema.table(Cls, needs=...)`` for a whole table); this module derives every pair from the
dataclass tree (:func:`dependencies`, which the tests enumerate) and checks a resolved scenario
against them (:func:`check`). A key counts as set when its value differs from its default, so a
resolved ``scenario.toml``, which states every default, passes.
"""

from __future__ import annotations

import dataclasses
import types
import typing
import warnings
from dataclasses import dataclass
from typing import Any, get_args, get_origin, get_type_hints

from quavmj.config.schema import ConfigError, Needs, field_default

__all__ = ["Dependency", "InertKeyWarning", "check", "dependencies"]


class InertKeyWarning(UserWarning):
    """A key set while the switch it belongs to is off (the run ignores it)."""


@dataclass(frozen=True)
class Dependency:
    """``path`` has an effect only when ``control`` is as ``needs`` says (both full key paths)."""

    path: str
    control: str
    needs: Needs
    cls: type  # the table that declares it


def _control_path(table_path: str, needs: Needs) -> str:
    if needs.key.startswith("/"):
        return needs.key[1:]
    return f"{table_path}.{needs.key}" if table_path else needs.key


def _dataclasses_in(tp: Any) -> list[type]:
    if dataclasses.is_dataclass(tp):
        return [tp]
    if get_origin(tp) in (typing.Union, types.UnionType):
        return [m for m in get_args(tp) if dataclasses.is_dataclass(m)]
    return []


def dependencies(cls: type, prefix: str = "") -> list[Dependency]:
    """Every declared dependency under the dataclass ``cls`` (e.g. the ``Scenario``), depth first; a
    table in an array of tables (``[[disturbance]]``) is named with ``[]``."""
    hints = get_type_hints(cls, include_extras=True)
    out: list[Dependency] = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        path = f"{prefix}.{f.name}" if prefix else f.name
        needs = f.metadata.get("needs")
        if needs is not None:
            out.append(Dependency(path, _control_path(prefix, needs), needs, cls))
        tp = hints[f.name]
        if get_origin(tp) is tuple and get_args(tp) and get_args(tp)[-1] is Ellipsis:
            tp, path = get_args(tp)[0], f"{path}[]"
        for member in _dataclasses_in(tp):
            out += dependencies(member, path)
    return out


def _lookup(root: Any, path: str) -> Any:
    node = root
    for part in path.split("."):
        node = getattr(node, part)
    return node


def _differs(value: Any, default: Any) -> bool:
    if default is dataclasses.MISSING:
        return False
    try:
        return bool(value != default)
    except ValueError:  # arrays: compare element-wise
        import numpy as np

        return not np.array_equal(np.asarray(value, dtype=object), np.asarray(default, dtype=object))


def _walk(obj: Any, path: str, root: Any, found: list[tuple[str, str, Needs, Any]]) -> None:
    for f in dataclasses.fields(obj):
        if not f.init:
            continue
        value = getattr(obj, f.name)
        here = f"{path}.{f.name}" if path else f.name
        needs = f.metadata.get("needs")
        if needs is not None:
            control = _control_path(path, needs)
            state = _lookup(root, control) if needs.key.startswith("/") else getattr(obj, needs.key)
            if not needs.holds(state):
                if _differs(value, field_default(f, dataclasses.MISSING)):
                    found.append((here, control, needs, state))
                continue  # an inactive table: its own keys are not looked at
        if dataclasses.is_dataclass(value):
            _walk(value, here, root, found)
        elif isinstance(value, tuple):
            for i, item in enumerate(value):
                if dataclasses.is_dataclass(item):
                    _walk(item, f"{here}[{i}]", root, found)


def _message(control: str, needs: Needs, state: Any) -> str:
    shown = {True: "true", False: "false", None: "unset"}.get(state, repr(state)) if state in (True, False, None) \
        else repr(state)
    return f"has no effect with {control} = {shown}: it applies when {control} is {needs.wanted()}"


def check(scenario: Any) -> list[str]:
    """Raise ConfigError for the first key that has no effect (naming it and the key it depends on);
    warn (:class:`InertKeyWarning`) for those of a switch that is off; the warnings' texts."""
    found: list[tuple[str, str, Needs, Any]] = []
    _walk(scenario, "", scenario, found)
    said = []
    for path, control, needs, state in found:
        if not needs.warn:
            raise ConfigError(path, f"{_message(control, needs, state)}; remove it or set {control}")
    for path, control, needs, state in found:
        text = f"{path}: {_message(control, needs, state)} (ignored)"
        warnings.warn(text, InertKeyWarning, stacklevel=3)
        said.append(text)
    return said
