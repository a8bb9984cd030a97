"""The scenario's ``[[disturbance]]`` tables (paper section 4, plus wind): one dataclass per ``kind``.

quavmj.simulation.compose maps each onto the physics object it describes (``SinusoidsSpec`` onto
``quavmj.physics.disturbances.Sinusoids``, ``DrydenWindSpec`` onto ``quavmj.physics.wind.DrydenWind``,
...); the ``Spec`` suffix keeps a table apart from its object. Re-exported by
:mod:`quavmj.config.scenario`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from quavmj.config.schema import Array, key

__all__ = ["DisturbanceSpec", "PaperDisturbanceSpec", "SinusoidsSpec", "StrongDisturbanceSpec", "ConstantWindSpec",
           "DrydenWindSpec"]


@dataclass(frozen=True)
class PaperDisturbanceSpec:
    """The nominal sinusoids of controllers/README.md §3 (four agents), scaled by ``scale``."""

    kind: Literal["paper"] = "paper"
    scale: float = key(1.0, doc="factor on the paper's amplitudes")


@dataclass(frozen=True)
class SinusoidsSpec:
    """``D1 = a1 sin(w1 t + ph1)``, ``D2 = a2 cos(w2 t + ph2)``, each (3,) or (N,3)."""

    kind: Literal["sinusoids"] = "sinusoids"
    a1: Array = key((0.0, 0.0, 0.0), unit="m/s^2", shape="(3,) or (N,3)", doc="amplitude of D1 (translational)")
    w1: Array = key((0.0, 0.0, 0.0), unit="rad/s", shape="(3,) or (N,3)", doc="frequency of D1")
    a2: Array = key((0.0, 0.0, 0.0), unit="rad/s^2", shape="(3,) or (N,3)", doc="amplitude of D2 (rotational)")
    w2: Array = key((0.0, 0.0, 0.0), unit="rad/s", shape="(3,) or (N,3)", doc="frequency of D2")
    ph1: Array = key((0.0, 0.0, 0.0), unit="rad", shape="(3,) or (N,3)", doc="phase of D1")
    ph2: Array = key((0.0, 0.0, 0.0), unit="rad", shape="(3,) or (N,3)", doc="phase of D2")


@dataclass(frozen=True)
class StrongDisturbanceSpec:
    """The paper's strong case (controllers/README.md §3): amplitude ``scale`` on D1 and/or D2."""

    kind: Literal["strong"] = "strong"
    d1: bool = key(True, doc="the strong term on D1 (translational)")
    d2: bool = key(True, doc="the strong term on D2 (rotational)")
    scale: float = key(100.0, doc="amplitude of the strong terms")


@dataclass(frozen=True)
class ConstantWindSpec:
    """A steady world wind [m/s] for all agents or per agent, acting through the airframe's drag."""

    kind: Literal["constant_wind"] = "constant_wind"
    velocity: Array = key((2.0, 0.0, 0.0), unit="m/s", shape="(3,) or (N,3)",
                          doc="wind velocity (acts through airframe.drag_lin / drag_quad)")


@dataclass(frozen=True)
class DrydenWindSpec:
    """Seeded Dryden turbulence on top of a mean wind (uses the scenario seed)."""

    kind: Literal["dryden"] = "dryden"
    mean: Array = key((0.0, 0.0, 0.0), unit="m/s", shape="(3,)", doc="mean wind the gusts add to")
    sigma: Array = key((1.0, 1.0, 0.5), unit="m/s", shape="(3,)", doc="gust intensity per axis")
    length_scale: Array = key((200.0, 200.0, 50.0), unit="m", shape="(3,)", doc="turbulence length scales")
    airspeed: float = key(5.0, unit="m/s", doc="the frozen-turbulence convection speed")


DisturbanceSpec = PaperDisturbanceSpec | SinusoidsSpec | StrongDisturbanceSpec | ConstantWindSpec | DrydenWindSpec
