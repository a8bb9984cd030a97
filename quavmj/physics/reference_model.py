"""The paper's quadrotor model, eq. (1), in the z-up world frame of controllers/README.md §2.

This is the *reference* the MuJoCo scene is checked against, and the design
model the controller assumes. It is written independently of MuJoCo and of
``quavmj.controllers`` on purpose: a test that compares two trajectories is only
worth something when the two sides do not share code.

State layout, per agent (agent axis first, shape ``(N, 12)``)::

    x = [p (3), v (3), Sigma (3), Omega (3)]

* ``p``     world position of the centre of mass [m]
* ``v``     world velocity [m/s]
* ``Sigma`` ZYX Euler angles (roll phi, pitch theta, yaw psi) [rad],
  ``R = Rz(psi) Ry(theta) Rx(phi)`` maps body vectors to world vectors
* ``Omega`` body-frame angular velocity [rad/s]

Equations (controllers/README.md §2)::

    p'     = v
    v'     = (F/m) R e3 - g e3 + f_w / m
    Sigma' = H(Sigma) Omega
    Omega' = J^-1 (tau + R^T t_w - Omega x J Omega)

``f_w`` and ``t_w`` are the world-frame disturbance force and torque at the
centre of mass, exactly what MuJoCo's ``xfrc_applied`` carries. The paper's
``D1`` (world acceleration) and ``D2`` (body angular acceleration) map to them
through :func:`disturbance_wrench`.
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "G",
    "rotation_matrix",
    "euler_rate_matrix",
    "dynamics",
    "disturbance_wrench",
    "rk4_step",
    "simulate",
]

#: Gravity of the paper scenario [m/s^2].
G = 9.8

# The arithmetic is compiled, one agent at a time: the controller tests fly this model in closed loop
# at 1 kHz, and as numpy array expressions on (1, 3) arrays an RK4 step cost ~600 us, almost all of
# it numpy's per-call overhead (half of those tests' time). The functions below keep the numpy API.


@numba.njit(cache=True, inline="always")
def _rotation(phi: float, theta: float, psi: float):
    """The nine entries of ``R = Rz(psi) Ry(theta) Rx(phi)``, row by row."""
    cphi, ctheta, cpsi = np.cos(phi), np.cos(theta), np.cos(psi)
    sphi, stheta, spsi = np.sin(phi), np.sin(theta), np.sin(psi)
    return (cpsi * ctheta, cpsi * stheta * sphi - spsi * cphi, cpsi * stheta * cphi + spsi * sphi,
            spsi * ctheta, spsi * stheta * sphi + cpsi * cphi, spsi * stheta * cphi - cpsi * sphi,
            -stheta, ctheta * sphi, ctheta * cphi)


@numba.njit(cache=True, inline="always")
def _euler_rate(phi: float, theta: float):
    """The nine entries of ``H(Sigma)`` (``Sigma' = H Omega``), row by row."""
    cphi, sphi = np.cos(phi), np.sin(phi)
    ctheta, ttheta = np.cos(theta), np.tan(theta)
    return (1.0, sphi * ttheta, cphi * ttheta,
            0.0, cphi, -sphi,
            0.0, sphi / ctheta, cphi / ctheta)


@numba.njit(cache=True)
def _matrices(euler: NDArray[np.float64], which: int, out: NDArray[np.float64]) -> None:
    """``out[i]`` = the nine entries of R (``which`` 0) or H (1) of ``euler[i]``: ``(M, 3)`` -> ``(M, 9)``."""
    for i in range(euler.shape[0]):
        if which == 0:
            entries = _rotation(euler[i, 0], euler[i, 1], euler[i, 2])
        else:
            entries = _euler_rate(euler[i, 0], euler[i, 1])
        for j in range(9):
            out[i, j] = entries[j]


def _plain(value: ArrayLike) -> NDArray[np.float64]:
    """``value`` as a writable C-contiguous float array: the one array type the compiled functions
    are built for (a read-only or strided input would compile them again, ~3 s)."""
    return np.require(np.asarray(value, dtype=float), requirements=("C", "W"))


def _as_agents(value: ArrayLike | None, n: int, shape: tuple[int, ...]) -> NDArray[np.float64]:
    """``value`` as a plain ``(n, *shape)`` array (``None``: zeros), whatever the caller passed (a
    scalar mass, one inertia for all)."""
    if value is None:
        return np.zeros((n, *shape))
    value = np.asarray(value, dtype=float)
    if value.shape != (n, *shape):
        value = np.broadcast_to(value, (n, *shape))
    return _plain(value)


def _matrix_of(euler: ArrayLike, which: int) -> NDArray[np.float64]:
    """R (``which`` 0) or H (1) of every row of ``euler`` ``(..., 3)``, shaped ``(..., 3, 3)``."""
    euler = _plain(euler)
    out = np.empty(euler.shape[:-1] + (3, 3))
    _matrices(euler.reshape(-1, 3), which, out.reshape(-1, 9))
    return out


def rotation_matrix(euler: ArrayLike) -> NDArray[np.float64]:
    """``R = Rz(psi) Ry(theta) Rx(phi)`` for ZYX Euler angles ``(..., 3)`` -> ``(..., 3, 3)``."""
    return _matrix_of(euler, 0)


def euler_rate_matrix(euler: ArrayLike) -> NDArray[np.float64]:
    """``H(Sigma)`` with ``Sigma' = H Omega`` (controllers/README.md §1), ``(..., 3)`` -> ``(..., 3, 3)``."""
    return _matrix_of(euler, 1)


@numba.njit(cache=True)
def _derivative(x, F, tau, f_w, t_w, m, J, g, out) -> None:
    """``out = x'`` of eq. (1) z-up, agent by agent (the arguments as :func:`_agents` makes them)."""
    for i in range(x.shape[0]):
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = _rotation(x[i, 6], x[i, 7], x[i, 8])
        h00, h01, h02, h10, h11, h12, h20, h21, h22 = _euler_rate(x[i, 6], x[i, 7])
        w0, w1, w2 = x[i, 9], x[i, 10], x[i, 11]
        a = F[i] / m[i]
        out[i, 0], out[i, 1], out[i, 2] = x[i, 3], x[i, 4], x[i, 5]
        # v' = (F/m) R e3 - g e3 + f_w / m
        out[i, 3] = r02 * a + f_w[i, 0] / m[i]
        out[i, 4] = r12 * a + f_w[i, 1] / m[i]
        out[i, 5] = (r22 * a - g) + f_w[i, 2] / m[i]
        # Sigma' = H Omega
        out[i, 6] = h00 * w0 + h01 * w1 + h02 * w2
        out[i, 7] = h10 * w0 + h11 * w1 + h12 * w2
        out[i, 8] = h20 * w0 + h21 * w1 + h22 * w2
        # Omega' = J^-1 (tau + R^T t_w - Omega x J Omega)
        t0 = tau[i, 0] + (r00 * t_w[i, 0] + r10 * t_w[i, 1] + r20 * t_w[i, 2])
        t1 = tau[i, 1] + (r01 * t_w[i, 0] + r11 * t_w[i, 1] + r21 * t_w[i, 2])
        t2 = tau[i, 2] + (r02 * t_w[i, 0] + r12 * t_w[i, 1] + r22 * t_w[i, 2])
        jw0, jw1, jw2 = J[i, 0] * w0, J[i, 1] * w1, J[i, 2] * w2
        out[i, 9] = (t0 - (w1 * jw2 - w2 * jw1)) / J[i, 0]
        out[i, 10] = (t1 - (w2 * jw0 - w0 * jw2)) / J[i, 1]
        out[i, 11] = (t2 - (w0 * jw1 - w1 * jw0)) / J[i, 2]


@numba.njit(cache=True)
def _rk4(x, h, F, tau, f_w, t_w, m, J, g):
    """Classical RK4 of :func:`_derivative` over one step ``h``, every input held."""
    k1, k2, k3, k4 = np.empty_like(x), np.empty_like(x), np.empty_like(x), np.empty_like(x)
    _derivative(x, F, tau, f_w, t_w, m, J, g, k1)
    _derivative(x + 0.5 * h * k1, F, tau, f_w, t_w, m, J, g, k2)
    _derivative(x + 0.5 * h * k2, F, tau, f_w, t_w, m, J, g, k3)
    _derivative(x + h * k3, F, tau, f_w, t_w, m, J, g, k4)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _agents(x, thrust, torque, dist_force, dist_torque, mass, inertia, g) -> tuple:
    """The compiled functions' arguments after ``x``: every input as its ``(N, ...)`` array."""
    n = x.shape[0]
    return (_as_agents(thrust, n, ()), _as_agents(torque, n, (3,)), _as_agents(dist_force, n, (3,)),
            _as_agents(dist_torque, n, (3,)), _as_agents(mass, n, ()), _as_agents(inertia, n, (3,)), float(g))


def dynamics(
    x: ArrayLike,
    thrust: ArrayLike,
    torque: ArrayLike,
    dist_force: ArrayLike | None = None,
    dist_torque: ArrayLike | None = None,
    *,
    mass: ArrayLike,
    inertia: ArrayLike,
    g: float = G,
) -> NDArray[np.float64]:
    """Time derivative of the state, eq. (1) z-up.

    Args:
        x: state ``(N, 12)`` as in the module docstring.
        thrust: collective thrust ``F`` along body +z [N], ``(N,)``.
        torque: body torque ``tau`` [N m], ``(N, 3)``.
        dist_force: world-frame force at the COM [N], ``(N, 3)``; ``None`` is zero.
        dist_torque: world-frame torque [N m], ``(N, 3)``; ``None`` is zero.
        mass: ``m`` [kg], scalar or ``(N,)``.
        inertia: principal inertia ``diag(J)`` [kg m^2], ``(3,)`` or ``(N, 3)``.
        g: gravitational acceleration [m/s^2].

    Returns:
        ``x'`` with shape ``(N, 12)``.
    """
    x = _plain(x)
    out = np.empty_like(x)
    _derivative(x, *_agents(x, thrust, torque, dist_force, dist_torque, mass, inertia, g), out)
    return out


def disturbance_wrench(
    D1: ArrayLike, D2: ArrayLike, euler: ArrayLike, *, mass: ArrayLike, inertia: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World force and torque that realise the paper's ``D1``, ``D2`` (controllers/README.md §2).

    ``D1`` is a world acceleration [m/s^2] -> force ``m D1``; ``D2`` is a body
    angular acceleration [rad/s^2] -> world torque ``R (J D2)``, evaluated at the
    attitude ``euler`` at which it is applied (and then held, as MuJoCo does).
    """
    D1 = np.asarray(D1, dtype=float)
    n = D1.shape[0]
    m = _as_agents(mass, n, ())
    J = _as_agents(inertia, n, (3,))
    force = m[:, None] * D1
    torque = np.einsum("nij,nj->ni", rotation_matrix(euler), J * np.asarray(D2, dtype=float))
    return force, torque


def rk4_step(
    x: ArrayLike,
    h: float,
    thrust: ArrayLike,
    torque: ArrayLike,
    dist_force: ArrayLike | None = None,
    dist_torque: ArrayLike | None = None,
    *,
    mass: ArrayLike,
    inertia: ArrayLike,
    g: float = G,
) -> NDArray[np.float64]:
    """One classical RK4 step of :func:`dynamics` with every input held over ``[t, t+h)``.

    Thrust and ``torque`` are held in the body frame (they are actuator
    commands); ``dist_force`` and ``dist_torque`` are held in the world frame, as
    MuJoCo holds ``xfrc_applied`` over all four RK4 stages. ``mass``, ``inertia``
    and ``g`` are :func:`dynamics`' physical parameters.
    """
    x = _plain(x)
    return _rk4(x, float(h), *_agents(x, thrust, torque, dist_force, dist_torque, mass, inertia, g))


def simulate(
    x0: ArrayLike,
    h: float,
    thrust: ArrayLike,
    torque: ArrayLike,
    D1: ArrayLike | None = None,
    D2: ArrayLike | None = None,
    **params,
) -> NDArray[np.float64]:
    """Integrate ZOH input sequences with :func:`rk4_step`.

    Args:
        x0: initial state ``(N, 12)``.
        h: step [s].
        thrust: ``(K, N)``; torque: ``(K, N, 3)``: the command held over step k.
        D1, D2: the paper's disturbances ``(K, N, 3)`` sampled at the start of
            each step; ``D2`` is turned into a world torque with the attitude at
            that instant (:func:`disturbance_wrench`).

    Returns:
        states ``(K + 1, N, 12)``, row 0 being ``x0``.
    """
    x = np.array(x0, dtype=float)
    thrust, torque = np.asarray(thrust, float), np.asarray(torque, float)
    steps = thrust.shape[0]
    out = np.empty((steps + 1, *x.shape))
    out[0] = x
    for k in range(steps):
        force = wtorque = None
        if D1 is not None or D2 is not None:
            d1 = np.zeros((x.shape[0], 3)) if D1 is None else np.asarray(D1[k], float)
            d2 = np.zeros((x.shape[0], 3)) if D2 is None else np.asarray(D2[k], float)
            force, wtorque = disturbance_wrench(
                d1, d2, x[:, 6:9], mass=params["mass"], inertia=params["inertia"]
            )
        x = rk4_step(x, h, thrust[k], torque[k], force, wtorque, **params)
        out[k + 1] = x
    return out
