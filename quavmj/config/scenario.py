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

from quavmj.controllers.constraints import PAPER_HALF_WIDTH, Bound, ConstraintGroup
from quavmj.controllers.graph import LeaderGraph
from quavmj.physics.airframes import RotorAirframe, load_airframe
from quavmj.physics.scene import PAPER_INERTIA, PAPER_MASS, THRUST_MAX, TORQUE_MAX
from quavmj.config.disturbance_specs import (
    ConstantWindSpec, DisturbanceSpec, DrydenWindSpec, PaperDisturbanceSpec, SinusoidsSpec, StrongDisturbanceSpec,
)  # fmt: skip
from quavmj.config.controller_specs import ControllerSpec, PluginControllerSpec, plugin_controller
from quavmj.config.schema import Array, ConfigError, from_dict, replace_path, to_dict
from quavmj.physics.leader import Circle, Hover, LeaderSpec, Line, PaperLeader, Parametric

__all__ = [
    "Scenario",
    "load_scenario",
    "parse_scenario",
    "dump_scenario",
    "scenario_hash",
    "BUILTINS",
]

PAPER_OFFSETS = ((1.0, -1.0, 0.0), (-1.0, 1.0, 0.0), (2.0, -2.0, 0.0), (-2.0, 2.0, 0.0))


def _agent_array(value: Any, n: int, tail: tuple[int, ...], name: str) -> np.ndarray:
    """Broadcast a scenario value to ``(N, *tail)``; the error names the field and the shape."""
    arr = np.asarray(value, dtype=float)
    want = (n, *tail)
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
    ``auto_wrench_above`` agents (the paper's four) and the wrench path above: site transmission
    makes ``mj_step`` O(N^2), and the wrench path (quavmj.physics.wrench_callback) gives the same trajectory to
    rounding while costing less at every size measured (closed loop, µs per step: N = 4 23.7 vs
    15.7, N = 8 46.5 vs 24.2, N = 16 106 vs 42).
    ``visual_geoms``: the stepped model has no visual geoms unless asked for (they are massless
    and contact-free, so no trajectory changes; the recording draws the quads from the MJCF)."""

    integrator: Literal["RK4", "Euler", "implicit", "implicitfast"] = "RK4"
    timestep: float = 0.001
    gravity: float = 9.8
    fluid: bool = False
    actuation: Literal["auto", "actuators", "wrench"] = "auto"
    auto_wrench_above: int = 4
    visual_geoms: bool = False  # keep the quads' visual geoms in the stepped model (for rendering)
    collisions: Literal["auto", "on", "off"] = "auto"  # quad-quad contacts; auto: on for airframe.model = "rotors"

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

    ``drag_lin`` [N s/m] and ``drag_quad`` [N s^2/m^2] act on the airspeed ``v - wind``
    (zero in the paper, which has no drag; a wind term needs them > 0 to act).
    """

    model: Literal["ideal", "rotors"] = "ideal"
    preset: str = "paper"
    mass: float | None = None
    inertia: Array | None = None
    thrust_max: float | None = None
    torque_max: Array | None = None
    tau_m: float | None = None  # s, both rotor time constants (model = "rotors"); None: the preset's
    drag_lin: Array = (0.0, 0.0, 0.0)
    drag_quad: Array = (0.0, 0.0, 0.0)

    def __post_init__(self):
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

    rotor_drag: bool = False
    ground_effect: bool = False
    downwash: bool = False
    ground_z: float = -20.0


@dataclass(frozen=True)
class Agents:
    """N agents: formation offsets chi_i and initial states (default p_i(0) = chi_i, at rest)."""

    n: int = 4
    offsets: Array = PAPER_OFFSETS
    init_pos: Array | None = None
    init_vel: Array | None = None
    init_euler: Array | None = None
    init_omega: Array | None = None
    mass: Array | None = None
    inertia: Array | None = None

    def __post_init__(self):
        if self.n < 1:
            raise ConfigError("n", f"must be >= 1, got {self.n}")
        _agent_array(self.offsets, self.n, (3,), "offsets")
        for name in ("init_pos", "init_vel", "init_euler", "init_omega", "inertia"):
            if getattr(self, name) is not None:
                _agent_array(getattr(self, name), self.n, (3,), name)
        if self.mass is not None:
            mass = _agent_array(self.mass, self.n, (), "mass")
            if not (mass > 0).all():
                i = int(np.argmax(~(mass > 0)))
                raise ConfigError(f"mass[{i}]", f"must be > 0 kg, got {mass[i]}")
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

    kind: Literal["paper", "chain", "tree", "custom"] = "paper"
    adjacency: Array | None = None
    pinning: Array | None = None
    allow_cycles: bool = False


@dataclass(frozen=True)
class Constraints:
    """State constraints (controllers/README.md §3). ``position`` bounds are *relative to each agent's
    reference* y_i^d = y0 + chi_i (so a box centred on it is symmetric); the others are absolute."""

    position: ConstraintGroup = ConstraintGroup(
        upper=Bound(const=PAPER_HALF_WIDTH), lower=Bound(const=tuple(-v for v in PAPER_HALF_WIDTH))
    )
    velocity: ConstraintGroup = ConstraintGroup(
        upper=Bound(const=4.0, sin_amp=1.0, sin_freq=0.4), lower=Bound(const=-4.0, sin_amp=-1.0, sin_freq=0.4)
    )
    attitude: ConstraintGroup = ConstraintGroup(
        upper=Bound(const=(math.pi / 6, math.pi / 6, math.pi)),
        lower=Bound(const=(-math.pi / 6, -math.pi / 6, -math.pi)),
    )
    rate: ConstraintGroup = ConstraintGroup(
        upper=Bound(const=4.0, exp_amp=10.0, exp_rate=1.0), lower=Bound(const=-4.0, exp_amp=-10.0, exp_rate=1.0)
    )


@dataclass(frozen=True)
class Output:
    """What is logged and written. ``log_every`` decimates the npz log (1 = every physics step);
    ``record_every`` decimates the rerun recording (trigger instants are always kept)."""

    log_every: int = 1
    record: bool = False
    record_every: int = 20
    settle_s: float = 10.0

    def __post_init__(self):
        for name in ("log_every", "record_every"):
            if getattr(self, name) < 1:
                raise ConfigError(name, f"must be >= 1, got {getattr(self, name)}")
        if self.settle_s < 0:
            raise ConfigError("settle_s", f"must be >= 0 s, got {self.settle_s}")


@dataclass(frozen=True)
class Safety:
    """Divergence envelope: leaving it stops the run (status "diverged")."""

    max_distance: float = 100.0  # m from the agent's reference
    max_speed: float = 100.0  # m/s
    max_tilt: float = 1.5  # rad (|roll|, |pitch|); ZYX angles are singular at pi/2
    max_rate: float = 200.0  # rad/s
    strict: bool = False  # a constraint violation is fatal

    def __post_init__(self):
        for name, unit in (("max_distance", "m"), ("max_speed", "m/s"), ("max_tilt", "rad"), ("max_rate", "rad/s")):
            if not getattr(self, name) > 0:  # an envelope of zero stops every run at t = 0
                raise ConfigError(name, f"must be > 0 {unit}, got {getattr(self, name)}")


@dataclass(frozen=True)
class Scenario:
    """A whole run. Every field has the paper scenario's value by default."""

    name: str = "paper"
    seed: int = 0
    duration: float = 40.0
    physics: Physics = field(default_factory=Physics)
    airframe: Airframe = field(default_factory=Airframe)
    aerodynamics: Aerodynamics = field(default_factory=Aerodynamics)
    agents: Agents = field(default_factory=Agents)
    leader: LeaderSpec = field(default_factory=PaperLeader)
    graph: Graph = field(default_factory=Graph)
    constraints: Constraints = field(default_factory=Constraints)
    disturbance: tuple[DisturbanceSpec, ...] = (PaperDisturbanceSpec(),)
    controller: ControllerSpec | PluginControllerSpec = field(default_factory=ControllerSpec)
    output: Output = field(default_factory=Output)
    safety: Safety = field(default_factory=Safety)

    def __post_init__(self):
        if not self.duration > 0:
            raise ConfigError("duration", f"must be > 0 s, got {self.duration}")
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

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.physics.timestep))

    @property
    def n(self) -> int:
        return self.agents.n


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
        return dataclasses.replace(from_dict(Scenario, {k: v for k, v in data.items() if k != "controller"}),
                                   controller=plugin)
    return from_dict(Scenario, data)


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
    return header + tomli_w.dumps(scenario_table(scenario))


def scenario_hash(scenario: Scenario) -> str:
    """A short stable key of the resolved scenario (sweeps use it to skip finished runs)."""
    return hashlib.sha256(tomli_w.dumps(scenario_table(scenario)).encode()).hexdigest()[:16]


def paper_file() -> Path:
    """The shipped ``experiments/paper.toml``."""
    return Path(str(files("quavmj.experiments") / "paper.toml"))


__all__ += ["read_toml", "paper_file", "Physics", "Airframe", "Aerodynamics", "Agents", "Graph", "Constraints", "ControllerSpec",
            "Output", "Safety", "PaperDisturbanceSpec", "SinusoidsSpec", "StrongDisturbanceSpec", "ConstantWindSpec",
            "DrydenWindSpec", "Circle", "Hover", "Line", "PaperLeader", "Parametric", "LeaderGraph"]
