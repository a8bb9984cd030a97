"""Which class a scenario's ``controller.kind`` names, and the dataclass of its parameters.

``kind`` is one of

* a built-in: ``"formation"`` (the paper's controller, whose table is ``ControllerSpec``),
  ``"se3"`` (geometric tracking on SE(3)), ``"pid"`` (cascaded PID);
* the name of an entry point in the group ``quavmj.controllers`` of an installed package
  (``[project.entry-points."quavmj.controllers"] mine = "mypkg.ctrl:MyController"``);
* a ``"package.module:Class"`` path importable from the current environment, or from the current
  directory (as ``python -m`` finds a module there: the directory is appended to ``sys.path``, after
  everything installed, only when nothing installed has that name).

Naming a module runs its code, as any Python plugin does: a scenario file that names one is as
trusted as the module itself.

A plugin class declares its parameters as a dataclass in the class attribute ``Params`` (keyword
defaults; validated in ``__post_init__`` with ``ValueError`` naming the field) and is built as
``Class(params, formation)`` with a :class:`quavmj.controllers.interface.Formation`. The rest of
the scenario's ``[controller]`` table (everything but ``kind``) is ``Params``' fields, checked
like every other key.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import inspect
import os
import sys
from importlib import metadata
from typing import Any

from quavmj.config.schema import ConfigError

__all__ = ["BUILTIN", "ENTRY_POINT_GROUP", "check_protocol", "params_type", "resolve"]

#: Built-in kinds other than "formation" (whose table is the scenario's ControllerSpec).
BUILTIN = {
    "se3": "quavmj.controllers.baselines.se3.controller:SE3Controller",
    "pid": "quavmj.controllers.baselines.pid.controller:PIDController",
}
ENTRY_POINT_GROUP = "quavmj.controllers"
_REQUIRED = ("reset", "step")
#: The protocol's call signatures (quavmj.controllers.interface, version 2), without ``self``.
SIGNATURES = {"reset": ("t", "obs", "airframe", "h"), "step": ("k", "t", "obs", "thrust", "torque")}
#: What the runner reads from a built controller without a default (quavmj.controllers.interface).
_REQUIRED_ATTRIBUTES = ("n", "signals", "signal_layout")


def _entry_point(kind: str) -> str | None:
    for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == kind:
            return ep.value
    return None


def resolve(kind: str) -> type:
    """The controller class ``kind`` names (ConfigError at ``controller.kind`` if it cannot)."""
    if not isinstance(kind, str) or not kind:
        raise ConfigError("controller.kind", f"expected a string, got {kind!r}")
    target = BUILTIN.get(kind) or _entry_point(kind) or (kind if ":" in kind else None)
    if target is None:
        names = ["formation", *BUILTIN, *(ep.name for ep in metadata.entry_points(group=ENTRY_POINT_GROUP))]
        raise ConfigError("controller.kind", f"{kind!r} is not a built-in or installed controller ({', '.join(names)}) "
                          "nor a 'package.module:Class' path")
    module_name, _, attr = target.partition(":")
    _find_in_cwd(module_name)
    try:
        module = importlib.import_module(module_name)
    except Exception as err:  # the user's module: say which and why, in one line
        first = str(err).splitlines()[0] if str(err) else ""
        raise ConfigError("controller.kind", f"importing {module_name!r} failed: {type(err).__name__}: {first}") from None
    obj: Any = module
    for part in attr.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            raise ConfigError("controller.kind", f"module {module_name!r} has no attribute {attr!r}")
    if not isinstance(obj, type):
        raise ConfigError("controller.kind", f"{target!r} is not a class")
    check_protocol(obj, target, built=False)
    params_type(obj, target)
    return obj


def _find_in_cwd(module_name: str) -> None:
    """Let a module in the current directory be found, as ``python -m`` would, when nothing on
    ``sys.path`` has its top-level name (the directory goes last: it never shadows an installed one)."""
    top = module_name.split(".")[0]
    if not top.isidentifier() or top in sys.modules:
        return
    try:
        if importlib.util.find_spec(top) is not None:
            return
    except (ImportError, ValueError):
        return
    cwd = os.getcwd()
    if cwd not in sys.path and (os.path.isfile(os.path.join(cwd, f"{top}.py"))
                                or os.path.isdir(os.path.join(cwd, top))):
        sys.path.append(cwd)
        importlib.invalidate_caches()


def check_protocol(obj: Any, name: str, *, built: bool = True, path: str = "controller.kind") -> None:
    """ConfigError naming the protocol members ``obj`` lacks: the methods of a class, and once it is
    ``built`` also the attributes its ``__init__`` sets (a run would otherwise fail mid-way); a
    ``reset`` or ``step`` that cannot take the protocol's arguments is named with the signature
    expected (a controller written to an earlier version of the protocol)."""
    missing = [m for m in _REQUIRED if not callable(getattr(obj, m, None))]
    if built:
        missing += [m for m in _REQUIRED_ATTRIBUTES if not hasattr(obj, m)]
    if missing:
        raise ConfigError(path, f"{name!r} does not implement the controller protocol "
                          f"(no {', '.join(missing)}; see quavmj.controllers.interface)")
    for method, params in SIGNATURES.items():
        fn = getattr(obj, method)
        try:
            sig = inspect.signature(fn)
        except (TypeError, ValueError):  # a builtin or C method: nothing to check
            continue
        bound_self = isinstance(obj, type) and inspect.isfunction(fn)  # a plain method of a class: self first
        try:
            sig.bind(*([None] if bound_self else []), *params)
        except TypeError:
            shown = str(sig).replace("(self, ", "(").replace("(self)", "()")
            raise ConfigError(path, f"{name!r}: {method}{shown} does not match the protocol's "
                              f"{method}({', '.join(params)}) (quavmj.controllers.interface, version 2)") from None


def params_type(cls: type, target: str | None = None) -> type:
    """The class's ``Params`` dataclass (ConfigError if it declares none)."""
    params = getattr(cls, "Params", None)
    if not (isinstance(params, type) and dataclasses.is_dataclass(params)):
        raise ConfigError("controller.kind", f"{target or cls.__name__!r} declares no parameter dataclass "
                          "(class attribute Params)")
    return params
