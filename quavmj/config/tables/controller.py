"""The scenario's ``[controller]`` table: the paper's controller, or a controller of another kind.

``kind = "formation"`` (the default) is :class:`ControllerSpec`, every gain of the paper's
controller; any other kind (``quavmj.config.controller_kinds``) is a
:class:`PluginControllerSpec` holding the named class's own validated parameters.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

from quavmj.config.schema import ConfigError, from_dict, key
from quavmj.controllers.params import ControllerGains

__all__ = ["ControllerSpec", "PluginControllerSpec", "plugin_controller"]


@dataclass(frozen=True)
class ControllerSpec(ControllerGains):
    """The paper's formation controller (controllers/README.md §5–§11): every gain of
    ``quavmj.controllers.params.ControllerGains`` (controllers/README.md §12 defaults) plus switches.

    ``observer``, ``init`` and ``trigger`` are shortcuts that set both loops at once
    (``observer = "eso"`` is the fixed-gain comparison ESO); once applied they are folded
    into ``observer_p`` / ``observer_att`` / ``trigger_p`` / ``trigger_att`` and cleared, so
    the resolved file states every loop's setting exactly once.
    """

    kind: Literal["formation"] = "formation"
    observer: Literal["tgeso", "eso"] | None = key(None, shown="unset", doc="shortcut: the observer of both loops "
                                                   "(sets observer_p.mode and observer_att.mode), as --observer")
    init: Literal["warm", "cold"] | None = key(None, shown="unset", doc="shortcut: both observers' initialisation "
                                               "(observer_*.init), as --init")
    trigger: Literal["aetm", "fixed", "time"] | None = key(None, shown="unset", doc="shortcut: both loops' trigger "
                                                           "(trigger_*.mode), as --trigger")

    def __post_init__(self):
        fold = {}
        if self.observer is not None:
            mode = "fixed" if self.observer == "eso" else "tgeso"
            fold["observer_p"] = dataclasses.replace(fold.get("observer_p", self.observer_p), mode=mode)
            fold["observer_att"] = dataclasses.replace(fold.get("observer_att", self.observer_att), mode=mode)
        if self.init is not None:
            fold["observer_p"] = dataclasses.replace(fold.get("observer_p", self.observer_p), init=self.init)
            fold["observer_att"] = dataclasses.replace(fold.get("observer_att", self.observer_att), init=self.init)
        if self.trigger is not None:
            fold["trigger_p"] = dataclasses.replace(self.trigger_p, mode=self.trigger)
            fold["trigger_att"] = dataclasses.replace(self.trigger_att, mode=self.trigger)
        for name, value in fold.items():
            object.__setattr__(self, name, value)
        for name in ("observer", "init", "trigger"):
            object.__setattr__(self, name, None)
        if self.variant not in ("paper", "realizable"):
            raise ConfigError("variant", f"{self.variant!r} is not one of 'paper', 'realizable'")
        try:
            self.realizable.check(0.0)
        except ValueError as err:
            name, _, rest = str(err).partition(": ")
            raise ConfigError(name, rest) from None
        if self.variant == "realizable":  # the variant's gains where the paper's defaults stand (resolved: stated)
            from quavmj.controllers.realizable.gains import with_realizable_defaults

            real = with_realizable_defaults(self)
            for f in dataclasses.fields(ControllerGains):
                object.__setattr__(self, f.name, getattr(real, f.name))


@dataclass(frozen=True)
class PluginControllerSpec:
    """A controller of another ``kind`` than the paper's (``quavmj.config.controller_kinds``): the
    kind as written and its parameters, an instance of the class's ``Params`` dataclass. In TOML
    both sit flat in ``[controller]``: ``kind = "se3"``, ``omega_x = 3.0``, …"""

    kind: str
    params: Any


def plugin_controller(table: dict) -> PluginControllerSpec:
    """``[controller]`` of a non-paper ``kind``: the kind's ``Params`` from the table's other keys, errors
    re-addressed to ``controller.<key>``."""
    from quavmj.config.controller_kinds import params_type, resolve

    kind = table.get("kind")
    params_cls = params_type(resolve(kind))
    try:
        params = from_dict(params_cls, {k: v for k, v in table.items() if k != "kind"}, "controller")
    except ConfigError as err:  # "controller: kp: must be > 0" -> "controller.kp: must be > 0"
        head, sep, rest = err.detail.partition(": ")
        field = head.rsplit(".", 1)[-1]
        if err.path == "controller" and sep and field in {f.name for f in dataclasses.fields(params_cls)}:
            raise ConfigError(f"controller.{field}", rest) from None
        raise
    check_bounds(params)
    return PluginControllerSpec(kind, params)


def _entries(value: Any, path: str):
    """``(path, number)`` for a scalar or every entry of a nested sequence."""
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            yield from _entries(v, f"{path}[{i}]")
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        yield path, value


def check_bounds(params: Any) -> None:
    """ConfigError at ``controller.<field>[i]`` for a value outside a bound its ``Params`` field
    declares (``quavmj.controllers.plugin_params.param``), for every controller kind alike."""
    import operator

    from quavmj.controllers.plugin_params import BOUNDS

    ops = {"gt": operator.gt, "ge": operator.ge, "lt": operator.lt, "le": operator.le}
    for f in dataclasses.fields(params):
        bounds = f.metadata.get("bounds") or {}
        for where, x in _entries(getattr(params, f.name), f"controller.{f.name}"):
            for name, bound in bounds.items():
                if not ops[name](x, bound):
                    raise ConfigError(where, f"must be {BOUNDS[name]} {bound:g}, got {x!r}")
