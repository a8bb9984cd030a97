"""The policy's action in the place of the control stage: a controller (protocol v2) whose command is set
from outside between two control calls.

The environment writes the denormalised action into ``command`` and ``torque_command``; the control stage
copies them into the run's commands at every control step (``period``), and the pipeline holds them in
between, exactly as it holds any controller's outputs. Its kernel is compiled and cached, so a whole
``env.step`` (its ``k`` physics steps) is one call of compiled code.
"""

from __future__ import annotations

import numba
import numpy as np

from quavmj.controllers.interface import Airframe, NeighbourChannel, Observation

__all__ = ["ActionController", "hold_kernel"]


@numba.njit(cache=True)
def hold_kernel(k, t, pos, vel, quat, R, euler, omega, leader_pos, leader_vel, leader_acc, thrust, torque, signals,
                transmitted, command, torque_command):
    """The command the environment set (thrust ``(N,)`` or rotor thrusts ``(N, 4)``, torque ``(N, 3)``)."""
    thrust[...] = command
    torque[...] = torque_command


class ActionController:
    """Protocol v2 controller that commands what the environment's action says (see the module docstring).

    Args:
        n: agents.
        period: control period [s] (a multiple of the physics step).
        commands: ``"wrench"`` (collective thrust ``(N,)`` and body torques) or ``"rotors"`` (``(N, 4)``
            rotor thrusts).
        in_edges: ``(indptr, indices)``, the graph's in-neighbours (CSR, as ``LeaderGraph.csr``): the
            controller then has a neighbour channel, which the network stage fills with what each agent
            receives, and the environment observes those states (``quavmj.envs.spaces``).
    """

    loops: tuple[str, ...] = ()
    signal_layout: dict[str, slice] = {}

    def __init__(self, n: int, period: float, commands: str = "wrench",
                 in_edges: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.n, self.period, self.commands = n, float(period), commands
        self.command = np.zeros((n, 4)) if commands == "rotors" else np.zeros(n)
        self.torque_command = np.zeros((n, 3))
        self.signals = np.zeros((n, 0))
        self.transmitted = np.zeros((n, 0))
        self.kernel = hold_kernel
        self.kernel_args = (self.command, self.torque_command)
        self.airframe: Airframe | None = None
        if in_edges is not None:
            self.neighbour_channel = NeighbourChannel.for_edges(*in_edges)

    def reset(self, t: float, obs: Observation, airframe: Airframe, h: float) -> None:
        """Keep this episode's airframe and hold zero until the first action."""
        self.airframe = airframe
        self.command[...] = 0.0
        self.torque_command[...] = 0.0

    def step(self, k: int, t: float, obs: Observation, thrust: np.ndarray, torque: np.ndarray) -> None:
        """Apply the held action (Python path; the compiled loop runs ``hold_kernel`` on the same arrays)."""
        thrust[...] = self.command
        torque[...] = self.torque_command
