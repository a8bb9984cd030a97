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

__all__ = ["read_state", "transmissions", "disturbances", "actuation", "log"]


@numba.njit(cache=True)
def read_state(k, w):
    """Positions, velocities, attitude (quaternion, R, ZYX Euler) and body rates of every agent."""
    b, mj, idx = w.buf, w.mj, w.idx
    read_state_kernel(mj.qpos, mj.qvel, idx.qpos_adr, idx.qvel_adr, b.pos, b.vel, b.quat, b.R, b.euler, b.omega)
    return 0


@numba.njit(cache=True)
def transmissions(k, w):
    """At a control step, count each loop's transmissions from the controller's flags (any controller)."""
    if k % w.control_every == 0:
        tr, sent = w.transmitted, w.sent
        for i in range(tr.shape[0]):
            for j in range(tr.shape[1]):
                if tr[i, j] > 0.5:
                    sent[i, j] += 1
    return 0


@numba.njit(cache=True)
def disturbances(k, w):
    """``D1``, ``D2`` of this step: the chunk's precomputed row, plus drag on the airspeed."""
    j = k - w.chunk.first[0]
    b, idx = w.buf, w.idx
    b.D1[:] = w.chunk.D1[j]
    b.D2[:] = w.chunk.D2[j]
    drag_kernel(b.vel, w.chunk.wind[j], idx.drag_lin, idx.drag_quad, idx.mass, b.D1)
    return 0


@numba.njit(cache=True)
def actuation(k, w):
    """Commands (clipped to the limits) and the disturbance wrench into MuJoCo's arrays."""
    b, mj, idx = w.buf, w.mj, w.idx
    apply_kernel(mj.ctrl, mj.xfrc_applied, mj.userdata, idx.body_id, idx.qvel_adr, idx.ctrl_adr, b.R, idx.mass,
                 idx.inertia, b.thrust, b.torque, idx.thrust_max, idx.torque_max, b.D1, b.D2, w.wrench_mode,
                 b.clipped)  # fmt: skip
    for i in range(b.clipped.shape[0]):
        if b.clipped[i]:
            w.sat_count[i] += 1
    return 0


@numba.njit(cache=True)
def log(k, w):
    """Every ``log_every``-th step: the state, commands, disturbances and controller signals."""
    if k % w.log_every == 0:
        r, b, lg = k // w.log_every, w.buf, w.log
        lg.pos[r] = b.pos
        lg.vel[r] = b.vel
        lg.quat[r] = b.quat
        lg.euler[r] = b.euler
        lg.omega[r] = b.omega
        lg.thrust[r] = b.thrust
        lg.torque[r] = b.torque
        lg.dist_true_p[r] = b.D1
        lg.dist_true_att[r] = b.D2
        lg.clipped[r] = b.clipped
        lg.signals[r] = w.signals
        lg.transmitted[r] = w.transmitted
    return 0
