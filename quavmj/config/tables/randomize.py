"""The scenario's ``[randomize]`` table: per-episode ranges of domain randomisation for the
environments (issue 40). A scenario file carries what the ``randomize=`` argument of
``quavmj.envs`` gives; both resolve to the same ``{name: (low, high)}`` and so to the same draws
(``quavmj.envs.randomize.draw``). ``quavmj run`` flies the nominal scenario: the table is read by
the environments alone, and every key is off (absent) by default.

Each key is ``[low, high]`` with low <= high, drawn U(low, high) from the episode's seed; the
checks here (one line naming the key) are the ones the ``randomize=`` argument gets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from numbers import Real

from quavmj.config.schema import Array, ConfigError, key

__all__ = ["QUANTITIES", "Randomize", "check_range", "check_against"]

#: The quantities, with their lower limit and unit (a factor of 0 is no airframe: strict for mass, inertia).
QUANTITIES = {"mass": (0.0, "factor"), "inertia": (0.0, "factor"), "rotor_lag": (0.0, "s"), "drag": (0.0, "N s/m"),
              "wind": (0.0, "m/s"), "sensor_noise": (0.0, "m"), "latency": (0.0, "s"), "loss": (0.0, "")}
_STRICT = ("mass", "inertia")


def check_range(where: str, name: str, rng) -> tuple[float, float]:
    """``(low, high)`` of quantity ``name``, or a one-line ConfigError at ``where``."""
    if name not in QUANTITIES:
        raise ConfigError(where, f"unknown quantity (known: {', '.join(QUANTITIES)})")
    if isinstance(rng, (str, bytes)) or not hasattr(rng, "__len__") or len(rng) != 2:
        raise ConfigError(where, f"must be [low, high], got {rng!r}")
    lo, hi = rng
    for v in (lo, hi):
        if isinstance(v, bool) or not isinstance(v, Real) or not math.isfinite(v):
            raise ConfigError(where, f"must be two finite numbers [low, high], got {list(rng)!r}")
    if lo > hi:
        raise ConfigError(where, f"low > high: [{lo}, {hi}]")
    floor, unit = QUANTITIES[name]
    if lo < floor or (name in _STRICT and lo <= 0):
        what = "a negative lag" if name == "rotor_lag" else f"must be {'>' if name in _STRICT else '>='} 0 {unit}"
        raise ConfigError(where, f"{what}: [{lo}, {hi}]")
    if name == "loss" and hi > 1:
        raise ConfigError(where, f"a probability must be <= 1: [{lo}, {hi}]")
    return float(lo), float(hi)


def check_against(ranges: dict[str, tuple[float, float]], airframe_model: str, has_drag: bool,
                  prefix: str = "randomize") -> None:
    """What the ranges need of the scenario: rotor lag a rotor airframe, wind a drag to act through."""
    if "rotor_lag" in ranges and airframe_model != "rotors":
        raise ConfigError(f"{prefix}.rotor_lag", "needs airframe.model = 'rotors' (the ideal airframe has no rotor lag)")
    if "wind" in ranges and not has_drag and not ("drag" in ranges and ranges["drag"][0] > 0):
        raise ConfigError(f"{prefix}.wind", "wind acts through drag: set airframe.drag_lin / drag_quad > 0 "
                          "or randomize drag with low > 0")


def _range(unit: str, doc: str):
    return key(None, unit=unit, shape="(2,)", shown="off", doc=f"[low, high] drawn per episode by the environments: {doc}")


@dataclass(frozen=True)
class Randomize:
    """Domain randomisation of the environments (module docstring); ``quavmj.envs.randomize`` draws it."""

    mass: Array | None = _range("factor", "agents.mass = nominal x factor, per agent")
    inertia: Array | None = _range("factor", "agents.inertia = nominal diagonal x factor, per agent")
    rotor_lag: Array | None = _range("s", "airframe.tau_m (airframe.model = 'rotors'), per episode")
    drag: Array | None = _range("N s/m", "airframe.drag_lin on all three axes, per episode")
    wind: Array | None = _range("m/s", "a constant wind's speed (heading U(0, 2 pi)), per episode; needs drag")
    sensor_noise: Array | None = _range("m", "sensors.mocap.sigma_pos [m] and sigma_vel [m/s]; turns sensors on")
    latency: Array | None = _range("s", "network.neighbours.latency; turns the network on")
    loss: Array | None = _range("", "network.neighbours.loss Bernoulli p; turns the network on")

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is not None:
                check_range(f.name, f.name, value)

    def ranges(self) -> dict[str, tuple[float, float]]:
        """The set keys as ``{name: (low, high)}`` (what ``randomize=`` takes)."""
        return {f.name: check_range(f.name, f.name, getattr(self, f.name)) for f in fields(self)
                if getattr(self, f.name) is not None}
