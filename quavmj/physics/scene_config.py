"""What an N-agent scene is made of (:class:`SceneConfig`): initial states, masses, inertias, limits, actuation,
integrator, air and collisions, validated per agent; :mod:`quavmj.physics.scene` composes and compiles it."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["PAPER_MASS", "PAPER_INERTIA", "THRUST_MAX", "TORQUE_MAX", "INTEGRATORS", "ACTUATIONS", "AIR_DENSITY",
           "AIR_VISCOSITY", "SceneConfig"]

#: Paper airframe (controllers/README.md §2): m [kg] and diag(J) [kg m^2].
PAPER_MASS = 1.4


PAPER_INERTIA = (0.0211, 0.0219, 0.0366)


#: Default actuator limits = the ctrlrange of assets/quadrotor.xml (reasons are given there).
THRUST_MAX = 48.0


TORQUE_MAX = (100.0, 100.0, 100.0)


INTEGRATORS = {
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}


#: "actuators": the MJCF site motors; "wrench": no actuators, thrust and torque go to xfrc_applied.
ACTUATIONS = ("actuators", "wrench")


#: Air at sea level, used when ``SceneConfig.fluid`` is on.
AIR_DENSITY = 1.225  # kg/m^3


AIR_VISCOSITY = 1.8e-5  # Pa s


def _paper_offsets(n: int) -> NDArray[np.float64]:
    """Initial positions: the paper's offsets chi_i for n <= 4 (controllers/README.md §3), else a 2 m grid."""
    paper = np.array([[1.0, -1.0, 0.0], [-1.0, 1.0, 0.0], [2.0, -2.0, 0.0], [-2.0, 2.0, 0.0]])
    if n <= 4:
        return paper[:n].copy()
    side = int(np.ceil(np.sqrt(n)))
    k = np.arange(n)
    return np.stack([2.0 * (k % side), 2.0 * (k // side), np.zeros(n)], axis=1)


def _per_agent(name: str, value, n: int, tail: tuple[int, ...]) -> NDArray[np.float64]:
    """Convert to float and check the shape ``(n, *tail)``: per-agent fields are never broadcast, so a
    forgotten agent axis is an error, not a silent copy."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: cannot be read as a float array ({exc})") from None
    if arr.shape != (n, *tail):
        raise ValueError(f"{name}: expected shape {(n, *tail)} (one row per agent), got {arr.shape}")
    return arr


def _first_bad(arr: NDArray[np.float64], bad: NDArray[np.bool_]) -> tuple[str, float] | None:
    idx = np.argwhere(bad)
    if idx.size == 0:
        return None
    i = tuple(int(j) for j in idx[0])
    return "[" + ", ".join(map(str, i)) + "]", float(arr[i])


@dataclass(frozen=True, eq=False)
class SceneConfig:
    """What the scene is built from. Every per-agent array has the agent axis first.

    Compared by identity (``eq=False``: array fields). Array fields default to ``None`` and are
    filled in by ``__post_init__`` (paper values for
    ``n_agents <= 4``); any array-like is accepted and converted to float arrays, then validated.
    Bad input raises ``ValueError`` naming the field and the agent, before anything is compiled.

    Attributes:
        n_agents: N >= 1.
        init_pos: ``(N,3)`` initial COM positions [m] (default: the paper's offsets chi_i).
        init_euler: ``(N,3)`` initial ZYX Euler angles (phi, theta, psi) [rad].
        init_vel: ``(N,3)`` initial world velocity [m/s].
        init_omega: ``(N,3)`` initial body rates [rad/s].
        mass: ``(N,)`` [kg], default 1.4.
        inertia: ``(N,3)`` principal inertia diag(J) [kg m^2], default the paper's.
        thrust_max: ``(N,)`` upper thrust limit [N] (lower is 0).
        torque_max: ``(N,3)`` symmetric body-torque limits [N m].
        integrator: "RK4" (default, controllers/README.md §2), "Euler", "implicit" or "implicitfast".
        timestep: h [s].
        gravity: g [m/s^2], gravity is (0, 0, -g).
        fluid: switch MuJoCo's inertia-box fluid model on (air: density 1.225, viscosity 1.8e-5).
        actuation: "actuators" (MJCF site motors, default) or "wrench" (no actuators: thrust R e3 F and
            world torque R tau go into xfrc_applied; scales linearly in N).
        sensors: keep the IMU sensors of the quad part (gyro, accelerometer, framequat). Off by
            default: nothing in the loop reads them and the accelerometer costs an extra pass.
        collision: ``(radius, half_height)`` [m]: give every quad a collision ellipsoid of that size,
            switch MuJoCo's contacts on (between quads only: the floor stays contact-free) and add
            one ``contact`` sensor per quad (``Scene.contact_sensor_adr``). ``None``: no contacts.
        visuals: keep the visual geoms (frame, arms, rotor discs). They are massless and collide
            with nothing, so they change no trajectory, but MuJoCo poses every geom in every RK4
            stage: dropping them saves ~12 % of the step at N = 64. Headless runs drop them
            (``physics.visual_geoms``); recordings draw the quads from the MJCF file itself.
    """

    n_agents: int = 4
    init_pos: ArrayLike | None = None
    init_euler: ArrayLike | None = None
    init_vel: ArrayLike | None = None
    init_omega: ArrayLike | None = None
    mass: ArrayLike | None = None
    inertia: ArrayLike | None = None
    thrust_max: ArrayLike | None = None
    torque_max: ArrayLike | None = None
    integrator: str = "RK4"
    timestep: float = 0.001
    gravity: float = 9.8
    fluid: bool = False
    actuation: str = "actuators"
    sensors: bool = False
    visuals: bool = True
    collision: tuple[float, float] | None = None  # (radius, half height) [m] of each quad's collision ellipsoid

    def __post_init__(self) -> None:
        n = self.n_agents
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n_agents: must be an integer >= 1, got {n!r}")
        n = int(n)
        object.__setattr__(self, "n_agents", n)
        defaults = {
            "init_pos": (lambda: _paper_offsets(n), (3,)),
            "init_euler": (lambda: np.zeros((n, 3)), (3,)),
            "init_vel": (lambda: np.zeros((n, 3)), (3,)),
            "init_omega": (lambda: np.zeros((n, 3)), (3,)),
            "mass": (lambda: np.full(n, PAPER_MASS), ()),
            "inertia": (lambda: np.tile(PAPER_INERTIA, (n, 1)), (3,)),
            "thrust_max": (lambda: np.full(n, THRUST_MAX), ()),
            "torque_max": (lambda: np.tile(TORQUE_MAX, (n, 1)), (3,)),
        }
        for name, (default, tail) in defaults.items():
            value = getattr(self, name)
            arr = default() if value is None else _per_agent(name, value, n, tail)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

        for name in ("init_pos", "init_euler", "init_vel", "init_omega"):
            arr = getattr(self, name)
            bad = _first_bad(arr, ~np.isfinite(arr))
            if bad:
                raise ValueError(f"{name}{bad[0]}: initial state must be finite, got {bad[1]}")
        for name in ("mass", "inertia", "thrust_max", "torque_max"):
            arr = getattr(self, name)
            bad = _first_bad(arr, ~(np.isfinite(arr) & (arr > 0)))
            if bad:
                raise ValueError(f"{name}{bad[0]}: must be > 0 and finite, got {bad[1]}")
        J = self.inertia
        tri = (J[:, 0] + J[:, 1] < J[:, 2]) | (J[:, 1] + J[:, 2] < J[:, 0]) | (J[:, 0] + J[:, 2] < J[:, 1])
        if tri.any():
            i = int(np.argmax(tri))
            raise ValueError(
                f"inertia[{i}]: principal moments {J[i].tolist()} violate the triangle inequality"
            )
        if self.integrator not in INTEGRATORS:
            raise ValueError(
                f"integrator: unknown {self.integrator!r}, expected one of {sorted(INTEGRATORS)}"
            )
        if self.actuation not in ACTUATIONS:
            raise ValueError(f"actuation: unknown {self.actuation!r}, expected one of {list(ACTUATIONS)}")
        for name in ("timestep", "gravity"):
            value = getattr(self, name)
            try:
                number = float(value)
            except (TypeError, ValueError):
                number = float("nan")
            if isinstance(value, bool) or not np.isfinite(number):
                raise ValueError(f"{name}: must be a finite number, got {value!r}")
            object.__setattr__(self, name, number)
        if self.timestep <= 0:
            raise ValueError(f"timestep: must be > 0, got {self.timestep}")


