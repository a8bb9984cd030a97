"""Virtual-leader trajectories y0(t) with analytic derivatives.

Every kind reduces to one expression-free parametric form per axis,

    y0(t) = const + rate * t + sum_j amp_j * sin(freq_j * t + phase_j),

so a scenario file can describe any smooth leader without ``eval`` of user
strings, and the runner precomputes the whole reference (position and
velocity) in a handful of vectorised calls before the loop starts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from quavmj.config.schema import Array, key

__all__ = ["SineTerm", "Parametric", "PaperLeader", "Hover", "Line", "Circle", "LeaderSpec", "leader_form", "evaluate",
           "evaluate_all"]


def _vec3(value, name: str) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,):
        raise ValueError(f"{name}: expected 3 numbers [x, y, z], got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: must be finite, got {arr.tolist()}")
    return tuple(float(v) for v in arr)


@dataclass(frozen=True)
class SineTerm:
    """One term ``amp * sin(freq * t + phase)``; ``amp`` and ``phase`` per axis."""

    amp: Array = key((0.0, 0.0, 0.0), unit="m", shape="(3,)", doc="amplitude per axis")
    freq: float = key(0.0, unit="rad/s", doc="angular frequency")
    phase: Array = key((0.0, 0.0, 0.0), unit="rad", shape="(3,)", doc="phase per axis")

    def __post_init__(self):
        object.__setattr__(self, "amp", _vec3(self.amp, "amp"))
        object.__setattr__(self, "phase", _vec3(self.phase, "phase"))
        if self.freq < 0:
            raise ValueError(f"freq: must be >= 0 rad/s, got {self.freq}")


@dataclass(frozen=True)
class Parametric:
    """``const + rate t + sum of SineTerms`` [m], the general form."""

    kind: Literal["parametric"] = "parametric"
    const: Array = key((0.0, 0.0, 0.0), unit="m", shape="(3,)", doc="constant part")
    rate: Array = key((0.0, 0.0, 0.0), unit="m/s", shape="(3,)", doc="linear part (rate * t)")
    terms: tuple[SineTerm, ...] = key((), doc="sine terms amp * sin(freq t + phase), an array of tables")

    def __post_init__(self):
        object.__setattr__(self, "const", _vec3(self.const, "const"))
        object.__setattr__(self, "rate", _vec3(self.rate, "rate"))


@dataclass(frozen=True)
class PaperLeader:
    """The paper's leader (section 4): ``[0.5 sin(pi t/8), 0.5 cos(pi t/8), 0.1 t]``."""

    kind: Literal["paper"] = "paper"


@dataclass(frozen=True)
class Hover:
    """The leader stays at ``position`` [m]: a formation hover."""

    kind: Literal["hover"] = "hover"
    position: Array = key((0.0, 0.0, 1.0), unit="m", shape="(3,)", doc="where the leader stays")

    def __post_init__(self):
        object.__setattr__(self, "position", _vec3(self.position, "position"))


@dataclass(frozen=True)
class Line:
    """Straight flight from ``start`` [m] at constant ``velocity`` [m/s]."""

    kind: Literal["line"] = "line"
    start: Array = key((0.0, 0.0, 0.0), unit="m", shape="(3,)", doc="position at t = 0")
    velocity: Array = key((0.5, 0.0, 0.1), unit="m/s", shape="(3,)", doc="constant velocity")

    def __post_init__(self):
        object.__setattr__(self, "start", _vec3(self.start, "start"))
        object.__setattr__(self, "velocity", _vec3(self.velocity, "velocity"))


@dataclass(frozen=True)
class Circle:
    """Horizontal circle of ``radius`` about ``center``, angular rate ``omega``, optional climb."""

    kind: Literal["circle"] = "circle"
    center: Array = key((0.0, 0.0, 1.0), unit="m", shape="(3,)", doc="centre of the circle")
    radius: float = key(1.0, unit="m", doc="radius")
    omega: float = key(0.5, unit="rad/s", doc="angular rate")
    phase: float = key(0.0, unit="rad", doc="angle at t = 0")
    climb: float = key(0.0, unit="m/s", doc="vertical speed")

    def __post_init__(self):
        object.__setattr__(self, "center", _vec3(self.center, "center"))
        if not self.radius > 0:
            raise ValueError(f"radius: must be > 0 m, got {self.radius}")


LeaderSpec = PaperLeader | Hover | Line | Circle | Parametric


def leader_form(spec: LeaderSpec) -> Parametric:
    """The parametric form of any leader kind."""
    if isinstance(spec, Parametric):
        return spec
    if isinstance(spec, PaperLeader):
        w = math.pi / 8
        return Parametric(rate=(0.0, 0.0, 0.1), terms=(SineTerm((0.5, 0.5, 0.0), w, (0.0, math.pi / 2, 0.0)),))
    if isinstance(spec, Hover):
        return Parametric(const=spec.position)
    if isinstance(spec, Line):
        return Parametric(const=spec.start, rate=spec.velocity)
    if isinstance(spec, Circle):
        r, p = spec.radius, spec.phase
        return Parametric(
            const=spec.center,
            rate=(0.0, 0.0, spec.climb),
            terms=(SineTerm((r, r, 0.0), spec.omega, (p, p + math.pi / 2, 0.0)),),
        )
    raise TypeError(f"unknown leader spec {spec!r}")


def evaluate(spec: LeaderSpec, t: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Leader position and velocity ``(K, 3)`` at times ``t (K,)``."""
    pos, vel, _ = evaluate_all(spec, t)
    return pos, vel


def evaluate_all(spec: LeaderSpec, t: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """Leader position [m], velocity [m/s] and acceleration [m/s²], each ``(K, 3)``, analytic."""
    form = leader_form(spec)
    t = np.asarray(t, dtype=float)[:, None]
    pos = np.asarray(form.const) + np.asarray(form.rate) * t
    vel = np.broadcast_to(np.asarray(form.rate), pos.shape).copy()
    acc = np.zeros_like(pos)
    for term in form.terms:
        arg = term.freq * t + np.asarray(term.phase)
        sin = np.sin(arg)
        pos += np.asarray(term.amp) * sin
        vel += np.asarray(term.amp) * term.freq * np.cos(arg)
        acc -= np.asarray(term.amp) * term.freq**2 * sin
    return pos, vel, acc
