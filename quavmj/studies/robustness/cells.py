"""The robustness study's cells: one (controller, axis values, seed) as a resolved scenario.

The overrides of a cell are applied in this order: the study's ``set`` (with its duration and
settling time), the controller's ``set``, each axis's ``set`` and value, the knobs' keys, and
last the disturbance list, built here from the paper's sinusoids with per-seed phases (and a
Dryden wind term for the ``wind_speed`` knob). Seed ``j`` fixes the phases and the scenario seed,
whatever the controller, so controllers are compared on the same worlds (paired).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from quavmj.config.scenario import Scenario, parse_scenario
from quavmj.physics.disturbances import PAPER_A1, PAPER_A2, PAPER_W1, PAPER_W2
from quavmj.studies.robustness.spec import Axis, StudySpec, base_overrides

__all__ = ["Cell", "cell_overrides", "cell_scenario", "grid_offsets"]


@dataclass(frozen=True)
class Cell:
    """One run of the study: ``part`` is the axis (or cross) it belongs to, ``values`` maps
    axis name -> value in the axis's unit, ``round`` is 0 for grid cells, r for bisection round r."""

    part: str
    controller: str
    values: tuple[tuple[str, float], ...]
    seed: int
    round: int = 0


def grid_offsets(n: int, spacing: float) -> list[list[float]]:
    """``n`` formation offsets on a square grid of ``spacing`` [m], centred on the leader."""
    cols = math.ceil(math.sqrt(n))
    xy = np.array([[i % cols, i // cols] for i in range(n)], dtype=float) * spacing
    xy -= xy.mean(axis=0)
    return [[float(x), float(y), 0.0] for x, y in xy]


def _knob(spec: StudySpec, axis: Axis, value: float) -> dict[str, Any]:
    """The scenario keys a knob sets from one value (the disturbance is built afterwards)."""
    if axis.knob == "formation_size":
        n = int(value)
        return {"agents.n": n, "agents.offsets": grid_offsets(n, float(spec.formation["spacing"])),
                "graph.kind": spec.formation["graph"]}
    if axis.knob == "burst_loss":
        # Gilbert-Elliott, lossless good state and lossless-never bad state: mean burst 1/p_bg
        # packets, long-run loss p_gb / (p_gb + p_bg) = value.
        p_bg = 1.0 / float(spec.burst["packets"])
        p_gb = value * p_bg / (1.0 - value) if value < 1 else math.inf
        out: dict[str, Any] = {}
        for ch in ("commands", "neighbours"):
            out.update({f"network.{ch}.loss.kind": "gilbert_elliott", f"network.{ch}.loss.p_gb": p_gb,
                        f"network.{ch}.loss.p_bg": p_bg, f"network.{ch}.loss.loss_good": 0.0,
                        f"network.{ch}.loss.loss_bad": 1.0})
        return out
    if axis.knob == "wind_speed":
        return {"airframe.drag_lin": list(spec.wind["drag_lin"]), "airframe.drag_quad": list(spec.wind["drag_quad"])}
    return {}  # disturbance_scale: in the disturbance list


def _disturbances(spec: StudySpec, n: int, seed: int, scale: float, wind: float | None) -> list[dict]:
    """The paper's sinusoids (controllers/README.md §3), amplitudes x ``scale``, repeated over the
    agents as the paper's kind does, with phases U(0, 2 pi) drawn per seed, agent and axis."""
    rng = np.random.default_rng([spec.sample_seed, seed])
    ph1 = rng.uniform(0.0, 2 * math.pi, (n, 3))
    ph2 = rng.uniform(0.0, 2 * math.pi, (n, 3))
    rows = [i % 4 for i in range(n)]

    def table(t) -> list[list[float]]:
        return [list(map(float, t[r])) for r in rows]

    terms = [{"kind": "sinusoids", "a1": (np.array(table(PAPER_A1)) * scale).tolist(), "w1": table(PAPER_W1),
              "a2": (np.array(table(PAPER_A2)) * scale).tolist(), "w2": table(PAPER_W2),
              "ph1": ph1.tolist(), "ph2": ph2.tolist()}]
    if wind is not None:
        terms.append({"kind": "dryden", "mean": [float(wind), 0.0, 0.0], "sigma": list(spec.wind["sigma"])})
    return terms


def cell_overrides(spec: StudySpec, cell: Cell) -> dict[str, Any]:
    """The flat scenario overrides of ``cell`` (on ``spec.base``)."""
    controller = next(c for c in spec.controllers if c.name == cell.controller)
    out = {**base_overrides(spec), **controller.set}
    scale, wind = 1.0, None
    for name, value in cell.values:
        axis = spec.axis(name)
        out.update(axis.set)
        si = value * axis.to_si
        for key in axis.keys:
            out[key] = si
        out.update(_knob(spec, axis, si))
        if axis.knob == "disturbance_scale":
            scale = si
        elif axis.knob == "wind_speed":
            wind = si
    n = int(out.get("agents.n", spec.base.get("agents", {}).get("n", 4)))
    out["seed"] = cell.seed
    out["disturbance"] = _disturbances(spec, n, cell.seed, scale, wind)
    return out


def cell_scenario(spec: StudySpec, cell: Cell) -> Scenario:
    """The resolved scenario of ``cell``; a ConfigError if the scenario rejects one of its values."""
    return parse_scenario(spec.base, cell_overrides(spec, cell))
