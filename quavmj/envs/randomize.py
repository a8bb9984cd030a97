"""What ``reset(seed=s)`` draws: the initial state's errors, the disturbance phases, and the domain
randomisation of ``randomize=``; every draw from the episode's seed, so the same seed gives the same
episode and two seeds two different ones.

**Reset draws** (:class:`ResetRanges`, on by default for the registered environments): each agent's
initial position, velocity, roll/pitch and yaw get an error drawn U(−r, r) per axis around the
scenario's own initial state, and every ``kind = "paper"`` disturbance term becomes the paper's
sinusoids with phases drawn U(0, 2π) per agent and axis, as the robustness atlas draws them per seed
(``quavmj/studies/robustness_cells.py``; amplitudes and frequencies unchanged).

**Domain randomisation** (``randomize={"name": (low, high), ...}``, or the scenario's ``[randomize]``
table of the same keys, ``quavmj.config.tables.randomize``): per episode, U(low, high) of

=================  ==================================================  ===============================
name               sets                                                unit, drawn
=================  ==================================================  ===============================
``mass``           ``agents.mass`` = the nominal mass × factor         factor, per agent
``inertia``        ``agents.inertia`` = the nominal diagonal × factor  factor, per agent
``rotor_lag``      ``airframe.tau_m`` (``airframe.model = "rotors"``)  s, per episode
``drag``           ``airframe.drag_lin`` on all three axes             N s/m, per episode
``wind``           a ``constant_wind`` term: speed, heading U(0, 2π)   m/s, per episode (needs drag)
``sensor_noise``   ``sensors.mocap.sigma_pos`` (m) and ``sigma_vel``   m and m/s, per episode
                   (m/s), the same number; turns ``sensors.enabled`` on
``latency``        ``network.neighbours.latency``; ``network.enabled``  s, per episode
``loss``           ``network.neighbours.loss`` Bernoulli ``p``;        probability, per episode
                   ``network.enabled``
=================  ==================================================  ===============================

The values drawn are in ``info["randomized"]`` at reset (with the reset draws), in the units above
(mass and inertia as the kg and kg m² the episode flies).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real

import numpy as np

from quavmj.config.schema import ConfigError
from quavmj.config.tables.randomize import QUANTITIES, check_against, check_range
from quavmj.physics.disturbances import PAPER_A1, PAPER_A2, PAPER_W1, PAPER_W2

__all__ = ["QUANTITIES", "Draw", "ResetRanges", "check_randomize", "draw"]

#: The seed stream of the draws (kept apart from the scenario's own ``seed`` draws).
_STREAM = 0x45_4E_56  # "ENV"


@dataclass(frozen=True)
class ResetRanges:
    """Half-widths of the initial errors drawn at reset (module docstring); 0 draws nothing."""

    pos: float = 0.2  # m, per axis
    vel: float = 0.2  # m/s, per axis
    tilt: float = 0.1  # rad, roll and pitch
    yaw: float = 0.2  # rad
    phases: bool = True  # the paper disturbance's phases U(0, 2π)

    def __post_init__(self) -> None:
        for name in ("pos", "vel", "tilt", "yaw"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, Real) or not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"reset_ranges.{name}", f"must be a number >= 0, got {v!r}")
        if self.tilt >= 1.0:
            raise ConfigError("reset_ranges.tilt", f"must be < 1 rad, got {self.tilt!r}")


def check_randomize(randomize, airframe_model: str, has_drag: bool = True,
                    table: dict[str, tuple[float, float]] | None = None) -> dict[str, tuple[float, float]]:
    """``{name: (low, high)}`` checked; a one-line ConfigError naming the entry otherwise.
    ``has_drag``: the scenario's airframe has a drag coefficient > 0 (wind acts through drag).
    ``table``: the scenario's ``[randomize]`` ranges (``Randomize.ranges()``, checked there); the
    argument's entries replace the table's of the same name."""
    out = dict(table or {})
    if randomize is None:
        return out
    if not isinstance(randomize, dict):
        raise ConfigError("randomize", f"must be a table {{name: [low, high]}}, got {type(randomize).__name__}")
    for name, rng in randomize.items():
        out[name] = check_range(f"randomize.{name}", name, rng)
    check_against(out, airframe_model, has_drag)
    return out


@dataclass
class Draw:
    """One episode's scenario overrides and what was drawn (``info["randomized"]``)."""

    overrides: dict
    values: dict


def _paper_sinusoids(term: dict, n: int, rng: np.random.Generator) -> tuple[dict, np.ndarray, np.ndarray]:
    scale = float(term.get("scale", 1.0))
    rows = [i % 4 for i in range(n)]
    ph1, ph2 = rng.uniform(0.0, 2 * math.pi, (n, 3)), rng.uniform(0.0, 2 * math.pi, (n, 3))

    def table(t, s=1.0) -> list[list[float]]:
        return [[float(x) * s for x in t[r]] for r in rows]

    return ({"kind": "sinusoids", "a1": table(PAPER_A1, scale), "w1": table(PAPER_W1), "a2": table(PAPER_A2, scale),
             "w2": table(PAPER_W2), "ph1": ph1.tolist(), "ph2": ph2.tolist()}, ph1, ph2)


def draw(seed: int, ranges: ResetRanges | None, randomize: dict[str, tuple[float, float]], init: dict,
         nominal: dict, disturbance: list[dict]) -> Draw:
    """The draws of the episode with ``seed`` (module docstring).

    ``init``: the scenario's initial ``pos``, ``vel``, ``euler`` ``(N, 3)``; ``nominal``: ``mass (N,)``
    and ``inertia (N, 3)``; ``disturbance``: the scenario's terms as tables.
    """
    rng = np.random.default_rng([_STREAM, int(seed)])
    n = init["pos"].shape[0]
    over: dict = {}
    values: dict = {}
    terms = [dict(t) for t in disturbance]
    if ranges is not None:
        for key, r in (("pos", ranges.pos), ("vel", ranges.vel)):
            err = rng.uniform(-r, r, (n, 3))
            over[f"agents.init_{key}"] = (init[key] + err).tolist()
            values[f"init_{key}_err"] = err
        att = np.concatenate([rng.uniform(-ranges.tilt, ranges.tilt, (n, 2)), rng.uniform(-ranges.yaw, ranges.yaw, (n, 1))],
                             axis=1)
        euler = init["euler"] + att
        euler[:, 2] = (euler[:, 2] + math.pi) % (2 * math.pi) - math.pi
        over["agents.init_euler"] = euler.tolist()
        values["init_euler_err"] = att
        if ranges.phases:
            for j, t in enumerate(terms):
                if t.get("kind") == "paper":
                    terms[j], ph1, ph2 = _paper_sinusoids(t, n, rng)
                    values[f"disturbance{j}_ph1"], values[f"disturbance{j}_ph2"] = ph1, ph2
    # domain randomisation, in QUANTITIES' order whatever the table's (the draws depend on the seed only)
    r = {name: randomize[name] for name in QUANTITIES if name in randomize}
    if "mass" in r:
        m = nominal["mass"] * rng.uniform(*r["mass"], n)
        over["agents.mass"], values["mass"] = m.tolist(), m
    if "inertia" in r:
        J = nominal["inertia"] * rng.uniform(*r["inertia"], n)[:, None]
        over["agents.inertia"], values["inertia"] = J.tolist(), J
    if "rotor_lag" in r:
        values["rotor_lag"] = tau = float(rng.uniform(*r["rotor_lag"]))
        over["airframe.tau_m"] = tau
    if "drag" in r:
        values["drag"] = d = float(rng.uniform(*r["drag"]))
        over["airframe.drag_lin"] = [d, d, d]
    if "wind" in r:
        speed, heading = float(rng.uniform(*r["wind"])), float(rng.uniform(0.0, 2 * math.pi))
        v = [speed * math.cos(heading), speed * math.sin(heading), 0.0]
        terms.append({"kind": "constant_wind", "velocity": v})
        values["wind"] = np.array(v)
    if "sensor_noise" in r:
        values["sensor_noise"] = s = float(rng.uniform(*r["sensor_noise"]))
        over.update({"sensors.enabled": True, "sensors.mocap.sigma_pos": s, "sensors.mocap.sigma_vel": s})
    if "latency" in r:
        values["latency"] = lat = float(rng.uniform(*r["latency"]))
        over.update({"network.enabled": True, "network.neighbours.latency": lat})
    if "loss" in r:
        values["loss"] = p = float(rng.uniform(*r["loss"]))
        over.update({"network.enabled": True, "network.neighbours.loss.kind": "bernoulli",
                     "network.neighbours.loss.p": p})
    if terms != disturbance:
        over["disturbance"] = terms
    return Draw(over, values)
