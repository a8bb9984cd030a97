"""Scenarios: one TOML file fixes a run (with its seed), validated before anything runs.

The schema is the dataclass tree below (the ``[[disturbance]]`` tables in
:mod:`quavmj.config.tables.disturbance`); the TOML key path is the field path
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
import hashlib
import tomllib
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from quavmj.config import inert
from quavmj.config.schema import ConfigError, from_dict, key, replace_path, to_dict
from quavmj.config.tables.controller import ControllerSpec, PluginControllerSpec, plugin_controller
from quavmj.config.tables.disturbance import (
    ConstantWindSpec,
    DisturbanceSpec,
    DrydenWindSpec,
    PaperDisturbanceSpec,
    SinusoidsSpec,
    StrongDisturbanceSpec,
)
from quavmj.config.tables.formation import PAPER_OFFSETS, PAPER_YAW_D, Agents, Constraints, Graph
from quavmj.config.tables.output import Output, Safety
from quavmj.config.tables.plant import Aerodynamics, Airframe, Physics
from quavmj.config.tables.randomize import Randomize, check_against
from quavmj.config.tables.sensing import Network, Sensors, check_rates
from quavmj.controllers.graph import LeaderGraph
from quavmj.physics.leader import Circle, Hover, LeaderSpec, Line, PaperLeader, Parametric

__all__ = [
    "Scenario",
    "load_scenario",
    "parse_scenario",
    "dump_scenario",
    "scenario_hash",
    "BUILTINS",
]


# --------------------------------------------------------------------------------------------
# Plant side


# --------------------------------------------------------------------------------------------
# Graph, constraints, controller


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
    sensors: Sensors = field(default_factory=Sensors)  # quavmj.config.tables.sensing (off: the exact state)
    network: Network = field(default_factory=Network)  # quavmj.config.tables.sensing (off: ideal links)
    randomize: Randomize = field(default_factory=Randomize)  # quavmj.config.tables.randomize (the environments' only)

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
        """Physics steps of the run, ``round(duration / timestep)``."""
        return int(round(self.duration / self.physics.timestep))

    @property
    def n(self) -> int:
        """Number of agents N (``agents.n``)."""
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


def builtin_table(name: str) -> dict:
    """The table of a built-in scenario (``paper``: every default; ``hover``), before validation."""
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
        return parse_scenario(builtin_table(text), overrides)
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
    "PAPER_OFFSETS",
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
