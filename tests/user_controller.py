"""A user's controllers, defined outside quavmj (tests/config/test_controller_kinds.py names them by
``module:Class``): one in plain Python, one with a compiled kernel of its own signature."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np


@dataclass(frozen=True)
class GainParams:
    kp: float = 4.0  # 1/s²
    kd: float = 3.0  # 1/s
    k_att: float = 100.0  # 1/s²
    k_rate: float = 20.0  # 1/s

    def __post_init__(self):
        for name in ("kp", "kd", "k_att", "k_rate"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)}")


class Gains(NamedTuple):
    kp: float
    kd: float
    k_att: float
    k_rate: float


class Plant(NamedTuple):
    mass: np.ndarray
    inertia: np.ndarray
    offsets: np.ndarray
    g: float


@numba.njit(cache=True)
def pd_kernel(k, t, pos, vel, quat, R, euler, omega, leader_pos, leader_vel, leader_acc, thrust, torque, signals,
              transmitted, gains, plant, calls):
    """PD on position (world) and on ZYX attitude; three kernel arguments."""
    calls[0] += 1
    for i in range(pos.shape[0]):
        a = np.empty(3)
        for c in range(3):
            e = pos[i, c] - leader_pos[c] - plant.offsets[i, c]
            a[c] = leader_acc[c] - gains.kp * e - gains.kd * (vel[i, c] - leader_vel[c])
            signals[i, c] = e
        a[2] += plant.g
        psi = euler[i, 2]
        roll = np.arctan2(a[0] * np.sin(psi) - a[1] * np.cos(psi), a[2])
        pitch = np.arctan2(a[0] * np.cos(psi) + a[1] * np.sin(psi), a[2])
        thrust[i] = plant.mass[i] * a[2] / (np.cos(euler[i, 0]) * np.cos(euler[i, 1]))
        des = (roll, pitch, 0.0)
        for c in range(3):
            err = euler[i, c] - des[c]
            if c == 2:
                err = np.arctan2(np.sin(err), np.cos(err))
            torque[i, c] = plant.inertia[i, c] * (-gains.k_att * err - gains.k_rate * omega[i, c])
        transmitted[i, 0] = 1.0 if k % 50 == 0 else 0.0


class CompiledPD:
    """The kernel above behind the protocol; reports one loop ("cmd") sending every 50 steps."""

    Params = GainParams
    kernel = pd_kernel
    loops = ("cmd",)
    period = None

    def __init__(self, params, formation):
        self.params, self.offsets = params, np.ascontiguousarray(formation.offsets, dtype=float)
        self.n = len(self.offsets)
        self.signals, self.signal_layout = np.zeros((self.n, 3)), {"pd_err": slice(0, 3)}
        self.transmitted = np.zeros((self.n, 1))
        self.calls = np.zeros(1, np.int64)

    def reset(self, t, obs, airframe, h):
        p = self.params
        self.kernel_args = (Gains(p.kp, p.kd, p.k_att, p.k_rate),
                            Plant(airframe.mass.copy(), airframe.inertia.copy(), self.offsets, airframe.gravity),
                            self.calls)

    def step(self, k, t, obs, thrust, torque):
        pd_kernel(k, t, obs.pos, obs.vel, obs.quat, obs.R, obs.euler, obs.omega, obs.leader_pos, obs.leader_vel,
                  obs.leader_acc, thrust, torque, self.signals, self.transmitted, *self.kernel_args)


class PythonPD(CompiledPD):
    """The same controller with no kernel: the runner calls ``step`` from Python."""

    kernel = None
    kernel_args = ()

    def reset(self, t, obs, airframe, h):
        super().reset(t, obs, airframe, h)
        self._args = self.kernel_args
        self.kernel_args = ()

    def step(self, k, t, obs, thrust, torque):
        pd_kernel(k, t, obs.pos, obs.vel, obs.quat, obs.R, obs.euler, obs.omega, obs.leader_pos, obs.leader_vel,
                  obs.leader_acc, thrust, torque, self.signals, self.transmitted, *self._args)


class NoParams:
    def reset(self, t, obs, airframe, h):
        pass

    def step(self, k, t, obs, thrust, torque):
        pass


class DiesOnce(PythonPD):
    """PythonPD whose worker process dies at its first reset (the file named by ``QUAVMJ_DIE_ONCE``
    marks that it has): a sweep or study must retry the run on a new worker and write it once."""

    def reset(self, t, obs, airframe, h):
        import os

        marker = os.environ.get("QUAVMJ_DIE_ONCE")
        if marker and not os.path.exists(marker):
            open(marker, "w").close()
            os._exit(3)
        super().reset(t, obs, airframe, h)


class SleepsAtReset(PythonPD):
    """PythonPD whose reset waits ``QUAVMJ_SLEEP_S`` seconds (default 0): a worker busy for a long
    time, as one compiling a pipeline variant is, for the tests that stop a study meanwhile."""

    def reset(self, t, obs, airframe, h):
        import os
        import time

        time.sleep(float(os.environ.get("QUAVMJ_SLEEP_S", "0")))
        super().reset(t, obs, airframe, h)
