"""The scenario's ``[[disturbance]]`` tables (paper section 4, plus wind): one dataclass per ``kind``.

quavmj.simulation.compose maps each onto the physics object it describes (``SinusoidsSpec`` onto
``quavmj.physics.disturbances.Sinusoids``, ``DrydenWindSpec`` onto ``quavmj.physics.wind.DrydenWind``,
...); the ``Spec`` suffix keeps a table apart from its object. Re-exported by
:mod:`quavmj.config.scenario`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from quavmj.config.schema import Array

__all__ = ["DisturbanceSpec", "PaperDisturbanceSpec", "SinusoidsSpec", "StrongDisturbanceSpec", "ConstantWindSpec",
           "DrydenWindSpec"]


@dataclass(frozen=True)
class PaperDisturbanceSpec:
    """The nominal sinusoids of controllers/README.md §3 (four agents), scaled by ``scale``."""

    kind: Literal["paper"] = "paper"
    scale: float = 1.0


@dataclass(frozen=True)
class SinusoidsSpec:
    """``D1 = a1 sin(w1 t + ph1)``, ``D2 = a2 cos(w2 t + ph2)``, each (3,) or (N,3)."""

    kind: Literal["sinusoids"] = "sinusoids"
    a1: Array = (0.0, 0.0, 0.0)
    w1: Array = (0.0, 0.0, 0.0)
    a2: Array = (0.0, 0.0, 0.0)
    w2: Array = (0.0, 0.0, 0.0)
    ph1: Array = (0.0, 0.0, 0.0)
    ph2: Array = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class StrongDisturbanceSpec:
    """The paper's strong case (controllers/README.md §3): amplitude ``scale`` on D1 and/or D2."""

    kind: Literal["strong"] = "strong"
    d1: bool = True
    d2: bool = True
    scale: float = 100.0


@dataclass(frozen=True)
class ConstantWindSpec:
    kind: Literal["constant_wind"] = "constant_wind"
    velocity: Array = (2.0, 0.0, 0.0)  # m/s, (3,) or (N,3)


@dataclass(frozen=True)
class DrydenWindSpec:
    """Seeded Dryden turbulence on top of a mean wind (uses the scenario seed)."""

    kind: Literal["dryden"] = "dryden"
    mean: Array = (0.0, 0.0, 0.0)  # m/s
    sigma: Array = (1.0, 1.0, 0.5)  # m/s
    length_scale: Array = (200.0, 200.0, 50.0)  # m
    airspeed: float = 5.0  # m/s, the frozen-turbulence convection speed


DisturbanceSpec = PaperDisturbanceSpec | SinusoidsSpec | StrongDisturbanceSpec | ConstantWindSpec | DrydenWindSpec
