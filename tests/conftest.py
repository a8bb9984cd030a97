"""Test doubles shared by several test modules (and by tests/data/make_reference.py).

They use only the public controller protocol (``quavmj.controllers.interface``) and the public
disturbance API, so that they stay valid whatever the code behind them becomes.
"""

from __future__ import annotations

import numpy as np
import pytest

# First, before any test module imports mujoco: quavmj sets MUJOCO_GL=egl unless it is set, and MuJoCo
# fixes its GL backend at its first import (imported first, it takes GLFW, which needs a display).
import quavmj  # noqa: F401


class NoKernel:
    """A controller seen through the protocol only (no compiled kernel): drives the Python loop."""

    kernel = None
    kernel_args = ()

    def __init__(self, inner):
        self.inner = inner
        self.n, self.dt, self.period, self.loops = inner.n, inner.dt, inner.period, inner.loops
        self.signals, self.signal_layout, self.transmitted = inner.signals, inner.signal_layout, inner.transmitted

    def reset(self, t, obs, airframe, h):
        self.inner.reset(t, obs, airframe, h)

    def step(self, k, t, obs, thrust, torque):
        self.inner.step(k, t, obs, thrust, torque)

    def counts(self):
        return self.inner.counts()


class HoverPD:
    """A user's controller: PD on position and attitude, no observers. Only the protocol (v2):
    the airframe's mass and inertia come from ``reset``."""

    kernel = None
    kernel_args = ()
    loops = ()

    def __init__(self, n, offsets=None, period=None):
        self.n, self.period = n, period
        self.offsets = np.asarray(offsets, float)
        self.signals = np.zeros((n, 1))
        self.signal_layout = {"thrust_ratio": slice(0, 1)}
        self.transmitted = np.zeros((n, 0))
        self.calls = 0

    def reset(self, t, obs, airframe, h):
        self.m, self.J = airframe.mass[0], airframe.inertia[0]

    def step(self, k, t, obs, thrust, torque):
        e = obs.pos - (obs.leader_pos + self.offsets)
        a = -4.0 * e - 3.0 * obs.vel + [0.0, 0.0, 9.8]
        psi = obs.euler[:, 2]
        theta_d = np.arctan2(a[:, 0] * np.cos(psi) + a[:, 1] * np.sin(psi), a[:, 2])
        phi_d = np.arctan2(a[:, 0] * np.sin(psi) - a[:, 1] * np.cos(psi), a[:, 2])
        thrust[:] = self.m * a[:, 2] / (np.cos(obs.euler[:, 0]) * np.cos(obs.euler[:, 1]))
        err = obs.euler - np.stack([phi_d, theta_d, np.zeros(self.n)], axis=1)
        torque[:] = self.J * (-100.0 * err - 20.0 * obs.omega)
        self.signals[:, 0] = thrust / (self.m * 9.8)
        self.calls += 1


def _wobble(t, state):
    """A per-step disturbance that reads the state: a push against the vertical velocity."""
    d1 = np.zeros_like(state.pos)
    d1[:, 0] = 0.3 * np.sin(2.0 * t)
    d1[:, 2] = -0.5 * state.vel[:, 2]
    d2 = np.zeros_like(state.pos)
    d2[:, 2] = 0.2 * np.cos(3.0 * t)
    return d1, d2


# Factories of a scenario (for make_reference.py's cases)
def python_formation(sc):
    """The scenario's own controller, driven through the Python loop."""
    from quavmj.simulation.compose import build_controller

    return NoKernel(build_controller(sc))


def hover_pd(sc):
    return HoverPD(sc.n, offsets=sc.agents.offsets)


def wobble(sc):
    from quavmj.physics.disturbances import CustomDisturbance

    return CustomDisturbance(_wobble, name="wobble")


@pytest.fixture
def no_kernel():
    """``no_kernel(controller)``: the same controller without its compiled kernel."""
    return NoKernel
