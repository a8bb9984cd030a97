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


def rotation_matrix(euler: ArrayLike) -> NDArray[np.float64]:
    """``R = Rz(psi) Ry(theta) Rx(phi)`` for ZYX Euler angles ``(..., 3)`` -> ``(..., 3, 3)``."""
    euler = np.asarray(euler, dtype=float)
    cphi, ctheta, cpsi = np.cos(euler[..., 0]), np.cos(euler[..., 1]), np.cos(euler[..., 2])
    sphi, stheta, spsi = np.sin(euler[..., 0]), np.sin(euler[..., 1]), np.sin(euler[..., 2])
    R = np.empty(euler.shape[:-1] + (3, 3))
    R[..., 0, 0] = cpsi * ctheta
    R[..., 0, 1] = cpsi * stheta * sphi - spsi * cphi
    R[..., 0, 2] = cpsi * stheta * cphi + spsi * sphi
    R[..., 1, 0] = spsi * ctheta
    R[..., 1, 1] = spsi * stheta * sphi + cpsi * cphi
    R[..., 1, 2] = spsi * stheta * cphi - cpsi * sphi
    R[..., 2, 0] = -stheta
    R[..., 2, 1] = ctheta * sphi
    R[..., 2, 2] = ctheta * cphi
    return R


def euler_rate_matrix(euler: ArrayLike) -> NDArray[np.float64]:
    """``H(Sigma)`` with ``Sigma' = H Omega`` (controllers/README.md §1), ``(..., 3)`` -> ``(..., 3, 3)``."""
    euler = np.asarray(euler, dtype=float)
    cphi, sphi = np.cos(euler[..., 0]), np.sin(euler[..., 0])
    ctheta, ttheta = np.cos(euler[..., 1]), np.tan(euler[..., 1])
    H = np.zeros(euler.shape[:-1] + (3, 3))
    H[..., 0, 0] = 1.0
    H[..., 0, 1] = sphi * ttheta
    H[..., 0, 2] = cphi * ttheta
    H[..., 1, 1] = cphi
    H[..., 1, 2] = -sphi
    H[..., 2, 1] = sphi / ctheta
    H[..., 2, 2] = cphi / ctheta
    return H


def _as_agents(value: ArrayLike, n: int, shape: tuple[int, ...]) -> NDArray[np.float64]:
    """``value`` as ``(n, *shape)`` floats: ``value`` itself when it has that shape already (the
    common case: ``np.broadcast_to`` of it anyway cost a quarter of a step), else a broadcast view."""
    value = np.asarray(value, dtype=float)
    if value.shape == (n, *shape):
        return value
    return np.broadcast_to(value, (n, *shape))


def _cross(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Row-wise ``a x b`` of ``(N, 3)`` arrays: the products and differences of ``np.cross``, in its
    order (so the same bits), without its axis bookkeeping (~10x the arithmetic for N of a few)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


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
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    m = _as_agents(mass, n, ())
    J = _as_agents(inertia, n, (3,))
    F = _as_agents(thrust, n, ())
    tau = _as_agents(torque, n, (3,))
    v, euler, omega = x[:, 3:6], x[:, 6:9], x[:, 9:12]
    R = rotation_matrix(euler)

    accel = R[:, :, 2] * (F / m)[:, None]
    accel[:, 2] -= g
    tau_total = tau.copy()
    if dist_force is not None:
        accel += _as_agents(dist_force, n, (3,)) / m[:, None]
    if dist_torque is not None:
        # World torque seen in the body frame: R^T t_w.
        tau_total += np.einsum("nji,nj->ni", R, _as_agents(dist_torque, n, (3,)))

    xdot = np.empty_like(x)
    xdot[:, 0:3] = v
    xdot[:, 3:6] = accel
    xdot[:, 6:9] = np.einsum("nij,nj->ni", euler_rate_matrix(euler), omega)
    xdot[:, 9:12] = (tau_total - _cross(omega, J * omega)) / J
    return xdot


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
    **params,
) -> NDArray[np.float64]:
    """One classical RK4 step of :func:`dynamics` with every input held over ``[t, t+h)``.

    Thrust and ``torque`` are held in the body frame (they are actuator
    commands); ``dist_force`` and ``dist_torque`` are held in the world frame, as
    MuJoCo holds ``xfrc_applied`` over all four RK4 stages. ``params`` are the
    keyword-only physical parameters of :func:`dynamics`.
    """
    x = np.asarray(x, dtype=float)
    args = (thrust, torque, dist_force, dist_torque)
    k1 = dynamics(x, *args, **params)
    k2 = dynamics(x + 0.5 * h * k1, *args, **params)
    k3 = dynamics(x + 0.5 * h * k2, *args, **params)
    k4 = dynamics(x + h * k3, *args, **params)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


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
