"""The compiled inner loops behind the ``attitude`` and ``velocity`` action types.

A policy commanding attitude or velocity sets a setpoint between two decisions; the loop tracks it
at the physics rate (the control stage calls the kernel every physics step, as a Crazyflie's
firmware tracks its attitude setpoints at 500 Hz-1 kHz between the radio's commands). Both loops
are the SE(3) baseline's attitude law (``controllers/baselines/se3_kernel.se3_attitude_law``, Lee's
geometric law with gains ``k_R = J ω_R²``, ``k_Ω = 2 ζ_R J ω_R``) fed with a desired thrust axis:

* ``attitude`` (roll φ, pitch θ, yaw rate r, collective thrust T): b₃d = R_d(ψ_d, θ, φ) e₃ with ZYX
  angles, ψ_d integrated from r at the physics rate (starting at the measured yaw); the thrust
  commanded is T itself (a Crazyflie's collective thrust setpoint), not projected on the body axis.
  R_d's b₁d is Lee's projection of the heading (ψ_d) onto the plane normal to b₃d: a roll or a pitch
  alone is tracked exactly as ZYX angles; both at once differ from ZYX at second order (2 mrad at
  (0.21, −0.1) rad).
* ``velocity`` (world-frame v_x, v_y, v_z, yaw rate r): the SE(3) position loop's velocity term,
  A/m = (k_v/m)(v_c − v) + g e₃ with k_v = 2 ζ_x m ω_x, its horizontal part clamped to the tilt
  limit (``|A_xy| ≤ tan(tilt_max) A_z``, the PID baseline's G1 guard), then F = A·(R e₃) as SE(3) has it.

With Ω_d = 0 (the SE(3) baseline's simplification) a yaw rate command is tracked with a lag of
``k_Ω/k_R = 2 ζ_R/ω_R`` (0.1 s at the defaults).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from quavmj.controllers.baselines.se3.kernel import (
    A_MIN_REL,
    C_WA,
    N_SIGNALS,
    SE3Record,
    se3_attitude_law,
)
from quavmj.controllers.interface import Airframe, NeighbourChannel, Observation
from quavmj.controllers.records import TriggerRecord
from quavmj.controllers.trigger import MODE_TIME

__all__ = ["OMEGA_R", "OMEGA_X", "ZETA_R", "ZETA_X", "TrackingController", "attitude_kernel", "velocity_kernel"]

#: The attitude loop's natural frequency [rad/s] and damping (the SE(3) baseline's defaults).
OMEGA_R, ZETA_R = 20.0, 1.0
#: The velocity loop's gain k_v/m = 2 ζ_x ω_x [1/s] (the SE(3) baseline's position-loop defaults).
OMEGA_X, ZETA_X = 4.0, 1.0


@numba.njit(cache=True)
def _yaw_step(i, first, euler, setpoint, psi, P, h):
    """ψ_d of agent i: the measured yaw on the first call, then integrated from the yaw-rate setpoint."""
    if first:
        psi[i] = euler[i, 2]
    else:
        psi[i] += setpoint[i, 2] * h
        if psi[i] > math.pi:
            psi[i] -= 2.0 * math.pi
        elif psi[i] < -math.pi:
            psi[i] += 2.0 * math.pi
    P.cpsi[i] = math.cos(psi[i])
    P.spsi[i] = math.sin(psi[i])


@numba.njit(cache=True)
def _torque_out(R, omega, P, u_p, thrust, torque, work):
    se3_attitude_law(R, omega, P, u_p, thrust, work)
    for i in range(R.shape[0]):
        for c in range(3):
            torque[i, c] = P.inertia[i, c] * work[i, C_WA + c]


@numba.njit(cache=True)
def attitude_kernel(k, t, pos, vel, quat, R, euler, omega, leader_pos, leader_vel, leader_acc, thrust, torque,
                    signals, transmitted, setpoint, P, psi, first, u_p, work, h, tilt_max):
    """Protocol v2 kernel: track ``setpoint (N, 4)`` = (φ, θ, r, T) (module docstring)."""
    f = first[0] != 0
    for i in range(pos.shape[0]):
        _yaw_step(i, f, euler, setpoint, psi, P, h)
        phi, theta = setpoint[i, 0], setpoint[i, 1]
        cf, sf, ct, st = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
        cp, sp = P.cpsi[i], P.spsi[i]
        u_p[i, 0] = cp * st * cf + sp * sf  # R_d e₃ of R_d = Rz(ψ) Ry(θ) Rx(φ)
        u_p[i, 1] = sp * st * cf - cp * sf
        u_p[i, 2] = ct * cf
    _torque_out(R, omega, P, u_p, thrust, torque, work)
    for i in range(pos.shape[0]):
        thrust[i] = setpoint[i, 3]
    first[0] = 0


@numba.njit(cache=True)
def velocity_kernel(k, t, pos, vel, quat, R, euler, omega, leader_pos, leader_vel, leader_acc, thrust, torque,
                    signals, transmitted, setpoint, P, psi, first, u_p, work, h, tilt_max):
    """Protocol v2 kernel: track ``setpoint (N, 4)`` = (v_x, v_y, v_z, r) (module docstring)."""
    f = first[0] != 0
    tan_max = math.tan(tilt_max)
    for i in range(pos.shape[0]):
        _yaw_step(i, f, euler, setpoint, psi, P, h)
        gain = P.kv[i, 0] / P.mass[i]
        ax = gain * (setpoint[i, 0] - vel[i, 0])
        ay = gain * (setpoint[i, 1] - vel[i, 1])
        az = max(gain * (setpoint[i, 2] - vel[i, 2]) + P.g, 0.1 * P.g)  # never command a downward thrust axis
        lim = tan_max * az
        axy = math.sqrt(ax * ax + ay * ay)
        if axy > lim:
            ax, ay = ax * lim / axy, ay * lim / axy
        u_p[i, 0], u_p[i, 1], u_p[i, 2] = ax, ay, az
    _torque_out(R, omega, P, u_p, thrust, torque, work)
    first[0] = 0


class TrackingController:
    """Protocol v2 controller whose setpoint the environment sets; a compiled loop tracks it every
    physics step (module docstring). ``kind``: ``"attitude"`` or ``"velocity"``; ``tilt_max`` [rad]
    clamps the velocity loop's thrust axis; ``in_edges`` as :class:`~quavmj.envs.actions.controller.ActionController`."""

    loops: tuple[str, ...] = ()
    signal_layout: dict[str, slice] = {}
    commands = "wrench"
    period = None  # every physics step

    def __init__(self, n: int, kind: str, tilt_max: float,
                 in_edges: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.n, self.kind, self.tilt_max = n, kind, float(tilt_max)
        self.setpoint = np.zeros((n, 4))
        self.signals = np.zeros((n, 0))
        self.transmitted = np.zeros((n, 0))
        self.kernel = attitude_kernel if kind == "attitude" else velocity_kernel
        self._psi, self._first = np.zeros(n), np.ones(1, np.int64)
        self._u_p, self._work = np.zeros((n, 3)), np.zeros((n, N_SIGNALS))
        self.kernel_args: tuple = ()
        if in_edges is not None:
            self.neighbour_channel = NeighbourChannel.for_edges(*in_edges)

    def reset(self, t: float, obs: Observation, airframe: Airframe, h: float) -> None:
        """The gains from this episode's mass and inertia (the SE(3) baseline's scaling)."""
        n = self.n
        mass = np.asarray(airframe.mass, float).copy()
        J = np.asarray(airframe.inertia, float).copy()
        g = float(airframe.gravity)
        z = np.zeros(n)
        trig = TriggerRecord.of(mode=MODE_TIME, chi=z.copy(), sigma1=z.copy(), sigma2=np.ones(n), alpha=z.copy(),
                                threshold=np.ones(n))
        m3 = mass[:, None] * np.ones((1, 3))
        self.record = SE3Record(
            mass=mass, inertia=J, g=g, kx=m3 * OMEGA_X ** 2, kv=2.0 * ZETA_X * m3 * OMEGA_X,
            kR=J * OMEGA_R ** 2, kW=2.0 * ZETA_R * J * OMEGA_R, cpsi=np.ones(n), spsi=np.zeros(n),
            offsets=np.zeros((n, 3)), indptr=np.zeros(n + 1, np.int64), indices=np.zeros(0, np.int64),
            weights=np.zeros(0), consensus=0.0, a_min=A_MIN_REL * g, trigger_p=trig, trigger_att=trig,
        )
        self.setpoint[...] = 0.0
        self._psi[...] = 0.0
        self._first[0] = 1
        self.kernel_args = (self.setpoint, self.record, self._psi, self._first, self._u_p, self._work, float(h),
                            self.tilt_max)

    def step(self, k: int, t: float, obs: Observation, thrust: np.ndarray, torque: np.ndarray) -> None:
        """One call of the compiled inner loop on the current setpoint (Python path, the same kernel the
        compiled loop runs)."""
        self.kernel(k, t, obs.pos, obs.vel, obs.quat, obs.R, obs.euler, obs.omega, obs.leader_pos, obs.leader_vel,
                    obs.leader_acc, thrust, torque, self.signals, self.transmitted, *self.kernel_args)
