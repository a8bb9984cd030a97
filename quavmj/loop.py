"""The per-step pipeline of spec section 11, compiled.

One call of :func:`run_chunk` advances the closed loop over steps
``[k0, k1)``: read state -> check the envelope -> controller kernel ->
disturbances -> actuation and ``xfrc_applied`` -> log -> ``mj_step``. Every
piece is an ``njit`` kernel of its own module (``state``, ``actuation``, the
controller); this module only orders them. The runner calls it in chunks so
that it can draw a progress bar, refill the precomputed disturbance and
leader arrays, and react to Ctrl-C between chunks.

:func:`python_step` is the same sequence for one step, driven from Python: it
serves controllers without a compiled kernel and disturbances that can only
be evaluated per step (a user's callable), and it is the reference the
compiled path is tested against.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from quavmj.actuation import apply_kernel
from quavmj.controllers.formation import formation_step
from quavmj.state import read_state_kernel

__all__ = ["PlantIndex", "Buffers", "Log", "Envelope", "run_chunk", "run_chunk_builtin", "hover_kernel", "log_row", "check_envelope"]

# Divergence codes returned by run_chunk (0 = ran to k1).
OK, NONFINITE, OUTSIDE = 0, 1, 2
QUANTITIES = ("position", "velocity", "attitude", "body rate")


class PlantIndex(NamedTuple):
    """Where each agent lives in MuJoCo's arrays, and its physical limits."""

    qpos_adr: np.ndarray  # (N,) int
    qvel_adr: np.ndarray  # (N,) int
    body_id: np.ndarray  # (N,) int
    ctrl_adr: np.ndarray  # (N,) int, thrust; torques follow
    mass: np.ndarray  # (N,)
    inertia: np.ndarray  # (N,3)
    thrust_max: np.ndarray  # (N,)
    torque_max: np.ndarray  # (N,3)
    offsets: np.ndarray  # (N,3) formation offsets chi_i, for the envelope check
    drag_lin: np.ndarray  # (N,3) N s/m
    drag_quad: np.ndarray  # (N,3) N s^2/m^2


class Buffers(NamedTuple):
    """Preallocated per-step arrays (one set per run)."""

    pos: np.ndarray
    vel: np.ndarray
    quat: np.ndarray
    R: np.ndarray
    euler: np.ndarray
    omega: np.ndarray
    thrust: np.ndarray  # (N,) commanded
    torque: np.ndarray  # (N,3) commanded
    D1: np.ndarray  # (N,3) applied this step
    D2: np.ndarray
    clipped: np.ndarray  # (N,) bool


class Log(NamedTuple):
    """Logged rows; row r holds step ``r * log_every``."""

    pos: np.ndarray  # (T,N,3)
    vel: np.ndarray
    quat: np.ndarray  # (T,N,4)
    euler: np.ndarray
    omega: np.ndarray
    thrust: np.ndarray  # (T,N)
    torque: np.ndarray  # (T,N,3)
    dist_true_p: np.ndarray  # (T,N,3)
    dist_true_att: np.ndarray
    clipped: np.ndarray  # (T,N) bool
    signals: np.ndarray  # (T,N,S) controller signals


class Envelope(NamedTuple):
    """Plausibility limits; leaving them means the simulation has diverged."""

    max_distance: float  # m from the agent's formation reference
    max_speed: float  # m/s
    max_tilt: float  # rad, |roll| and |pitch|
    max_rate: float  # rad/s


@numba.njit(cache=True)
def check_envelope(buf, leader_pos, offsets, env):
    """(code, agent, quantity) of the first implausible value, code 0 if none."""
    n = buf.pos.shape[0]
    for i in range(n):
        for a in range(3):
            if not (np.isfinite(buf.pos[i, a]) and np.isfinite(buf.vel[i, a])):
                return NONFINITE, i, 0 if not np.isfinite(buf.pos[i, a]) else 1
            if not (np.isfinite(buf.euler[i, a]) and np.isfinite(buf.omega[i, a])):
                return NONFINITE, i, 2 if not np.isfinite(buf.euler[i, a]) else 3
            if abs(buf.pos[i, a] - leader_pos[a] - offsets[i, a]) > env.max_distance:
                return OUTSIDE, i, 0
            if abs(buf.vel[i, a]) > env.max_speed:
                return OUTSIDE, i, 1
            if abs(buf.omega[i, a]) > env.max_rate:
                return OUTSIDE, i, 3
        if abs(buf.euler[i, 0]) > env.max_tilt or abs(buf.euler[i, 1]) > env.max_tilt:
            return OUTSIDE, i, 2
    return OK, -1, -1


@numba.njit(cache=True)
def add_drag(D1, vel, wind, mass, c_lin, c_quad):
    """``D1 += -(c1 v_rel + c2 |v_rel| v_rel) / m`` with ``v_rel = v - w`` (quavmj.disturbances)."""
    n = vel.shape[0]
    for i in range(n):
        rx, ry, rz = vel[i, 0] - wind[i, 0], vel[i, 1] - wind[i, 1], vel[i, 2] - wind[i, 2]
        speed = np.sqrt(rx * rx + ry * ry + rz * rz)
        D1[i, 0] -= (c_lin[i, 0] * rx + c_quad[i, 0] * speed * rx) / mass[i]
        D1[i, 1] -= (c_lin[i, 1] * ry + c_quad[i, 1] * speed * ry) / mass[i]
        D1[i, 2] -= (c_lin[i, 2] * rz + c_quad[i, 2] * speed * rz) / mass[i]


@numba.njit(cache=True)
def log_row(log, r, buf, signals):
    log.pos[r] = buf.pos
    log.vel[r] = buf.vel
    log.quat[r] = buf.quat
    log.euler[r] = buf.euler
    log.omega[r] = buf.omega
    log.thrust[r] = buf.thrust
    log.torque[r] = buf.torque
    log.dist_true_p[r] = buf.D1
    log.dist_true_att[r] = buf.D2
    log.clipped[r] = buf.clipped
    log.signals[r] = signals


@numba.njit(cache=True)
def before_control(k, qpos, qvel, idx, buf, leader_pos, env):
    """Spec 11 step 1 and the envelope check: (code, agent, quantity)."""
    read_state_kernel(qpos, qvel, idx.qpos_adr, idx.qvel_adr, buf.pos, buf.vel, buf.quat, buf.R, buf.euler, buf.omega)
    return check_envelope(buf, leader_pos[k], idx.offsets, env)


@numba.njit(cache=True)
def after_control(k, j, ctrl, xfrc, userdata, idx, buf, D1_time, D2_time, wind, wrench_mode, signals, log, log_every,
                  sat_count):  # fmt: skip
    """Spec 11 step 10: disturbances (precomputed row ``j`` + drag), actuation, log row."""
    buf.D1[:] = D1_time[j]
    buf.D2[:] = D2_time[j]
    add_drag(buf.D1, buf.vel, wind[j], idx.mass, idx.drag_lin, idx.drag_quad)
    apply_kernel(ctrl, xfrc, userdata, idx.body_id, idx.qvel_adr, idx.ctrl_adr, buf.R, idx.mass, idx.inertia,
                 buf.thrust, buf.torque, idx.thrust_max, idx.torque_max, buf.D1, buf.D2, wrench_mode,
                 buf.clipped)  # fmt: skip
    for i in range(buf.clipped.shape[0]):
        if buf.clipped[i]:
            sat_count[i] += 1
    if k % log_every == 0:
        log_row(log, k // log_every, buf, signals)


#: Built-in kernels of :func:`run_chunk_builtin`.
FORMATION, HOVER = 0, 1


@numba.njit(cache=True)
def hover_kernel(k, t, pos, vel, euler, omega, leader_pos, leader_vel, thrust, torque, signals, kparams, kstate):
    """A stand-in 'controller' commanding the thrust in ``signals[:, 0]`` and no torque: the
    physics-plus-I/O floor of ``quavmj bench`` row (b), through exactly the loop the real
    controller uses. (It reads nothing from ``kparams``/``kstate``, so it type-checks beside the
    formation kernel in :func:`run_chunk_builtin` whatever their types.)"""
    thrust[:] = signals[:, 0]
    torque[:] = 0.0


@numba.njit(cache=True, nogil=True)
def run_chunk_builtin(
    which, k0, k1, kc, h, mj_step, m_ptr, d_ptr, qpos, qvel, ctrl, xfrc, userdata, idx, buf,
    leader_pos, leader_vel, D1_time, D2_time, wind, wrench_mode,
    kparams, kstate, signals, log, log_every, env, sat_count,
):  # fmt: skip
    """Steps ``[k0, k1)`` with a built-in kernel (``FORMATION`` or ``HOVER``); chunk arrays are
    indexed from ``kc``.

    Returns ``(k, code, agent, quantity)``: ``k = k1`` and ``code = 0`` when the chunk ran
    through, else the step at which the state left the envelope. ``sat_count (N,)``
    accumulates the steps on which an agent's command was clipped. The kernels are globals
    here, not arguments: a dispatcher passed as a value is a "dynamic global" to numba,
    which then refuses to cache the loop (a 20-60 s compile at every start).
    """
    for k in range(k0, k1):
        code, agent, what = before_control(k, qpos, qvel, idx, buf, leader_pos, env)
        if code != OK:
            return k, code, agent, what
        if which == FORMATION:
            formation_step(k, k * h, buf.pos, buf.vel, buf.euler, buf.omega, leader_pos[k], leader_vel[k],
                           buf.thrust, buf.torque, signals, kparams, kstate)  # fmt: skip
        else:
            hover_kernel(k, k * h, buf.pos, buf.vel, buf.euler, buf.omega, leader_pos[k], leader_vel[k],
                         buf.thrust, buf.torque, signals, kparams, kstate)  # fmt: skip
        after_control(k, k - kc, ctrl, xfrc, userdata, idx, buf, D1_time, D2_time, wind, wrench_mode, signals, log,
                      log_every, sat_count)  # fmt: skip
        mj_step(m_ptr, d_ptr)
    return k1, OK, -1, -1


@numba.njit(nogil=True)
def run_chunk(
    k0, k1, kc, h, mj_step, m_ptr, d_ptr, qpos, qvel, ctrl, xfrc, userdata, idx, buf,
    leader_pos, leader_vel, D1_time, D2_time, wind, wrench_mode,
    kernel, kparams, kstate, signals, log, log_every, env, sat_count,
):  # fmt: skip
    """:func:`run_chunk_builtin` for any other compiled controller ``kernel`` (compiled per process)."""
    for k in range(k0, k1):
        code, agent, what = before_control(k, qpos, qvel, idx, buf, leader_pos, env)
        if code != OK:
            return k, code, agent, what
        kernel(k, k * h, buf.pos, buf.vel, buf.euler, buf.omega, leader_pos[k], leader_vel[k],
               buf.thrust, buf.torque, signals, kparams, kstate)  # fmt: skip
        after_control(k, k - kc, ctrl, xfrc, userdata, idx, buf, D1_time, D2_time, wind, wrench_mode, signals, log,
                      log_every, sat_count)  # fmt: skip
        mj_step(m_ptr, d_ptr)
    return k1, OK, -1, -1
