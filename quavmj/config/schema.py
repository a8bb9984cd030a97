"""Typed conversion between TOML tables and frozen dataclasses, with key-path errors.

A scenario is a tree of frozen dataclasses. Reading one from TOML and writing
it back are the same walk over ``dataclasses.fields``: the TOML key path *is*
the field path, so an error can always name it (``controller.params.
observer_p.gamma: expected 3 numbers, got 2``) and a resolved scenario file is
just :func:`to_dict` of the tree.

Supported field types: ``bool``, ``int``, ``float``, ``str``, ``Literal[...]``,
nested dataclasses, ``tuple[X, ...]`` / ``tuple[X, Y]``, ``X | None`` and
*tagged unions* (a ``Union`` of dataclasses that each declare a ``kind:
Literal["..."]`` field; the table's ``kind`` picks the class). Array-valued
fields are annotated ``Array`` (any nested list of numbers; shape checks are the
owning dataclass's job in ``__post_init__``).
"""

from __future__ import annotations

import collections.abc
import dataclasses
import math
import types
import typing
from dataclasses import dataclass
from typing import Any, Literal, Union, get_args, get_origin, get_type_hints

from quavmj.errors import QuavmjError

__all__ = ["Array", "ConfigError", "Needs", "field_default", "from_dict", "key", "replace_path", "table", "to_dict"]


class ConfigError(QuavmjError, ValueError):
    """A scenario value is wrong; ``str(err)`` is one line starting with the key path."""

    def __init__(self, path: str, message: str):
        self.path = path
        self.detail = message
        super().__init__(f"{path}: {message}" if path else message)

    @classmethod
    def within(cls, path: str, message: str) -> "ConfigError":
        """``path: message``, without saying the path twice when the owner's message starts with it.

        ``("graph", "graph: no spanning tree")`` -> ``graph: no spanning tree``;
        ``("graph", "graph.adjacency: self-loop")`` -> ``graph.adjacency: self-loop``;
        ``("initial state", "initial state outside ...")`` -> ``initial state: outside ...``.
        """
        if message.startswith(path + ": "):
            return cls(path, message[len(path) + 2:])
        if message.startswith(path + "."):
            head, sep, rest = message.partition(": ")
            if sep and " " not in head:
                return cls(head, rest)
        if message.startswith(path + " "):
            return cls(path, message[len(path) + 1:])
        return cls(path, message)


class _ArrayMarker:
    """Annotation for a number or nested list of numbers (validated by its owner)."""


Array = typing.Annotated[Any, _ArrayMarker]


@dataclass(frozen=True)
class Needs:
    """A key that has an effect only under another key's value (``quavmj.config.inert``).

    ``key`` is a sibling in the same table, or a path from the scenario's root with a leading
    ``"/"`` (``"/airframe.model"``); the key acts when that one's value is in ``values``, or, with
    ``values = None``, when it is set (not None, 0 or false). Set to anything but its default
    while that does not hold, it is an error naming both keys, or a warning when ``warn`` (an
    on/off switch whose settings are commonly left in place while it is off).
    """

    key: str
    values: tuple[Any, ...] | None = None
    warn: bool = False

    def holds(self, value: Any) -> bool:
        """Whether the governing key's ``value`` makes this key act: in ``values``, or set at all when
        ``values`` is None."""
        if self.values is None:
            return value is not None and value is not False and value != 0
        return value in self.values

    def wanted(self) -> str:
        """What the other key must be, for a message: ``'bernoulli'``, ``one of 'disk', 'pathloss'``."""
        if self.values is None:
            return "set (> 0)"
        if len(self.values) == 1:
            return _shown(self.values[0])
        return f"one of {', '.join(_shown(v) for v in self.values)}"


def _shown(value: Any) -> str:
    return {True: "true", False: "false"}.get(value, repr(value)) if isinstance(value, bool) else repr(value)


def table(factory: Any, *, needs: Needs | None = None) -> Any:
    """A nested table field (documented by its own keys), optionally active only under ``needs``."""
    return dataclasses.field(default_factory=factory, metadata={"needs": needs} if needs else {})


def key(default: Any = dataclasses.MISSING, *, doc: str, unit: str = "", shape: str = "", shown: str = "",
        factory: Any = dataclasses.MISSING, needs: Needs | None = None) -> Any:
    """A scenario field with its entry in the key reference (``quavmj scenario keys``, docs/scenario.md).

    ``doc`` is the one-line meaning, ``unit`` the SI unit ("" for none), ``shape`` what an array
    takes (``"(3,) or (N,3)"``), ``shown`` the default as a reader should read it where the value
    itself says little (``None`` meaning "the preset's"). Kept on the field so that the reference
    cannot drift from the dataclass (quavmj.config.reference). ``needs``: the other key under
    whose value alone this one has an effect (:class:`Needs`).
    """
    meta = {"doc": doc, "unit": unit, "shape": shape, "shown": shown}
    if needs is not None:  # the one place a key declares what it depends on (quavmj.config.inert)
        meta["needs"] = needs
    if factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def _join(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def _is_array(tp: Any) -> bool:
    return get_origin(tp) is typing.Annotated and _ArrayMarker in get_args(tp)[1:]


def _type_name(value: Any) -> str:
    return {dict: "table", list: "array"}.get(type(value), type(value).__name__)


def _check_number(value: Any, path: str, integer: bool = False) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(path, f"expected {'an integer' if integer else 'a number'}, got {_type_name(value)} {value!r}")
    if integer:
        if isinstance(value, float):  # 4.0 is a float in TOML: say so rather than guess
            hint = f" (write {int(value)})" if value.is_integer() else ""
            raise ConfigError(path, f"expected an integer, got {value!r}{hint}")
        return value
    if not math.isfinite(value):
        raise ConfigError(path, f"must be finite, got {value!r}")
    return float(value)


def _convert_array(value: Any, path: str) -> Any:
    if isinstance(value, (list, tuple)):
        return tuple(_convert_array(v, _join(path, i)) for i, v in enumerate(value))
    return _check_number(value, path)


def _union_members(tp: Any) -> tuple[Any, ...] | None:
    if get_origin(tp) in (Union, types.UnionType):
        return get_args(tp)
    return None


def _kind_of(cls: type) -> str | None:
    hints = get_type_hints(cls, include_extras=True)
    tp = hints.get("kind")
    if tp is not None and get_origin(tp) is Literal:
        return get_args(tp)[0]
    return None


def _convert(value: Any, tp: Any, path: str) -> Any:
    if _is_array(tp):
        return _convert_array(value, path)
    members = _union_members(tp)
    if members is not None:
        non_none = [m for m in members if m is not type(None)]
        if value is None and len(non_none) < len(members):
            return None
        classes = [m for m in non_none if dataclasses.is_dataclass(m)]
        if classes and len(classes) == len(non_none):
            if not isinstance(value, dict):
                raise ConfigError(path, f"expected a table, got {_type_name(value)}")
            kinds = {_kind_of(c): c for c in classes}
            kind = value.get("kind")
            if kind not in kinds:
                raise ConfigError(_join(path, "kind"), f"expected one of {sorted(kinds)}, got {kind!r}")
            return from_dict(kinds[kind], value, path)
        last: ConfigError | None = None
        for member in non_none:
            try:
                return _convert(value, member, path)
            except ConfigError as err:
                last = err
        assert last is not None
        raise last
    origin = get_origin(tp)
    if origin in (collections.abc.Sequence, list):
        return _convert_array(value, path)
    if origin is Literal:
        allowed = get_args(tp)
        if value not in allowed:
            raise ConfigError(path, f"expected one of {list(allowed)}, got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(path, f"expected an array, got {_type_name(value)} {value!r}")
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], _join(path, i)) for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(path, f"expected {len(args)} values, got {len(value)}")
        return tuple(_convert(v, a, _join(path, i)) for i, (v, a) in enumerate(zip(value, args)))
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, path)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(path, f"expected true or false, got {_type_name(value)} {value!r}")
        return value
    if tp is int:
        return _check_number(value, path, integer=True)
    if tp is float:
        return _check_number(value, path)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(path, f"expected a string, got {_type_name(value)} {value!r}")
        return value
    if tp is Any:
        return value
    raise TypeError(f"{path}: unsupported annotation {tp!r}")


def from_dict(cls: type, data: Any, path: str = "") -> Any:
    """Build dataclass ``cls`` from a TOML table; unknown keys and bad types raise :class:`ConfigError`.

    Validation done by the dataclass itself (``__post_init__`` raising
    ``ValueError``) is re-raised with the key path of the table prefixed.
    """
    if not isinstance(data, dict):
        raise ConfigError(path, f"expected a table, got {_type_name(data)} {data!r}")
    hints = get_type_hints(cls, include_extras=True)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(_join(path, unknown[0]), f"unknown key (known: {', '.join(sorted(fields))})")
    kwargs = {}
    for name in fields:
        if name not in data:
            continue
        value = data[name]
        if isinstance(value, dict) and "kind" not in value:
            # A tagged table without "kind" keeps the kind of the field's default.
            default = field_default(fields[name])
            kind = getattr(default, "kind", None) if dataclasses.is_dataclass(default) else None
            if kind is not None and _union_members(hints[name]) is not None:
                value = {"kind": kind, **value}
        kwargs[name] = _convert(value, hints[name], _join(path, name))
    for name, field in fields.items():
        if name not in data and field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
            raise ConfigError(_join(path, name), "missing required key")
    try:
        return cls(**kwargs)
    except ConfigError as err:
        raise ConfigError(_join(path, err.path) if err.path else path, err.detail) from None
    except ValueError as err:
        raise ConfigError(path, str(err)) from None


def field_default(f: dataclasses.Field, missing: Any = None) -> Any:
    """A dataclass field's default value (its factory called), or ``missing`` for a required field."""
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return missing


def to_dict(obj: Any) -> Any:
    """The TOML-ready form of a dataclass tree (``None`` fields are left out)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {}
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if value is not None and f.init:
                out[f.name] = to_dict(value)
        return out
    if isinstance(obj, (tuple, list)):
        return [to_dict(v) for v in obj]
    if hasattr(obj, "tolist"):  # numpy scalars and arrays
        return obj.tolist()
    return obj


def replace_path(data: dict, path: str, value: Any) -> None:
    """Set ``data[a][b][c] = value`` for ``path = "a.b.c"`` in a plain dict tree (``--set``).

    A list index may appear as a numeric component (``disturbance.terms.0.kind``).
    """
    keys = path.split(".")
    node: Any = data
    for i, key in enumerate(keys[:-1]):
        here = ".".join(keys[: i + 1])
        if isinstance(node, list):
            if not key.isdigit() or int(key) >= len(node):
                raise ConfigError(here, f"no such list entry (length {len(node)})")
            node = node[int(key)]
        else:
            if not isinstance(node, dict):
                raise ConfigError(here, "is not a table")
            node = node.setdefault(key, {})
    last = keys[-1]
    if isinstance(node, list):
        if not last.isdigit() or int(last) >= len(node):
            raise ConfigError(path, f"no such list entry (length {len(node)})")
        node[int(last)] = value
    elif isinstance(node, dict):
        node[last] = value
    else:
        raise ConfigError(path, "parent is not a table")
