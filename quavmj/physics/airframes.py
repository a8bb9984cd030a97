"""Rotor airframes: the parameter files of ``assets/airframes/`` (``paper``, ``cf2``, ``x2``) or a user's.

A preset is a TOML file (see ``assets/airframes/paper.toml`` for every key, its unit and where its
value comes from). Loading checks every coefficient and the geometry before anything is built:
a missing or non-positive coefficient, a singular allocation (e.g. all rotors on one line, or yaw
signs that make the yaw row a multiple of the roll row), a thrust limit below hover (T/W < 1) or a
negative time constant is a :class:`~quavmj.config.schema.ConfigError` naming the key.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path

import numpy as np

from quavmj.config.schema import ConfigError
from quavmj.physics.rotors import allocation_matrix

__all__ = ["PRESETS", "RotorAirframe", "load_airframe"]

#: The shipped presets (``assets/airframes/<name>.toml``).
PRESETS = ("paper", "cf2", "x2")

_POSITIVE = ("f_max", "k_tau", "k_f", "prop_radius")
_NON_NEGATIVE = ("tau_up", "tau_down", "k_d", "k_z")


@dataclass(frozen=True, kw_only=True, eq=False)
class RotorAirframe:
    """One quadrotor as four rotors (units as in the preset files).

    Attributes:
        name: the preset's name.
        source: where its numbers come from.
        mass: m [kg]. inertia: diag(J) [kg m^2] about the COM.
        positions: (4,3) rotor centres [m] in the body frame, from the COM.
        spin: (4,) +1 or -1: rotor i yaws the body by ``spin[i] * k_tau * f_i``.
        f_max: per-rotor thrust limit [N] (the lower limit is 0).
        k_tau: yaw torque per thrust [m]. k_f: thrust coefficient [N/(rad/s)^2], ``f = k_f w^2``.
        tau_up, tau_down: first-order time constants of the thrust [s], spinning up / down.
        prop_radius: R [m]. k_d, k_z: rotor drag and induced-inflow coefficients [N/(m/s)/(rad/s)].
        collision_radius, collision_half_height: the quad's collision ellipsoid [m].
    """

    name: str
    source: str
    mass: float
    inertia: np.ndarray
    positions: np.ndarray
    spin: np.ndarray
    f_max: float
    k_tau: float
    k_f: float
    tau_up: float
    tau_down: float
    prop_radius: float
    k_d: float
    k_z: float
    collision_radius: float
    collision_half_height: float

    @property
    def A(self) -> np.ndarray:
        """The allocation matrix: ``[F, tau_x, tau_y, tau_z] = A f`` (see :func:`allocation_matrix`)."""
        return allocation_matrix(self.positions, self.spin, self.k_tau)

    @property
    def thrust_max(self) -> float:
        """Collective thrust limit [N]: every rotor at f_max."""
        return 4.0 * self.f_max

    @property
    def torque_max(self) -> np.ndarray:
        """Largest body torque [N m] per axis with the others free: the rotors that push that way at f_max."""
        A = self.A
        return np.array([np.clip(A[r], 0, None).sum() * self.f_max for r in (1, 2, 3)])


def _number(table: dict, key: str, path: str) -> float:
    if key not in table:
        raise ConfigError(f"{path}.{key}", "missing")
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise ConfigError(f"{path}.{key}", f"must be a finite number, got {value!r}")
    return float(value)


def _vector(table: dict, key: str, shape: tuple[int, ...], path: str) -> np.ndarray:
    if key not in table:
        raise ConfigError(f"{path}.{key}", "missing")
    try:
        arr = np.array(table[key], dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{path}.{key}", f"must be numbers of shape {list(shape)}, got {table[key]!r}") from None
    if arr.shape != shape or not np.isfinite(arr).all():
        raise ConfigError(f"{path}.{key}", f"must be finite numbers of shape {list(shape)}, got {table[key]!r}")
    return arr


def _from_table(data: dict, where: str, gravity: float) -> RotorAirframe:
    rotors, collision = data.get("rotors"), data.get("collision")
    for name, table in (("rotors", rotors), ("collision", collision)):
        if not isinstance(table, dict):
            raise ConfigError(f"{where}.{name}", "missing table")
    known = {"name", "source", "mass", "inertia", "rotors", "collision"}
    for extra, path in ((set(data) - known, where),
                        (set(rotors) - {"positions", "spin", *_POSITIVE, *_NON_NEGATIVE}, f"{where}.rotors"),
                        (set(collision) - {"radius", "half_height"}, f"{where}.collision")):
        if extra:
            raise ConfigError(f"{path}.{sorted(extra)[0]}", "unknown key")
    mass = _number(data, "mass", where)
    inertia = _vector(data, "inertia", (3,), where)
    if not mass > 0:
        raise ConfigError(f"{where}.mass", f"must be > 0 kg, got {mass}")
    if not (inertia > 0).all():
        raise ConfigError(f"{where}.inertia", f"must be > 0 kg m^2, got {inertia.tolist()}")
    values = {}
    for key in _POSITIVE + _NON_NEGATIVE:
        v = _number(rotors, key, f"{where}.rotors")
        if key in _POSITIVE and not v > 0:
            raise ConfigError(f"{where}.rotors.{key}", f"must be > 0, got {v}")
        if key in _NON_NEGATIVE and not v >= 0:
            raise ConfigError(f"{where}.rotors.{key}", f"must be >= 0, got {v}")
        values[key] = v
    positions = _vector(rotors, "positions", (4, 3), f"{where}.rotors")
    spin = _vector(rotors, "spin", (4,), f"{where}.rotors")
    if not np.isin(spin, (-1.0, 1.0)).all():
        raise ConfigError(f"{where}.rotors.spin", f"each must be +1 or -1, got {spin.tolist()}")
    A = allocation_matrix(positions, spin, values["k_tau"])
    if np.linalg.cond(A) > 1e8:
        raise ConfigError(f"{where}.rotors.positions", "the rotors' allocation matrix is singular: these positions "
                          "and spin directions cannot produce every collective thrust and body torque")
    weight = mass * gravity
    if not 4.0 * values["f_max"] > weight:
        raise ConfigError(f"{where}.rotors.f_max", f"4 x {values['f_max']} N cannot lift {mass} kg "
                          f"(weight {weight:.4g} N): thrust-to-weight {4 * values['f_max'] / weight:.3g} < 1")
    radius = _number(collision, "radius", f"{where}.collision")
    half = _number(collision, "half_height", f"{where}.collision")
    for key, v in (("radius", radius), ("half_height", half)):
        if not v > 0:
            raise ConfigError(f"{where}.collision.{key}", f"must be > 0 m, got {v}")
    return RotorAirframe(name=str(data.get("name", where)), source=str(data.get("source", "")), mass=mass,
                         inertia=inertia, positions=positions, spin=spin, collision_radius=radius,
                         collision_half_height=half, **values)


def load_airframe(preset: str, *, gravity: float = 9.8, where: str = "airframe.preset") -> RotorAirframe:
    """A shipped preset by name (:data:`PRESETS`) or a preset file by path, checked."""
    if preset in PRESETS:
        text = (files("quavmj.assets") / "airframes" / f"{preset}.toml").read_text()
    else:
        path = Path(preset)
        if not path.suffix == ".toml" or not path.is_file():
            raise ConfigError(where, f"unknown preset {preset!r}: expected one of {', '.join(PRESETS)} "
                              "or the path of a .toml parameter file")
        text = path.read_text()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(where, f"{preset}: malformed TOML: {err}") from None
    return _from_table(data, where, gravity)
