"""Vectorised state read-out of all agents (controllers/README.md §1, "MuJoCo state").

``read_state`` fills a preallocated :class:`PlantState` from ``data.qpos``/``data.qvel`` with one
compiled kernel. The rotation matrix is computed from the quaternion in ``qpos``, never taken from
``data.xmat``, which after ``mj_step`` describes the state before the step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

__all__ = ["PlantState", "read_state", "read_state_kernel"]


@dataclass(eq=False)
class PlantState:
    """The state of N agents, agent axis first; arrays are preallocated and overwritten in place.

    Attributes:
        pos: ``(N,3)`` world COM position [m].
        vel: ``(N,3)`` world velocity [m/s] (free-joint ``qvel[0:3]``).
        quat: ``(N,4)`` body-to-world quaternion (w, x, y, z), normalised.
        R: ``(N,3,3)`` body-to-world rotation ``R = Rz(psi) Ry(theta) Rx(phi)``.
        euler: ``(N,3)`` ZYX Euler angles (phi, theta, psi) [rad].
        omega: ``(N,3)`` body-frame angular velocity (p, q, r) [rad/s] (free-joint ``qvel[3:6]``).
    """

    pos: NDArray[np.float64]
    vel: NDArray[np.float64]
    quat: NDArray[np.float64]
    R: NDArray[np.float64]
    euler: NDArray[np.float64]
    omega: NDArray[np.float64]

    @classmethod
    def empty(cls, n: int) -> PlantState:
        """A state of ``n`` agents at the origin, level and at rest, to be overwritten by :func:`read_state`."""
        return cls(
            pos=np.zeros((n, 3)),
            vel=np.zeros((n, 3)),
            quat=np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
            R=np.tile(np.eye(3), (n, 1, 1)),
            euler=np.zeros((n, 3)),
            omega=np.zeros((n, 3)),
        )

    @property
    def n(self) -> int:
        """Number of agents N."""
        return self.pos.shape[0]


@numba.njit(cache=True)
def read_state_kernel(qpos, qvel, qpos_adr, qvel_adr, pos, vel, quat, R, euler, omega) -> None:
    """Free-joint ``qpos``/``qvel`` of every agent -> the PlantState arrays (written in place).

    Euler angles by the controllers/README.md §1 formulas::

        phi = atan2(2(wx + yz), 1 - 2(x^2 + y^2))
        theta = asin(2(wy - zx))        argument clipped to [-1, 1]
        psi = atan2(2(wz + xy), 1 - 2(y^2 + z^2))

    The clip only matters at |theta| = pi/2 (gimbal lock), where rounding can push the argument
    just past 1 and asin would return NaN; the quaternion is normalised first for the same reason.
    """
    for i in range(qpos_adr.shape[0]):
        a = qpos_adr[i]
        b = qvel_adr[i]
        pos[i, 0] = qpos[a]
        pos[i, 1] = qpos[a + 1]
        pos[i, 2] = qpos[a + 2]
        w, x, y, z = qpos[a + 3], qpos[a + 4], qpos[a + 5], qpos[a + 6]
        s = 1.0 / np.sqrt(w * w + x * x + y * y + z * z)
        w *= s
        x *= s
        y *= s
        z *= s
        quat[i, 0] = w
        quat[i, 1] = x
        quat[i, 2] = y
        quat[i, 3] = z
        R[i, 0, 0] = 1.0 - 2.0 * (y * y + z * z)
        R[i, 0, 1] = 2.0 * (x * y - w * z)
        R[i, 0, 2] = 2.0 * (x * z + w * y)
        R[i, 1, 0] = 2.0 * (x * y + w * z)
        R[i, 1, 1] = 1.0 - 2.0 * (x * x + z * z)
        R[i, 1, 2] = 2.0 * (y * z - w * x)
        R[i, 2, 0] = 2.0 * (x * z - w * y)
        R[i, 2, 1] = 2.0 * (y * z + w * x)
        R[i, 2, 2] = 1.0 - 2.0 * (x * x + y * y)
        euler[i, 0] = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
        euler[i, 1] = np.arcsin(min(1.0, max(-1.0, 2.0 * (w * y - z * x))))
        euler[i, 2] = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        vel[i, 0] = qvel[b]
        vel[i, 1] = qvel[b + 1]
        vel[i, 2] = qvel[b + 2]
        omega[i, 0] = qvel[b + 3]
        omega[i, 1] = qvel[b + 4]
        omega[i, 2] = qvel[b + 5]


def read_state(scene, state: PlantState) -> None:
    """Fill ``state`` from ``scene.data`` (current ``qpos``/``qvel``), in place."""
    read_state_kernel(
        scene.data.qpos,
        scene.data.qvel,
        scene.qpos_adr,
        scene.qvel_adr,
        state.pos,
        state.vel,
        state.quat,
        state.R,
        state.euler,
        state.omega,
    )
