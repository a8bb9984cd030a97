"""The plant's tables: ``[physics]`` (step, integrator, gravity, collisions), ``[airframe]`` (ideal or rotors, its
preset and overrides, the command lag) and ``[aerodynamics]`` (drag, ground effect, downwash)."""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from quavmj.config.schema import Array, ConfigError, Needs, key
from quavmj.physics.airframes import RotorAirframe, load_airframe
from quavmj.physics.scene_config import PAPER_INERTIA, PAPER_MASS, THRUST_MAX, TORQUE_MAX


@dataclass(frozen=True)
class Physics:
    """MuJoCo options. ``actuation = "auto"`` picks the MJCF site actuators up to
    ``auto_wrench_above`` agents (the paper's four) and the wrench path above (and for every rotor
    airframe, which has no reference run to keep bit for bit): site transmission
    makes ``mj_step`` O(N^2), and the wrench path (quavmj.physics.wrench_callback) gives the same trajectory to
    rounding while costing less at every size measured (closed loop, µs per step: N = 4 23.7 vs
    15.7, N = 8 46.5 vs 24.2, N = 16 106 vs 42).
    ``visual_geoms``: the stepped model has no visual geoms unless asked for (they are massless
    and contact-free, so no trajectory changes; the recording draws the quads from the MJCF)."""

    integrator: Literal["RK4", "Euler", "implicit", "implicitfast"] = key("RK4", doc="MuJoCo's integrator")
    timestep: float = key(0.001, unit="s", doc="physics step h (the duration must be a multiple of it)")
    gravity: float = key(9.8, unit="m/s^2", doc="g, acting along -z")
    fluid: bool = key(False, doc="MuJoCo's fluid forces on the bodies (the paper has none)")
    actuation: Literal["auto", "actuators", "wrench"] = key(
        "auto", doc="how commands reach MuJoCo: MJCF site actuators or the wrench callback; auto picks by N")
    auto_wrench_above: int = key(4, doc="with actuation = auto, the wrench path above this many agents",
                                 needs=Needs("actuation", ("auto",)))
    visual_geoms: bool = key(False, doc="keep the quads' visual geoms in the stepped model (for rendering)")
    collisions: Literal["auto", "on", "off"] = key(
        "auto", doc="quad-quad contacts; auto: on for airframe.model = rotors")

    def __post_init__(self):
        if not self.timestep > 0:
            raise ConfigError("timestep", f"must be > 0 s, got {self.timestep}")
        if not self.gravity >= 0:
            raise ConfigError("gravity", f"must be >= 0 m/s^2, got {self.gravity}")


@dataclass(frozen=True)
class Airframe:
    """Shared by all agents unless ``agents.mass`` / ``agents.inertia`` override per agent.

    ``model = "ideal"`` (the paper's, the default): the commanded collective thrust and body
    torques act as they are, clipped to ``thrust_max`` / ``torque_max`` (default the paper's m, J
    and the limits of assets/quadrotor.xml, 48 N and 100 N m: :meth:`limits`). ``model = "rotors"``: four rotors of the ``preset``
    (``paper``, ``cf2``, ``x2`` from ``assets/airframes/``, or a parameter file's path) with a mixer,
    per-rotor limits and a first-order thrust lag (``tau_m`` overrides the preset's spin-up and
    spin-down time constants); mass and inertia default to the preset's, and the limits are the
    rotors' (``thrust_max`` / ``torque_max`` are then not set). See quavmj.physics.rotors.
    ``command_lag`` [s] (ideal airframe only; 0, the default, is none): the commanded thrust and
    torques act through one first-order lag of that time constant (quavmj.simulation.stages.lag), an
    actuator lag apart from rotor saturation.

    ``drag_lin`` [N s/m] and ``drag_quad`` [N s^2/m^2] act on the airspeed ``v - wind``
    (zero in the paper, which has no drag; a wind term needs them > 0 to act).
    """

    model: Literal["ideal", "rotors"] = key("ideal", doc="ideal: commanded thrust and torques act as they are; "
                                            "rotors: four rotors with a mixer and a thrust lag")
    preset: str = key("paper", doc="rotor parameters (model = rotors): paper, cf2, x2 or the path of a .toml file",
                      needs=Needs("model", ("rotors",)))
    mass: float | None = key(None, unit="kg", shown="1.4 (rotors: the preset's)", doc="mass of every agent")
    inertia: Array | None = key(None, unit="kg m^2", shape="(3,)", shown="[0.0211, 0.0219, 0.0366] (rotors: the "
                                "preset's)", doc="diagonal of the body inertia J")
    thrust_max: float | None = key(None, unit="N", shown="48 (rotors: from the rotors)",
                                   doc="collective thrust limit of the ideal airframe", needs=Needs("model", ("ideal",)))
    torque_max: Array | None = key(None, unit="N m", shape="(3,)", shown="[100, 100, 100] (rotors: from the rotors)",
                                   doc="body torque limit per axis of the ideal airframe", needs=Needs("model", ("ideal",)))
    tau_m: float | None = key(None, unit="s", shown="the preset's",
                              doc="both rotor time constants (spin-up and spin-down), model = rotors",
                              needs=Needs("model", ("rotors",)))
    command_lag: float = key(0.0, unit="s", doc="time constant of a first-order lag on the commanded thrust and "
                             "torques, model = ideal (0: none, the commands act at once)")
    drag_lin: Array = key((0.0, 0.0, 0.0), unit="N s/m", shape="(3,)",
                          doc="linear drag on the airspeed v - wind; wind needs drag_lin or drag_quad > 0 (the "
                              "paper's 1.4 kg quad: [0.25, 0.25, 0.1])")
    drag_quad: Array = key((0.0, 0.0, 0.0), unit="N s^2/m^2", shape="(3,)",
                           doc="quadratic drag on the airspeed (the paper's 1.4 kg quad: [0.03, 0.03, 0.06])")

    def __post_init__(self):
        if not (isinstance(self.command_lag, (int, float)) and self.command_lag >= 0 and math.isfinite(self.command_lag)):
            raise ConfigError("command_lag", f"must be a number >= 0 s, got {self.command_lag!r}")
        if self.model == "rotors" and self.command_lag > 0:
            raise ConfigError("command_lag", "applies to model = 'ideal' (the rotor airframe's lag is tau_m)")
        if self.model == "rotors":
            rotors = self.rotors()  # checks the preset file
            for name in ("thrust_max", "torque_max"):
                if getattr(self, name) is not None:
                    raise ConfigError(name, "is set by the rotors with model = 'rotors' (4 f_max and the "
                                      "torques of the preset's geometry); leave it out")
            if self.tau_m is not None and not self.tau_m >= 0:
                raise ConfigError("tau_m", f"must be >= 0 s, got {self.tau_m}")
            defaults = {"mass": rotors.mass, "inertia": tuple(rotors.inertia.tolist())}
        else:
            if self.preset != "paper":
                raise ConfigError("preset", f"{self.preset!r} applies to model = 'rotors'; the ideal airframe "
                                  "takes mass, inertia, thrust_max and torque_max")
            if self.tau_m is not None:
                raise ConfigError("tau_m", "applies to model = 'rotors' (the ideal airframe has no rotors)")
            defaults = {"mass": PAPER_MASS, "inertia": PAPER_INERTIA}
            # A limit written as its default is the default: the resolved scenario.toml writes the
            # limits out (dump_scenario), and reading it back must give the same scenario and hash.
            if self.thrust_max is not None and self.thrust_max == THRUST_MAX:
                object.__setattr__(self, "thrust_max", None)
            if self.torque_max is not None and np.shape(self.torque_max) == (3,) and \
                    tuple(float(x) for x in self.torque_max) == tuple(float(x) for x in TORQUE_MAX):
                object.__setattr__(self, "torque_max", None)
        for name, value in defaults.items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, value)
        if not self.mass > 0:
            raise ConfigError("mass", f"must be > 0 kg, got {self.mass}")
        if self.thrust_max is not None and not self.thrust_max > 0:
            raise ConfigError("thrust_max", f"must be > 0 N, got {self.thrust_max}")
        for name, unit, strict in (("inertia", "kg m^2", True), ("torque_max", "N m", True),
                                   ("drag_lin", "N s/m", False), ("drag_quad", "N s^2/m^2", False)):
            if getattr(self, name) is None:
                continue
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (3,):
                raise ConfigError(name, f"expected 3 numbers, got shape {list(arr.shape)}")
            bad = ~(arr > 0) if strict else ~(arr >= 0)
            if bad.any():
                raise ConfigError(name, f"must be {'>' if strict else '>='} 0 {unit}, got {arr.tolist()}")

    def rotors(self) -> RotorAirframe:
        """The preset's rotors (``model = "rotors"``), with ``tau_m`` applied."""
        rotors = _preset(self.preset)
        if self.tau_m is not None:
            rotors = dataclasses.replace(rotors, tau_up=float(self.tau_m), tau_down=float(self.tau_m))
        return rotors

    def limits(self) -> tuple[float, tuple[float, float, float]]:
        """``(thrust_max [N], torque_max [N m] per axis)`` of this airframe."""
        if self.model == "rotors":
            r = self.rotors()
            return r.thrust_max, tuple(r.torque_max.tolist())
        thrust = THRUST_MAX if self.thrust_max is None else self.thrust_max
        torque = TORQUE_MAX if self.torque_max is None else self.torque_max
        return thrust, tuple(np.asarray(torque, float).tolist())


@functools.lru_cache(maxsize=32)
def _preset(preset: str) -> RotorAirframe:
    return load_airframe(preset, gravity=0.0, where="preset")  # T/W is checked by Scenario (it knows g)


@dataclass(frozen=True)
class Aerodynamics:
    """Rotor aerodynamics (quavmj.physics.aerodynamics; each needs ``airframe.model = "rotors"``),
    all off by default: rotor drag and induced inflow on the airspeed, ground effect above the
    plane ``z = ground_z`` [m] (the arena's floor), downwash between agents."""

    rotor_drag: bool = key(False, doc="rotor drag and induced inflow on the airspeed (model = rotors)",
                           needs=Needs("/airframe.model", ("rotors",)))
    ground_effect: bool = key(False, doc="Cheeseman-Bennett ground effect above ground_z (model = rotors)",
                              needs=Needs("/airframe.model", ("rotors",)))
    downwash: bool = key(False, doc="the upper quad's wake on the ones below it (model = rotors)",
                         needs=Needs("/airframe.model", ("rotors",)))
    ground_z: float = key(-20.0, unit="m", doc="height of the ground plane (the arena's floor)",
                          needs=Needs("ground_effect", (True,)))


