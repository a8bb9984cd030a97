"""MuJoCo-free formation controllers (installed as ``quavmj.controllers``).

Modules: ``kinematics`` (R, H, H⁻¹), ``graph`` (LeaderGraph), ``constraints`` (bounds),
``observer`` (TGESO / ESO), ``barrier``, ``position``, ``extraction``, ``attitude``,
``filters``, ``trigger``, ``params`` (parameter tree), ``formation`` (the composed controller),
``interface`` (Observation, Controller). Names below are imported lazily so that
``import quavmj.controllers`` stays cheap (numba is loaded on first use).
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "FormationController": "formation",
    "SIGNAL_LAYOUT": "formation",
    "FormationParams": "params",
    "ObserverParams": "params",
    "PositionGains": "params",
    "AttitudeGains": "params",
    "TriggerParams": "params",
    "FilterParams": "params",
    "GuardParams": "params",
    "PAPER_OFFSETS": "params",
    "LeaderGraph": "graph",
    "Bound": "constraints",
    "ConstraintGroup": "constraints",
    "StateConstraints": "constraints",
    "Observation": "interface",
    "Controller": "interface",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        mod = importlib.import_module(f"quavmj.controllers.{_EXPORTS[name]}")
        return getattr(mod, name)
    raise AttributeError(f"module 'quavmj.controllers' has no attribute {name!r}")
