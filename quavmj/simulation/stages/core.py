"""The testbed's stages of one step, each ``stage(k, w)`` on the run's :class:`StepData`.

Each is a thin adapter: it hands the fields of ``w`` to a pure physics kernel (state read-out,
drag, actuation: ``quavmj.physics``) or writes the log. Their order is declared once, in
``quavmj.simulation.pipeline``; nothing here calls another stage.
"""

from __future__ import annotations

import numba

from quavmj.physics.actuation import apply_kernel
from quavmj.physics.state import read_state_kernel
from quavmj.physics.wind import drag_kernel

__all__ = ["read_state", "transmissions", "disturbances", "actuation", "log", "copy_into"]


@numba.njit(cache=True)
def copy_into(dst, src):
    """``dst[...] = src`` for two arrays of one shape, as a call: compiled once per array type and
    cached, where the same assignment inlined into the generated loop is compiled again in every loop
    (pipeline.py, "Compile time"). An element loop, not ``dst[...] = src``: the slice assignment
    brings numba's broadcasting error (a formatted message, ~100 kB of LLVM IR) into every loop."""
    if dst.shape != src.shape:
        raise ValueError("copy_into: the arrays' shapes differ")
    d, s = dst.reshape(dst.size), src.reshape(src.size)
    for i in range(d.size):
        d[i] = s[i]


# Inlined into the generated loop: a call would copy the whole StepData each time.
@numba.njit(cache=True, inline="always")
def read_state(k, w):
    """Positions, velocities, attitude (quaternion, R, ZYX Euler) and body rates of every agent."""
    read_state_kernel(w.qpos, w.qvel, w.qpos_adr, w.qvel_adr, w.pos, w.vel, w.quat, w.R, w.euler, w.omega)
    return 0


@numba.njit(cache=True, inline="always")
def transmissions(k, w):
    """At a control step, count each loop's transmissions from the controller's flags (any controller)."""
    if k % w.control_every == 0:
        tr, sent = w.transmitted, w.sent
        for i in range(tr.shape[0]):
            for j in range(tr.shape[1]):
                if tr[i, j] > 0.5:
                    sent[i, j] += 1
    return 0


@numba.njit(cache=True, inline="always")
def disturbances(k, w):
    """``D1``, ``D2`` of this step: the chunk's precomputed row, plus drag on the airspeed."""
    j = k - w.chunk_first[0]
    D1 = w.D1
    copy_into(D1, w.chunk_D1[j])
    copy_into(w.D2, w.chunk_D2[j])
    drag_kernel(w.vel, w.chunk_wind[j], w.drag_lin, w.drag_quad, w.mass, D1)
    return 0


@numba.njit(cache=True, inline="always")
def actuation(k, w):
    """The commands as received (``rx_*``, clipped to the limits) and the disturbance wrench into MuJoCo's arrays."""
    clipped, sat = w.clipped, w.sat_count
    apply_kernel(w.ctrl, w.xfrc_applied, w.userdata, w.body_id, w.qvel_adr, w.ctrl_adr, w.R, w.mass, w.inertia,
                 w.rx_thrust, w.rx_torque, w.thrust_max, w.torque_max, w.D1, w.D2, w.wrench_mode, clipped)
    for i in range(clipped.shape[0]):
        if clipped[i]:
            sat[i] += 1
    return 0


@numba.njit(cache=True, inline="always")
def log(k, w):
    """Every ``log_every``-th step: the state, commands, disturbances and controller signals."""
    if k % w.log_every == 0:
        r = k // w.log_every
        copy_into(w.log_pos[r], w.pos)
        copy_into(w.log_vel[r], w.vel)
        copy_into(w.log_quat[r], w.quat)
        copy_into(w.log_euler[r], w.euler)
        copy_into(w.log_omega[r], w.omega)
        copy_into(w.log_thrust[r], w.thrust)
        copy_into(w.log_torque[r], w.torque)
        copy_into(w.log_dist_true_p[r], w.D1)
        copy_into(w.log_dist_true_att[r], w.D2)
        copy_into(w.log_clipped[r], w.clipped)
        copy_into(w.log_signals[r], w.signals)
        copy_into(w.log_transmitted[r], w.transmitted)
    return 0
