"""From a Scenario to the objects of a run: disturbances, graph, constraints, controller.

This is the composition layer: the one place (with the runner and the CLI)
that knows both the testbed's physics objects and the controllers. Each
builder turns one scenario section into the object its owner defines, so the
validation messages of those owners surface with the section's key path.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from quavmj.config.scenario import (
    PAPER_OFFSETS,
    ConstantWindSpec,
    DrydenWindSpec,
    PaperDisturbanceSpec,
    PluginControllerSpec,
    Scenario,
    SinusoidsSpec,
    StrongDisturbanceSpec,
    yaw_d,
)
from quavmj.config.schema import ConfigError
from quavmj.controllers.constraints import Bound, ConstraintGroup, StateConstraints
from quavmj.controllers.formation import FormationController
from quavmj.controllers.graph import LeaderGraph
from quavmj.controllers.interface import Controller, Formation
from quavmj.controllers.params import ControllerGains, FormationParams
from quavmj.physics import disturbances as D
from quavmj.physics import wind as W

__all__ = ["build_disturbance", "build_graph", "build_constraints", "build_controller", "agent_masses"]


def agent_masses(sc: Scenario) -> np.ndarray:
    """Each agent's mass [kg] ``(N,)``: ``agents.mass`` where given (broadcast), else the airframe's."""
    n = sc.n
    if sc.agents.mass is not None:
        return np.broadcast_to(np.asarray(sc.agents.mass, float), (n,)).copy()
    return np.full(n, sc.airframe.mass)


def _drag(sc: Scenario) -> W.DragModel | None:
    c1 = np.broadcast_to(np.asarray(sc.airframe.drag_lin, float), (sc.n, 3))
    c2 = np.broadcast_to(np.asarray(sc.airframe.drag_quad, float), (sc.n, 3))
    if not (c1.any() or c2.any()):
        return None
    return W.DragModel(c1.copy(), c2.copy(), agent_masses(sc))


def sinusoids_hint() -> str:
    """A disturbance table for any N that flies what ``kind = "paper"`` stands for: the paper's
    amplitudes and frequencies averaged over its four agents, per axis (a ``sinusoids`` table's
    amplitudes default to zero, which would fly no disturbance at all)."""
    base = D.PaperSinusoids.paper()
    avg = {k: [round(float(x), 3) for x in np.mean(np.asarray(getattr(base, k), float), axis=0)]
           for k in ("a1", "w1", "a2", "w2")}
    table = ", ".join(f"{k} = {v}" for k, v in avg.items())
    return (f"use {{kind = \"sinusoids\", {table}}} (the paper's table averaged per axis, the same "
            "for every agent; a sinusoids table without amplitudes flies no disturbance)")


def _one_disturbance(spec, sc: Scenario, drag: W.DragModel | None, path: str) -> D.Disturbance:
    n = sc.n
    try:
        if isinstance(spec, PaperDisturbanceSpec):
            if n != len(PAPER_OFFSETS):
                raise ConfigError(path, f"the paper's table has 4 agents, the scenario has {n}: {sinusoids_hint()}")
            base = D.PaperSinusoids.paper()
            return D.PaperSinusoids(base.a1 * spec.scale, base.w1, base.a2 * spec.scale, base.w2)
        if isinstance(spec, SinusoidsSpec):
            return D.Sinusoids(spec.a1, spec.w1, spec.a2, spec.w2, n=n, ph1=spec.ph1, ph2=spec.ph2)
        if isinstance(spec, StrongDisturbanceSpec):
            return D.StrongDisturbance(n, amplitude=spec.scale, position=spec.d1, attitude=spec.d2)
        if isinstance(spec, (ConstantWindSpec, DrydenWindSpec)):
            if drag is None:
                raise ConfigError(path, "wind acts through drag, but airframe.drag_lin and airframe.drag_quad are "
                                  f"zero: set e.g. airframe.drag_lin = {list(W.C1_DEFAULT)} and airframe.drag_quad "
                                  f"= {list(W.C2_DEFAULT)} (a 1.4 kg, 450 mm quad: quavmj.physics.wind.DragModel)")
            if isinstance(spec, ConstantWindSpec):
                return W.ConstantWind(spec.velocity, drag=drag, n=n)
            return W.DrydenWind(spec.mean, spec.sigma, spec.length_scale, spec.airspeed, seed=sc.seed, drag=drag, n=n)
    except ConfigError:
        raise
    except ValueError as err:
        raise ConfigError(path, str(err)) from None
    raise TypeError(f"{path}: unhandled disturbance {spec!r}")


def build_disturbance(sc: Scenario) -> D.Disturbance:
    """The sum of the scenario's disturbance terms (``NoDisturbance`` when the list is empty)."""
    drag = _drag(sc)
    terms = [_one_disturbance(s, sc, drag, f"disturbance[{i}]") for i, s in enumerate(sc.disturbance)]
    if not terms:
        return D.NoDisturbance(sc.n)
    return terms[0] if len(terms) == 1 else D.DisturbanceSum(*terms)


def build_graph(sc: Scenario) -> LeaderGraph:
    """The leader graph of ``[graph]`` (paper, chain, tree or custom); ConfigError naming the field when it
    does not fit ``n`` or is invalid."""
    g, n = sc.graph, sc.n
    try:
        if g.kind == "paper":
            if n != 4:
                raise ConfigError("graph.kind", f"the paper graph has 4 agents, the scenario has {n}: use \"tree\" (binary, "
                                  "rooted at agent 0), \"chain\" or \"custom\"")
            return LeaderGraph.paper()
        if g.kind == "chain":
            return LeaderGraph.chain(n)
        if g.kind == "tree":
            return LeaderGraph.tree(n)
        if g.adjacency is None or g.pinning is None:
            raise ConfigError("graph", "kind = \"custom\" needs adjacency and pinning")
        a, b = np.asarray(g.adjacency, float), np.asarray(g.pinning, float)
        if a.shape != (n, n):
            raise ConfigError("graph.adjacency", f"expected shape [{n}, {n}], got {list(a.shape)}")
        if b.shape != (n,):
            raise ConfigError("graph.pinning", f"expected shape [{n}], got {list(b.shape)}")
        return LeaderGraph(a.tolist(), b.tolist(), allow_cycles=g.allow_cycles)
    except ConfigError:
        raise
    except ValueError as err:
        raise ConfigError.within("graph", str(err)) from None


def _shift(bound: Bound, offsets: np.ndarray) -> Bound:
    const = np.asarray(bound.const, float) + offsets
    return dataclasses.replace(bound, const=const.tolist())


def build_constraints(sc: Scenario) -> StateConstraints:
    """The controller's StateConstraints; scenario position bounds are relative to y_i^d, the
    controller's p1 bounds relative to the leader, so the offsets are added here."""
    c = sc.constraints
    offsets = np.asarray(sc.agents.offsets, float)
    p1 = ConstraintGroup(upper=_shift(c.position.upper, offsets), lower=_shift(c.position.lower, offsets))
    try:
        cons = StateConstraints(p1=p1, p2=c.velocity, att1=c.attitude, att2=c.rate)
        cons.pack(sc.n, "constraints")
    except ValueError as err:  # the controller names its groups p1 ... att2; the scenario's keys
        message = str(err)
        for group, key in _GROUP_KEYS.items():
            message = message.replace(f"constraints.{group}.", f"constraints.{key}.")
        raise ConfigError.within("constraints", message) from None
    return cons


#: The controller's constraint groups (controllers/README.md §3) and their scenario tables.
_GROUP_KEYS = {"p1": "position", "p2": "velocity", "att1": "attitude", "att2": "rate"}


def _command_delay(sc: Scenario) -> float:
    """The command link's fixed delay [s] (0 on board): what the realizable variant predicts over."""
    net = sc.network
    return float(net.commands.latency) if net.command_link == "radio" else 0.0


def build_controller(sc: Scenario) -> Controller:
    """The scenario's controller: the paper's with the scenario's parameters (all validated here),
    or the class its ``kind`` names, built as ``Class(params, formation)``."""
    ctl = sc.controller
    if isinstance(ctl, PluginControllerSpec):
        from quavmj.config.controller_kinds import check_protocol, resolve

        adjacency, pinning = build_graph(sc).arrays()
        formation = Formation(np.asarray(sc.agents.offsets, float).copy(), np.asarray(adjacency, float).copy(),
                              np.asarray(pinning, float).copy(), yaw_d(sc))
        try:
            built = resolve(ctl.kind)(ctl.params, formation)
        except ConfigError:
            raise
        except ValueError as err:
            raise ConfigError("controller", f"{ctl.kind}: {err}") from None
        check_protocol(built, ctl.kind)
        return built
    n = sc.n
    inertia = sc.airframe.inertia if sc.agents.inertia is None else sc.agents.inertia
    try:
        params = FormationParams(
            dt=sc.physics.timestep,
            mass=agent_masses(sc).tolist(),
            inertia=np.broadcast_to(np.asarray(inertia, float), (n, 3)).tolist(),
            g=sc.physics.gravity,
            offsets=np.asarray(sc.agents.offsets, float).tolist(),
            **{f.name: getattr(ctl, f.name) for f in dataclasses.fields(ControllerGains)},
            graph=build_graph(sc),
            constraints=build_constraints(sc),
            command_delay=_command_delay(sc),
        )
        return FormationController(params)
    except ConfigError:
        raise
    except ValueError as err:
        raise ConfigError("controller", str(err)) from None

