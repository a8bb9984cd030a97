"""What the compiled baselines share: ``step`` through their kernel and ``counts``."""

from __future__ import annotations

import numpy as np
from numba import njit

from quavmj.controllers.interface import Observation

__all__ = ["KernelStep", "rotation_into"]


@njit(cache=True)
def rotation_into(euler, R):
    """R = R_z(ψ) R_y(θ) R_x(φ) (controllers/README.md §1) into ``R (N,3,3)``, for observations without R."""
    for i in range(euler.shape[0]):
        cf, sf = np.cos(euler[i, 0]), np.sin(euler[i, 0])
        ct, st = np.cos(euler[i, 1]), np.sin(euler[i, 1])
        cp, sp = np.cos(euler[i, 2]), np.sin(euler[i, 2])
        R[i, 0, 0] = cp * ct
        R[i, 0, 1] = cp * st * sf - sp * cf
        R[i, 0, 2] = cp * st * cf + sp * sf
        R[i, 1, 0] = sp * ct
        R[i, 1, 1] = sp * st * sf + cp * cf
        R[i, 1, 2] = sp * st * cf - cp * sf
        R[i, 2, 0] = -st
        R[i, 2, 1] = ct * sf
        R[i, 2, 2] = ct * cf


class KernelStep:
    """``step`` and ``counts`` of a baseline whose ``kernel`` does the work; the class provides
    ``kernel``, ``kernel_args`` (set by ``reset``), ``_state.counts`` and the fallbacks ``_R``,
    ``_quat``, ``_acc0`` for hand-built observations without R, quaternion or leader acceleration."""

    def step(self, k: int, t: float, obs: Observation, thrust: np.ndarray, torque: np.ndarray) -> None:
        """One call via the compiled kernel; writes ``thrust (N,)`` [N] and ``torque (N,3)`` [N·m]."""
        if not self.kernel_args:
            raise RuntimeError(f"{type(self).__name__}.step called before reset")
        R = obs.R
        if R is None:
            rotation_into(obs.euler, self._R)
            R = self._R
        quat = self._quat if obs.quat is None else obs.quat
        acc = self._acc0 if obs.leader_acc is None else obs.leader_acc
        self.kernel(k, t, obs.pos, obs.vel, quat, R, obs.euler, obs.omega, obs.leader_pos, obs.leader_vel,
                    acc, thrust, torque, self.signals, self.transmitted, *self.kernel_args)

    def counts(self) -> dict[str, np.ndarray]:
        """Transmissions since reset per agent: ``{"p": (N,), "att": (N,)}``."""
        c = self._state.counts
        return {"p": c[0].copy(), "att": c[1].copy()}
