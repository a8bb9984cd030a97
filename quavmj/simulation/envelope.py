"""The plausibility envelope: the stage that stops a run whose simulation has diverged.

A state that becomes non-finite, or leaves generous bounds on distance from its formation
reference, speed, tilt and body rate (``[safety]`` of the scenario), stops the run at that step
with a message naming the time, the agent and the quantity; what was computed before is kept.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["OK", "NONFINITE", "OUTSIDE", "BAD_COMMAND", "CONTROLLER_ERROR", "QUANTITIES", "check_envelope",
           "envelope_stage", "commands_stage", "divergence_message"]

#: Stop codes of a stage (0 = go on).
OK, NONFINITE, OUTSIDE, BAD_COMMAND, CONTROLLER_ERROR = 0, 1, 2, 3, 4
QUANTITIES = ("position", "velocity", "attitude", "body rate", "thrust", "torque")
THRUST, TORQUE = QUANTITIES.index("thrust"), QUANTITIES.index("torque")


@numba.njit(cache=True)
def check_envelope(pos, vel, euler, omega, leader_pos, offsets, env):
    """(code, agent, quantity) of the first implausible value, code 0 if none."""
    n = pos.shape[0]
    for i in range(n):
        for a in range(3):
            if not (np.isfinite(pos[i, a]) and np.isfinite(vel[i, a])):
                return NONFINITE, i, 0 if not np.isfinite(pos[i, a]) else 1
            if not (np.isfinite(euler[i, a]) and np.isfinite(omega[i, a])):
                return NONFINITE, i, 2 if not np.isfinite(euler[i, a]) else 3
            if abs(pos[i, a] - leader_pos[a] - offsets[i, a]) > env.max_distance:
                return OUTSIDE, i, 0
            if abs(vel[i, a]) > env.max_speed:
                return OUTSIDE, i, 1
            if abs(omega[i, a]) > env.max_rate:
                return OUTSIDE, i, 3
        if abs(euler[i, 0]) > env.max_tilt or abs(euler[i, 1]) > env.max_tilt:
            return OUTSIDE, i, 2
    return OK, -1, -1


@numba.njit(cache=True, inline="always")
def envelope_stage(k, w):
    """Stage: check the state just read; a nonzero code stops the run, ``w.stop`` says where."""
    code, agent, what = check_envelope(w.pos, w.vel, w.euler, w.omega, w.leader_pos[k], w.offsets, w.env)
    w.stop[0] = agent
    w.stop[1] = what
    return code


@numba.njit(cache=True, inline="always")
def commands_stage(k, w):
    """Stage: a controller's command that is not a finite number stops the run (never reaches MuJoCo)."""
    thrust, torque = w.thrust, w.torque
    for i in range(thrust.shape[0]):
        if not np.isfinite(thrust[i]):
            w.stop[0], w.stop[1] = i, THRUST
            return BAD_COMMAND
        for c in range(3):
            if not np.isfinite(torque[i, c]):
                w.stop[0], w.stop[1] = i, TORQUE
                return BAD_COMMAND
    return OK


def divergence_message(k: int, code: int, agent: int, what: int, h: float, controller: str = "") -> str:
    """The one-line failure of a diverged run (``Result.message``): the time, the agent and the quantity
    that was non-finite or implausible, or the controller whose command was."""
    if code == BAD_COMMAND:
        return f"diverged at t = {k * h:.3f} s: controller {controller} commanded a non-finite {QUANTITIES[what]} for agent {agent}"
    kind = "became non-finite" if code == NONFINITE else "left the plausibility envelope"
    return f"diverged at t = {k * h:.3f} s: agent {agent} {QUANTITIES[what]} {kind}"
