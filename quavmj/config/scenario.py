"""Scenarios: one TOML file fixes a run (with its seed), validated before anything runs.

The schema is the dataclass tree below (the ``[[disturbance]]`` tables in
:mod:`quavmj.config.disturbance_specs`); the TOML key path is the field path
(``physics.timestep``, ``controller.params.observer_p.gamma``). A table's class that would share
its name with the object it configures carries the suffix ``Spec`` (``ControllerSpec``,
``SinusoidsSpec``; ``LeaderSpec`` likewise). Every table and
key is optional: what is left out takes the paper scenario's value (controllers/README.md
§3 and §12). :func:`dump_scenario` writes the fully resolved tree, so
``quavmj run DIR/scenario.toml`` repeats a run bit for bit.

Built-in scenarios (``quavmj run NAME``): ``paper`` (the default), ``hover``.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import hashlib
import math
import tomllib
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path
from typing import Any, Literal

import numpy as np
import tomli_w

from quavmj.config import inert
from quavmj.config.controller_specs import ControllerSpec, PluginControllerSpec, plugin_controller
from quavmj.config.disturbance_specs import (
    ConstantWindSpec,
    DisturbanceSpec,
    DrydenWindSpec,
    PaperDisturbanceSpec,
    SinusoidsSpec,
    StrongDisturbanceSpec,
)  # fmt: skip
from quavmj.config.randomize_specs import Randomize, check_against
from quavmj.config.schema import Array, ConfigError, Needs, from_dict, key, replace_path, to_dict
from quavmj.config.sensing_specs import Network, Sensors, check_rates
from quavmj.controllers.constraints import PAPER_HALF_WIDTH, Bound, ConstraintGroup
from quavmj.controllers.graph import LeaderGraph
from quavmj.physics.airframes import RotorAirframe, load_airframe
from quavmj.physics.leader import Circle, Hover, LeaderSpec, Line, PaperLeader, Parametric
from quavmj.physics.scene import PAPER_INERTIA, PAPER_MASS, THRUST_MAX, TORQUE_MAX

__all__ = [
    "Scenario",
    "load_scenario",
    "parse_scenario",
    "dump_scenario",
    "scenario_hash",
    "BUILTINS",
]

PAPER_OFFSETS = ((1.0, -1.0, 0.0), (-1.0, 1.0, 0.0), (2.0, -2.0, 0.0), (-2.0, 2.0, 0.0))
#: The paper's desired yaw ψ_d [rad] (controllers/README.md §3), the formation controller's default.
PAPER_YAW_D = 0.5


def _agent_array(value: Any, n: int, tail: tuple[int, ...], name: str, broadcast: bool = True) -> np.ndarray:
    """Broadcast a scenario value to ``(N, *tail)`` (only checked when not ``broadcast``); the error
    names the field and the shape."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as err:  # ragged or non-numeric: the user's value, not a bug
        raise ConfigError(name, f"expected numbers of shape {list((n, *tail))}: {str(err).splitlines()[0]}") from None
    want = (n, *tail)
    if not broadcast:
        if arr.shape != want:
            raise ConfigError(name, f"expected one value per agent, shape {list(want)}, got {list(arr.shape)}")
        return np.array(arr)
    if arr.shape == tail:
        arr = np.broadcast_to(arr, want)
    if arr.shape != want:
        raise ConfigError(name, f"expected shape {list(want)} (or {list(tail)} for all agents), got {list(arr.shape)}")
    return np.array(arr)


# --------------------------------------------------------------------------------------------
# Plant side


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
    torques act through one first-order lag of that time constant (quavmj.simulation.lag_stage), an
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
                                   ("drag_lin", "N s/m", False), ("drag_quad", "N s^2/m^2", False)):  # fmt: skip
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


@dataclass(frozen=True)
class Agents:
    """N agents: formation offsets chi_i and initial states (default p_i(0) = chi_i, at rest)."""

    n: int = key(4, doc="number of agents N")
    offsets: Array = key(PAPER_OFFSETS, unit="m", shape="(N,3)", doc="formation offsets chi_i: agent i's reference "
                         "is the leader's position + chi_i")
    init_pos: Array | None = key(None, unit="m", shape="(N,3) or (3,)", shown="the offsets (at t = 0 the leader "
                                 "is at [0, 0.5, 0] in the paper)", doc="initial positions")
    init_vel: Array | None = key(None, unit="m/s", shape="(N,3) or (3,)", shown="at rest", doc="initial velocities")
    init_euler: Array | None = key(None, unit="rad", shape="(N,3) or (3,)", shown="level, yaw 0",
                                   doc="initial ZYX Euler angles (roll, pitch, yaw)")
    init_omega: Array | None = key(None, unit="rad/s", shape="(N,3) or (3,)", shown="at rest",
                                   doc="initial body rates")
    mass: Array | None = key(None, unit="kg", shape="(N,) or ()", shown="airframe.mass", doc="per-agent masses")
    inertia: Array | None = key(None, unit="kg m^2", shape="(N,3) or (3,)", shown="airframe.inertia",
                                doc="per-agent inertia diagonals")
    yaw_d: Array | None = key(None, unit="rad", shape="(N,) or ()", shown="0.5 (the paper's psi_d)",
                              doc="desired yaw of each agent, given to a plug-in controller (Formation.yaw_d); "
                                  "the built-in controllers take controller.psi_d")

    def __post_init__(self):
        if self.n < 1:
            raise ConfigError("n", f"must be >= 1, got {self.n}")
        # no broadcasting here: one offset for all would put every agent in one place
        _agent_array(self.offsets, self.n, (3,), "offsets", broadcast=False)
        for name in ("init_pos", "init_vel", "init_euler", "init_omega", "inertia"):
            if getattr(self, name) is not None:
                _agent_array(getattr(self, name), self.n, (3,), name)
        if self.mass is not None:
            mass = _agent_array(self.mass, self.n, (), "mass")
            if not (mass > 0).all():
                i = int(np.argmax(~(mass > 0)))
                raise ConfigError(f"mass[{i}]", f"must be > 0 kg, got {mass[i]}")
        if self.yaw_d is not None:
            yaw = _agent_array(self.yaw_d, self.n, (), "yaw_d")
            if (yaw == PAPER_YAW_D).all():  # written out at its default (dump_scenario): the default
                object.__setattr__(self, "yaw_d", None)
        if self.inertia is not None:
            inertia = _agent_array(self.inertia, self.n, (3,), "inertia")
            if not (inertia > 0).all():
                i = int(np.argwhere(~(inertia > 0))[0][0])
                raise ConfigError(f"inertia[{i}]", f"must be > 0 kg m^2, got {inertia[i].tolist()}")


# --------------------------------------------------------------------------------------------
# Graph, constraints, controller


@dataclass(frozen=True)
class Graph:
    """Communication graph: ``adjacency[i][j] > 0`` means agent i receives agent j's state,
    ``pinning[i] > 0`` that i receives the leader. ``kind = "paper"`` is controllers/README.md §4;
    ``"chain"`` is L -> 0 -> 1 -> ... ; ``"tree"`` a directed binary tree rooted at agent 0
    (depth log2 N, for large formations); ``"custom"`` takes the two arrays."""

    kind: Literal["paper", "chain", "tree", "custom"] = key(
        "paper", doc="paper (4 agents), chain (L -> 0 -> 1 ...), tree (binary, rooted at agent 0) or custom")
    adjacency: Array | None = key(None, shape="(N,N)", shown="from kind",
                                  doc="a_ij > 0: agent i receives agent j's state (kind = custom)",
                                  needs=Needs("kind", ("custom",)))
    pinning: Array | None = key(None, shape="(N,)", shown="from kind", doc="b_i > 0: agent i receives the leader's "
                                "state (kind = custom)", needs=Needs("kind", ("custom",)))
    allow_cycles: bool = key(False, doc="accept a graph with cycles (they make the formation oscillate)")


@dataclass(frozen=True)
class Constraints:
    """State constraints (controllers/README.md §3). ``position`` bounds are *relative to each agent's
    reference* y_i^d = y0 + chi_i (so a box centred on it is symmetric); the others are absolute."""

    position: ConstraintGroup = key(ConstraintGroup(
        upper=Bound(const=PAPER_HALF_WIDTH), lower=Bound(const=tuple(-v for v in PAPER_HALF_WIDTH))
    ), unit="m", doc="position bounds, relative to each agent's reference")
    velocity: ConstraintGroup = key(ConstraintGroup(
        upper=Bound(const=4.0, sin_amp=1.0, sin_freq=0.4), lower=Bound(const=-4.0, sin_amp=-1.0, sin_freq=0.4)
    ), unit="m/s", doc="velocity bounds")
    attitude: ConstraintGroup = key(ConstraintGroup(
        upper=Bound(const=(math.pi / 6, math.pi / 6, math.pi)),
        lower=Bound(const=(-math.pi / 6, -math.pi / 6, -math.pi)),
    ), unit="rad", doc="ZYX Euler angle bounds")
    rate: ConstraintGroup = key(ConstraintGroup(
        upper=Bound(const=4.0, exp_amp=10.0, exp_rate=1.0), lower=Bound(const=-4.0, exp_amp=-10.0, exp_rate=1.0)
    ), unit="rad/s", doc="body rate bounds")


@dataclass(frozen=True)
class Output:
    """What is logged and written. ``log_every`` decimates the npz log (1 = every physics step);
    the summary's metrics and every transmission are taken at every step whatever it is
    (quavmj.simulation.measure_stage). ``record_every`` decimates the rerun recording's continuous
    signals further, in logged rows (trigger instants are always kept)."""

    log_every: int = key(10, doc="log every k-th physics step into timeseries.npz (metrics and transmissions: every step)")
    record: bool = key(False, doc="also write recording.rrd (rerun), as --record")
    record_every: int = key(2, doc="the recording keeps every k-th logged row of its continuous signals (trigger instants are kept)",
                            needs=Needs("record", (True,), warn=True))
    settle_s: float = key(10.0, unit="s", doc="tracking metrics are taken after it (a shorter run: its second half)")
    mcap: bool = key(False, doc="also write run.mcap (ROS 2 messages for Foxglove, PlotJuggler, rosbag tools), as --mcap")
    mcap_profile: str = key("crazyswarm2", doc="the MCAP topic names: crazyswarm2 (/cf1 ...) or px4 (/px4_1 ...)")

    def __post_init__(self):
        for name in ("log_every", "record_every"):
            if getattr(self, name) < 1:
                raise ConfigError(name, f"must be >= 1, got {getattr(self, name)}")
        if self.settle_s < 0:
            raise ConfigError("settle_s", f"must be >= 0 s, got {self.settle_s}")
        if self.mcap_profile not in ("crazyswarm2", "px4"):  # quavmj.outputs.mcap.topics.PROFILES
            raise ConfigError("mcap_profile", f"unknown topic profile {self.mcap_profile!r} (known: crazyswarm2, px4)")


@dataclass(frozen=True)
class Safety:
    """Divergence envelope: leaving it stops the run (status "diverged")."""

    max_distance: float = key(100.0, unit="m", doc="distance from the agent's reference that stops the run")
    max_speed: float = key(100.0, unit="m/s", doc="speed that stops the run")
    max_tilt: float = key(1.5, unit="rad", doc="|roll| or |pitch| that stops the run (ZYX is singular at pi/2)")
    max_rate: float = key(200.0, unit="rad/s", doc="body rate that stops the run")
    strict: bool = key(False, doc="a constraint violation is fatal (exit 4), as --strict")

    def __post_init__(self):
        for name, unit in (("max_distance", "m"), ("max_speed", "m/s"), ("max_tilt", "rad"), ("max_rate", "rad/s")):
            if not getattr(self, name) > 0:  # an envelope of zero stops every run at t = 0
                raise ConfigError(name, f"must be > 0 {unit}, got {getattr(self, name)}")


@dataclass(frozen=True)
class Scenario:
    """A whole run. Every field has the paper scenario's value by default."""

    name: str = key("paper", doc="the run's name (in its summary and the progress bar)")
    seed: int = key(0, doc="seed of every random draw of the run (wind turbulence)")
    duration: float = key(40.0, unit="s", doc="simulated time (a multiple of physics.timestep)")
    physics: Physics = field(default_factory=Physics)
    airframe: Airframe = field(default_factory=Airframe)
    aerodynamics: Aerodynamics = field(default_factory=Aerodynamics)
    agents: Agents = field(default_factory=Agents)
    leader: LeaderSpec = field(default_factory=PaperLeader)
    graph: Graph = field(default_factory=Graph)
    constraints: Constraints = field(default_factory=Constraints)
    disturbance: tuple[DisturbanceSpec, ...] = key((PaperDisturbanceSpec(),), doc="the disturbance terms, summed; "
                                                   "[] for none ([[disturbance]] tables in a file)")
    controller: ControllerSpec | PluginControllerSpec = field(default_factory=ControllerSpec)
    output: Output = field(default_factory=Output)
    safety: Safety = field(default_factory=Safety)
    sensors: Sensors = field(default_factory=Sensors)  # quavmj.config.sensing_specs (off: the exact state)
    network: Network = field(default_factory=Network)  # quavmj.config.sensing_specs (off: ideal links)
    randomize: Randomize = field(default_factory=Randomize)  # quavmj.config.randomize_specs (the environments' only)

    def __post_init__(self):
        if not self.duration > 0:
            raise ConfigError("duration", f"must be > 0 s, got {self.duration}")
        if self.seed < 0:  # numpy's generators take seeds >= 0; its own message names no key
            raise ConfigError("seed", f"must be an integer >= 0, got {self.seed}")
        a = self.aerodynamics
        if self.airframe.model != "rotors":
            for name in ("rotor_drag", "ground_effect", "downwash"):
                if getattr(a, name):
                    raise ConfigError(f"aerodynamics.{name}", "needs airframe.model = 'rotors' (it acts on the rotors)")
        if self.airframe.model == "rotors":  # every agent must be able to hover
            f_max = self.airframe.rotors().f_max
            mass = np.broadcast_to(np.asarray(self.airframe.mass if self.agents.mass is None else self.agents.mass,
                                              float), (self.n,))
            i = int(np.argmax(mass))
            weight = mass[i] * self.physics.gravity
            if not 4.0 * f_max > weight:
                raise ConfigError("airframe.preset", f"agent {i}: 4 x f_max = {4 * f_max:.4g} N cannot lift "
                                  f"{mass[i]:.4g} kg (weight {weight:.4g} N): thrust-to-weight < 1")
        steps = self.duration / self.physics.timestep
        if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
            raise ConfigError(
                "duration", f"{self.duration} s is not a multiple of physics.timestep = {self.physics.timestep} s"
            )
        check_rates(self.sensors, self.network, self.physics.timestep)
        if self.randomize != Randomize():
            af = self.airframe
            check_against(self.randomize.ranges(), af.model, any(v > 0 for v in (*af.drag_lin, *af.drag_quad)))

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.physics.timestep))

    @property
    def n(self) -> int:
        return self.agents.n

    @property
    def actuation(self) -> str:
        """``physics.actuation`` resolved: ``"auto"`` is the MJCF actuators up to
        ``auto_wrench_above`` agents of the ideal airframe, the wrench path otherwise."""
        if self.physics.actuation != "auto":
            return self.physics.actuation
        wrench = self.n > self.physics.auto_wrench_above or self.airframe.model == "rotors"
        return "wrench" if wrench else "actuators"


BUILTINS = ("paper", "hover")


def _builtin(name: str) -> dict:
    if name == "paper":
        return {}
    if name == "hover":
        return {
            "name": "hover",
            "duration": 5.0,
            "leader": {"kind": "hover", "position": [0.0, 0.0, 1.0]},
            "agents": {"init_pos": [[1.0, -1.0, 1.0], [-1.0, 1.0, 1.0], [2.0, -2.0, 1.0], [-2.0, 2.0, 1.0]]},
        }
    raise ConfigError("scenario", _unknown_source(name))


def _unknown_source(name: str) -> str:
    """What to say about a scenario argument that is neither a file nor a built-in."""
    close = difflib.get_close_matches(name, BUILTINS, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f"no such file or built-in: {name!r} (built-ins: {', '.join(BUILTINS)}{hint})"


def parse_scenario(data: dict, overrides: dict[str, Any] | None = None) -> Scenario:
    """Validate a TOML table (plus ``--set`` style overrides ``{"a.b": value}``) into a Scenario."""
    data = copy.deepcopy(data)
    for path, value in (overrides or {}).items():
        replace_path(data, path, value)
    if "disturbance" in data and isinstance(data["disturbance"], list):
        data["disturbance"] = list(data["disturbance"])
    table = data.get("controller")
    if isinstance(table, dict) and table.get("kind", "formation") != "formation":
        plugin = plugin_controller(table)
        scenario = dataclasses.replace(from_dict(Scenario, {k: v for k, v in data.items() if k != "controller"}),
                                       controller=plugin)
    else:
        scenario = from_dict(Scenario, data)
    inert.check(scenario)  # a key the run would ignore: an error naming both keys (or a warning)
    return scenario


def scenario_table(scenario: Scenario) -> dict:
    """The resolved scenario as a TOML-ready table (a plugin controller's parameters flat in it)."""
    out = to_dict(scenario)
    if isinstance(scenario.controller, PluginControllerSpec):
        out["controller"] = {"kind": scenario.controller.kind, **to_dict(scenario.controller.params)}
    return out


def read_toml(path: str | Path) -> dict:
    """Read a TOML file; a syntax error names the file, line and column."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError("scenario", f"no such file: {path}") from None
    except IsADirectoryError:
        hint = f" (its scenario is {path / 'scenario.toml'})" if (path / "scenario.toml").is_file() else ""
        raise ConfigError("scenario", f"{path}: is a directory, not a TOML file{hint}") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError("scenario", f"{path}: malformed TOML: {err}") from None
    except UnicodeDecodeError as err:
        raise ConfigError("scenario", f"{path}: not UTF-8 text (TOML files are): {err}") from None
    except OSError as err:  # unreadable (permissions, I/O): one line naming the file
        raise ConfigError("scenario", f"{path}: cannot read ({err.strerror or err})") from None


def load_scenario(source: str | Path | dict | Scenario = "paper", overrides: dict[str, Any] | None = None) -> Scenario:
    """A Scenario from a built-in name, a TOML path, a table or a Scenario (then overrides apply)."""
    if isinstance(source, Scenario):
        if not overrides:
            return source
        source = scenario_table(source)
    if isinstance(source, dict):
        return parse_scenario(source, overrides)
    text = str(source)
    if text in BUILTINS and not Path(text).exists():
        return parse_scenario(_builtin(text), overrides)
    path = Path(text)
    if not path.exists() and not path.suffix and len(path.parts) == 1:  # a name, not a path: a mistyped built-in?
        raise ConfigError("scenario", _unknown_source(text))
    return parse_scenario(read_toml(text), overrides)


def dump_scenario(scenario: Scenario) -> str:
    """The fully resolved scenario as TOML text (every default filled in)."""
    header = (
        "# quavmj scenario, fully resolved: `quavmj run` on this file repeats the run exactly.\n"
        "# Schema: quavmj/config/scenario.py (TOML key path = dataclass field path).\n"
    )
    table = scenario_table(scenario)
    if scenario.airframe.model == "ideal":  # the limits the run clipped to, also where left at their defaults
        thrust, torque = scenario.airframe.limits()
        limits = {"thrust_max": float(thrust), "torque_max": [float(x) for x in torque]}
        order = [f.name for f in dataclasses.fields(Airframe)]  # the file lists them in field order
        merged = {**table["airframe"], **limits}
        table["airframe"] = {k: merged[k] for k in order if k in merged}
    if isinstance(scenario.controller, PluginControllerSpec) and scenario.agents.yaw_d is None:
        table["agents"] = {**table["agents"], "yaw_d": PAPER_YAW_D}  # what Formation.yaw_d was
    return header + tomli_w.dumps(table)


def yaw_d(sc: Scenario) -> np.ndarray:
    """Each agent's desired yaw ψ_d [rad] ``(N,)``: ``agents.yaw_d``, or the paper's 0.5 rad."""
    value = PAPER_YAW_D if sc.agents.yaw_d is None else sc.agents.yaw_d
    return np.broadcast_to(np.asarray(value, float), (sc.n,)).copy()


def scenario_hash(scenario: Scenario) -> str:
    """A short stable key of the resolved scenario (sweeps use it to skip finished runs)."""
    return hashlib.sha256(tomli_w.dumps(scenario_table(scenario)).encode()).hexdigest()[:16]


def paper_file() -> Path:
    """The shipped ``experiments/paper.toml``."""
    return Path(str(files("quavmj.experiments") / "paper.toml"))


__all__ += [
    "Aerodynamics",
    "Agents",
    "Airframe",
    "Circle",
    "ConstantWindSpec",
    "Constraints",
    "ControllerSpec",
    "DrydenWindSpec",
    "Graph",
    "Hover",
    "LeaderGraph",
    "Line",
    "Output",
    "PaperDisturbanceSpec",
    "PaperLeader",
    "Parametric",
    "Physics",
    "Safety",
    "SinusoidsSpec",
    "StrongDisturbanceSpec",
    "paper_file",
    "read_toml",
]
