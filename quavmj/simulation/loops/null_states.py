"""Null states: what the shared realism loop is handed for a stage a run leaves off.

The realism loop (``quavmj.simulation.pipeline``) takes a state for every stage of the pipeline
that has one, so that one compiled signature serves every combination of realism stages. A stage
that is off is never called, but its argument must have the *type* of the state its ``make``
builds: the same NamedTuple class with, field by field, an array of the same dtype, number of
dimensions and layout (here zero-sized), or a scalar of the same kind. The table below is that type,
written out; ``tests/simulation/test_shared_loop.py`` checks it against ``numba.typeof`` of real states, so a
field added to a state without its null form fails there (and a stage without an entry simply
gets a loop of its own, as before).
"""

from __future__ import annotations

import importlib
import inspect
from typing import Any, Callable

import numpy as np

__all__ = ["null_state", "state_class_name", "NULLS"]

F, I, U, B, I32 = np.float64, np.int64, np.uint64, np.bool_, np.int32


def _a(ndim: int, dtype=F) -> np.ndarray:
    return np.zeros((0,) * ndim, dtype)


def _link_model():
    from quavmj.network.links import LinkModel

    ints = {"jitter_kind", "loss_kind", "range_kind", "max_delay"}
    return LinkModel(**{f: 0 if f in ints else 0.0 for f in LinkModel._fields})


def _links():
    from quavmj.network.links import Links

    return Links(_a(1, U), _a(1, I), _a(1, I), _a(2, I), _a(2, I), _a(1, I), _a(2, I), _a(1))


def _sensors():
    from quavmj.simulation.stages.sensing import SensorState

    return SensorState(_a(1, I), _a(1), _a(3), _a(3), _a(3), _a(4), _a(3), _a(1, U), _a(1, I), _a(2), _a(1), _a(1),
                       _a(1, I), _a(1, I), _a(2), _a(3), _a(3), _a(3), _a(3))


def _neighbours():
    from quavmj.simulation.stages.neighbour import NeighbourState

    return NeighbourState(_link_model(), _links(), 0, False, _a(1, I), _a(1, I), _a(2), _a(2), _a(1), _a(1), _a(1),
                          _a(3), _a(1), _a(1, B), _a(1, B), _a(1, I), _a(2), _a(2, B), _a(1, B), _a(3, I32), _a(2, B))


def _command_link():
    from quavmj.simulation.stages.command import CommandState

    return CommandState(_link_model(), _links(), False, False, _a(2, B), _a(2), _a(3), _a(2), _a(3), _a(3, B),
                        _a(3, I32), _a(3, B))


def _aerodynamics():
    from quavmj.simulation.stages.aero import AeroState

    return AeroState(_a(2), _a(1), 0.0, False, False, False, _a(1))


def _separation():
    from quavmj.simulation.stages.separation import SeparationState

    return SeparationState(_a(1), _a(1, I), _a(1, I), _a(1), _a(2), _a(1, I), _a(2))


def _lag():
    from quavmj.simulation.stages.lag import LagState

    return LagState(0.0, 0.0, _a(1), _a(2), _a(1), _a(2))


def _rotors():
    from quavmj.simulation.stages.rotor import RotorState

    return RotorState(_a(3), _a(3), _a(1), _a(2), False, _a(2), _a(2), _a(1), _a(2), _a(1), _a(2), _a(1, B), _a(2),
                      _a(2, I), _a(3), _a(3), _a(2), _a(3))


def _measure():
    from quavmj.simulation.stages.measure import MeasureState

    return MeasureState(_a(5), _a(5), _a(2), _a(2), _a(2, I), _a(3, B))


#: The state class a stage's ``make`` returns (its return annotation) -> the builder of its null state.
#: Keyed by class name rather than by the factory's module path, so that moving a stage module changes
#: nothing here (the builders import the classes by their module path, as any import).
NULLS: dict[str, Callable[[], Any]] = {
    "SensorState": _sensors,
    "NeighbourState": _neighbours,
    "CommandState": _command_link,
    "AeroState": _aerodynamics,
    "SeparationState": _separation,
    "LagState": _lag,
    "RotorState": _rotors,
    "MeasureState": _measure,
}


def state_class_name(factory: str) -> str:
    """The name of the class the state factory ``"module:function"`` is annotated to return."""
    module, name = factory.split(":")
    returns = inspect.signature(getattr(importlib.import_module(module), name)).return_annotation
    return returns if isinstance(returns, str) else getattr(returns, "__name__", "")


def null_state(factory: str) -> Any | None:
    """The null state of the stage whose state ``factory`` (``"module:function"``) makes; ``None``
    if it has none. The builder's class must be the one the factory returns (checked)."""
    build = NULLS.get(state_class_name(factory))
    if build is None:
        return None
    null = build()
    return null if type(null).__name__ == state_class_name(factory) else None
