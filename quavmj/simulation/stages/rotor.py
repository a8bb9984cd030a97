"""The actuation stage of a rotor airframe (``airframe.model = "rotors"``).

Replaces the ideal actuation stage (same name in :data:`~quavmj.simulation.pipeline.PIPELINE`,
selected by ``when``): the received command ``(rx_thrust, rx_torque)`` goes through the mixer to
four rotor commands (or the controller commands the rotors itself: ``commands = "rotors"`` in
protocol v2, see controllers/interface.py), each rotor's thrust follows its command through the lag,
and the wrench of the rotors' mean thrusts over the step (their forces at the rotor positions and
their drag torques, quavmj.physics.rotors) reaches MuJoCo through the same kernel as the ideal
airframe's commands. Nothing is clipped there: the rotors' wrench is feasible by construction.

This module is also the stage's report (``Stage.report``): ``rotor_cmd`` and ``rotor_thrust``
``(T, N, 4)``, the achieved ``thrust_achieved (T, N)`` and ``torque_achieved (T, N, 3)`` in the npz
(``thrust``/``torque`` stay the commanded ones), per agent the saturated steps of each rotor in the
summary.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from quavmj.physics.actuation import apply_kernel
from quavmj.physics.rotors import EPS, lag_coefficients, lag_step, mix, rotor_wrench
from quavmj.simulation.envelope import BAD_COMMAND, THRUST
from quavmj.simulation.memory import log_zeros

__all__ = ["RotorState", "make", "actuation", "series", "summary"]


class RotorState(NamedTuple):
    """The rotor airframe's state: the mixer, the rotors' limits and lag, this step's rotor commands and
    thrusts and the resulting wrench, saturation counts."""

    A: np.ndarray  # (N,4,4) allocation
    Ainv: np.ndarray  # (N,4,4)
    f_max: np.ndarray  # (N,) N per rotor
    coef: np.ndarray  # (N,4) lag: decay and mean factor up, then down
    direct: bool  # the controller commands the rotors (w.rotor_cmd), not (F, tau)
    cmd: np.ndarray  # (N,4) N, the rotor commands of this step
    applied: np.ndarray  # (N,4) N, each rotor's mean thrust over this step
    F: np.ndarray  # (N,) N, the rotors' collective thrust
    tau: np.ndarray  # (N,3) N m, the rotors' body torque
    no_limit_F: np.ndarray  # (N,) inf: the apply kernel clips nothing
    no_limit_tau: np.ndarray  # (N,3) inf
    unclipped: np.ndarray  # (N,) bool, the apply kernel's (always false) flags
    work: np.ndarray  # (3,4) mixer scratch
    sat_steps: np.ndarray  # (N,4) int64, steps on which each rotor was held at a limit
    log_cmd: np.ndarray  # (T,N,4)
    log_thrust: np.ndarray  # (T,N,4) mean thrust over the logged step
    log_F: np.ndarray  # (T,N) N, the rotors' collective thrust over the logged step (achieved)
    log_tau: np.ndarray  # (T,N,3) N m, their body torque (achieved)


def make(run) -> RotorState:
    """The rotors of every agent, from the scenario's preset. The lag starts at the first step's
    command (a quad that starts in the air does not first fall while its rotors spin up)."""
    sc, w = run.sc, run.w
    n, h = sc.n, sc.physics.timestep
    rotors = sc.airframe.rotors()
    A = np.ascontiguousarray(np.broadcast_to(rotors.A, (n, 4, 4)))
    Ainv = np.ascontiguousarray(np.broadcast_to(np.linalg.inv(rotors.A), (n, 4, 4)))
    coef = np.array([*lag_coefficients(rotors.tau_up, h), *lag_coefficients(rotors.tau_down, h)])
    rows = w.log_pos.shape[0]
    st = RotorState(
        A=A, Ainv=Ainv, f_max=np.full(n, rotors.f_max), coef=np.ascontiguousarray(np.broadcast_to(coef, (n, 4))),
        direct=getattr(run.controller, "commands", "wrench") == "rotors",
        cmd=np.zeros((n, 4)), applied=np.zeros((n, 4)), F=np.zeros(n), tau=np.zeros((n, 3)),
        no_limit_F=np.full(n, np.inf), no_limit_tau=np.full((n, 3), np.inf), unclipped=np.zeros(n, np.bool_),
        work=np.zeros((3, 4)), sat_steps=np.zeros((n, 4), np.int64),
        log_cmd=log_zeros((rows, n, 4)), log_thrust=log_zeros((rows, n, 4)), log_F=log_zeros((rows, n)),
        log_tau=log_zeros((rows, n, 3)),
    )
    return st


@numba.njit(cache=True, inline="always")
def actuation(k, w, st):
    """Mixer (or the controller's rotor commands), rotor lag, the rotors' wrench into MuJoCo."""
    # inlined into the loop: hands the kernel only the fields it uses (a call with all of ``w`` copies it)
    return _actuation_kernel(k, w.log_every, w.rotor_cmd, w.rotor_f, w.rx_thrust, w.rx_torque, w.thrust, w.torque,
                             w.clipped, w.sat_count, w.stop, w.ctrl, w.xfrc_applied, w.userdata, w.body_id,
                             w.qvel_adr, w.ctrl_adr, w.R, w.mass, w.inertia, w.D1, w.D2, w.wrench_mode, st)


# Called, not inlined: compiled once (cached) and shared by every loop that enables it (pipeline.py, "Compile time")
@numba.njit(cache=True)
def _actuation_kernel(k, log_every, rotor_cmd, f, rx_thrust, rx_torque, thrust, torque, clipped, sat_count,
                      stop, ctrl, xfrc_applied, userdata, body_id, qvel_adr, ctrl_adr, R, mass, inertia, D1, D2,
                      wrench_mode, st):
    """The work of :func:`actuation`, on the fields of ``w`` it hands over."""
    # every array taken out of its tuple once (each take is a reference-count pair in compiled code)
    A, Ainv, f_max, coef, cmd, applied, Fs, tau, work = st.A, st.Ainv, st.f_max, st.coef, st.cmd, st.applied, \
        st.F, st.tau, st.work
    sat_steps = st.sat_steps
    n = Fs.shape[0]
    for i in range(n):
        fm = f_max[i]
        if st.direct:  # the controller's four rotor thrusts, clipped to [0, f_max] (flagged)
            sat = False
            for r in range(4):
                c = rotor_cmd[i, r]
                if not np.isfinite(c):
                    stop[0], stop[1] = i, THRUST
                    return BAD_COMMAND
                if c < 0.0 or c > fm:
                    sat = True
                cmd[i, r] = min(max(c, 0.0), fm)
            F, tx, ty, tz = rotor_wrench(A, cmd, i)
            thrust[i] = F  # the commanded wrench, for the log
            torque[i, 0], torque[i, 1], torque[i, 2] = tx, ty, tz
        else:
            sat = mix(rx_thrust[i], rx_torque[i, 0], rx_torque[i, 1], rx_torque[i, 2], Ainv, fm, cmd, i, work)
        if not np.isfinite(f[i, 0]):  # first step: the rotors are already at their first command
            for r in range(4):
                f[i, r] = cmd[i, r]
        lag_step(cmd, f, coef, applied, i)  # f: the lag's state, each rotor's thrust at the end of the step
        F, tx, ty, tz = rotor_wrench(A, applied, i)
        Fs[i] = F
        tau[i, 0], tau[i, 1], tau[i, 2] = tx, ty, tz
        clipped[i] = sat
        if sat:
            sat_count[i] += 1
            for r in range(4):
                if cmd[i, r] <= EPS or cmd[i, r] >= fm - EPS:
                    sat_steps[i, r] += 1
    apply_kernel(ctrl, xfrc_applied, userdata, body_id, qvel_adr, ctrl_adr, R, mass, inertia,
                 Fs, tau, st.no_limit_F, st.no_limit_tau, D1, D2, wrench_mode, st.unclipped)
    if k % log_every == 0:
        row = k // log_every
        st.log_cmd[row] = cmd
        st.log_thrust[row] = applied
        st.log_F[row] = Fs
        st.log_tau[row] = tau
    return 0


def series(run, st: RotorState, r0: int, r1: int) -> dict[str, np.ndarray]:
    """The stage's ``timeseries.npz`` arrays for log rows ``[r0, r1)``: rotor commands and thrusts, the
    achieved wrench."""
    return {"rotor_cmd": st.log_cmd[r0:r1], "rotor_thrust": st.log_thrust[r0:r1],
            "thrust_achieved": st.log_F[r0:r1], "torque_achieved": st.log_tau[r0:r1]}


def summary(run, st: RotorState, k_end: int) -> tuple[dict, list[dict]]:
    """The airframe's preset and limits for ``summary.json``, and each agent's steps with a rotor held at a
    limit."""
    rotors = run.sc.airframe.rotors()
    run_level = {"airframe": {"model": "rotors", "preset": rotors.name, "tau_up_s": rotors.tau_up,
                              "tau_down_s": rotors.tau_down, "f_max_N": rotors.f_max,
                              "commands": "rotors" if st.direct else "wrench"}}
    return run_level, [{"rotor_saturated_steps": st.sat_steps[i].tolist()} for i in range(st.F.shape[0])]
