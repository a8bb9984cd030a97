"""Test doubles shared by several test modules (and by tests/data/make_reference.py).

They use only the public controller protocol (``quavmj.controllers.interface``) and the public
disturbance API, so that they stay valid whatever the code behind them becomes.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

# First, before any test module imports mujoco: quavmj sets MUJOCO_GL=egl unless it is set, and MuJoCo
# fixes its GL backend at its first import (imported first, it takes GLFW, which needs a display).
import quavmj  # noqa: F401
from quavmj.outputs.rundir.lock import LOCK_NAME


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


# Scheduling under `pytest -n auto` (pyproject's addopts: --dist loadgroup --no-loadscope-reorder)
#
# On a cold kernel cache most of the quick set's time is numba compiling a few large loops and many
# small kernels. Two workers that start the same one at once compile it twice: the network loop did
# (17 s and 33 s here), and so did a file's kernels whenever both workers took tests of one file. So
# every test runs with the rest of its file on one worker (an xdist group per file), after the tests of
# the two compile groups below, which the two workers start with. A file (``pytestmark``) or a test
# declares its place in one: ``@pytest.mark.compile_group("baselines-then-network-loop", 3)``.
#
# * one worker compiles the paper loop, with the controller's `formation_step` inside, and then the
#   loops of the runs that host a stage in Python (segments without `formation_step`);
# * the other flies the two baseline harnesses (their own kernels only) and then the network loop.
#   By then `formation_step` is in the cache, and a loop whose process loaded `formation_step` from
#   the cache compiles in about two thirds of the time of one whose process compiled it (measured
#   here, one process after the other: the network loop 19 s against 31 s, the paper loop 15 s
#   against 26 s). Why, we did not find: recompiling `formation_step` or freezing the garbage
#   collector after its compile changed nothing.
#
# The other files, many of which fly the paper loop, start once it is in the cache.
COMPILE_GROUPS: tuple[str, ...] = ("paper-loop-then-python-hosted", "baselines-then-network-loop")


def pytest_configure(config):
    config.addinivalue_line("markers", "compile_group(name, place): start this test (or file) with the others of "
                                       "compile group `name` of tests/conftest.py, at `place` (a number) in it")


def _group(item) -> tuple[tuple[int, int], str]:
    """((rank, place), group) of a test: its compile group's rank and its place in it, else its file's
    group, after them."""
    mark = item.get_closest_marker("compile_group")
    if mark is not None:
        name, place = mark.args
        if name not in COMPILE_GROUPS:
            raise pytest.UsageError(f"{item.nodeid}: compile_group {name!r} is not one of conftest's {COMPILE_GROUPS}")
        return (COMPILE_GROUPS.index(name), int(place)), name
    path = item.nodeid.partition("::")[0]  # the path first: a parameter's id may hold a "/"
    return (len(COMPILE_GROUPS), 0), path.rsplit("/", 1)[-1]


def pytest_collection_modifyitems(config, items):
    groups = {item.nodeid: _group(item) for item in items}
    items.sort(key=lambda item: groups[item.nodeid][0])  # stable: collection order within a place
    for item in items:
        item.add_marker(pytest.mark.xdist_group(groups[item.nodeid][1]))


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


_HOLD_LOCK = textwrap.dedent("""
    import fcntl, os, sys, time
    fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    os.write(fd, f"{os.getpid()}\\n".encode())
    print("held", flush=True)
    time.sleep(600)
""")


class LockHolder:
    """Another process holding ``folder``'s run lock (``run_lock.LOCK_NAME``), as a running command does;
    ``with LockHolder(d) as pid:`` until the block ends."""

    def __init__(self, folder: Path):
        folder.mkdir(parents=True, exist_ok=True)
        self.proc = subprocess.Popen([sys.executable, "-c", _HOLD_LOCK, str(folder / LOCK_NAME)],
                                     stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout.readline().strip() == "held"

    def __enter__(self) -> int:
        return self.proc.pid

    def __exit__(self, *exc) -> None:
        self.proc.kill()
        self.proc.communicate()
