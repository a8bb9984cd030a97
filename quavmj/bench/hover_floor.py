"""A stand-in controller for the physics-plus-I/O floor of ``quavmj bench`` row (b).

It commands the thrust in ``signals[:, 0]`` and no torque, through exactly the pipeline the real
controllers use (the compiled loop, every stage but the controller's work), so that row (b)
measures what a step costs around the controller.
"""

from __future__ import annotations

import numba
import numpy as np

from quavmj.controllers.interface import Observation

__all__ = ["hover_kernel", "HoverFloor"]


@numba.njit(cache=True)
def hover_kernel(k, t, pos, vel, quat, R, euler, omega, leader_pos, leader_vel, leader_acc, thrust, torque, signals,
                 transmitted):
    """Thrust ``signals[:, 0]``, torque 0 (no kernel arguments)."""
    thrust[:] = signals[:, 0]
    torque[:] = 0.0


class HoverFloor:
    """The controller protocol around :func:`hover_kernel`, for ``n`` agents of ``mass`` kg."""

    kernel = hover_kernel
    kernel_args = ()
    period = None
    loops = ()

    def __init__(self, n: int, dt: float, mass: float = 1.4, g: float = 9.8) -> None:
        self.n, self.dt = n, dt
        self.signals = np.full((n, 1), mass * g)
        self.signal_layout = {"hover_thrust": slice(0, 1)}
        self.transmitted = np.zeros((n, 0))

    def reset(self, t: float, obs: Observation, airframe=None, h=None) -> None:
        """Nothing to reset: the hover thrust is fixed at construction."""
        pass

    def step(self, k, t, obs, thrust, torque):
        """The kernel's Python path: hover thrust, zero torque."""
        hover_kernel(k, t, obs.pos, obs.vel, obs.quat, obs.R, obs.euler, obs.omega, obs.leader_pos, obs.leader_vel,
                     obs.leader_acc, thrust, torque, self.signals, self.transmitted)
