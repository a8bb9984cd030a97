"""The ideal airframe with a command lag (``airframe.command_lag`` > 0): the actuation stage's variant.

The commanded collective thrust and each body torque (as received: ``rx_*``) reach the body through
one first-order lag ``dy/dt = (c - y) / tau`` with ``tau = airframe.command_lag``, the same exact
solution over a step as the rotors' lag (:func:`quavmj.physics.rotors.lag_coefficients`): the state
after the step is ``c + (y - c) e^{-h/tau}`` and the wrench applied over the step is its exact mean.
Like the rotors, the lag starts at the first step's command (a quad that starts in the air does not
first fall). The lagged wrench is then clipped to the limits exactly as the ideal airframe clips a
command (a convex mix of commands within the limits stays within them, so a clip means the lagged
output itself reached a limit).

Why: an actuator-lag axis for every controller apart from rotor saturation (the rotor-lag axis uses
the ``paper`` rotor preset, which the paper's controller saturates at every ``tau_m``). Off (0, the
default) the stage is not in the loop: ``stages.actuation`` runs as before, bit for bit.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from quavmj.physics.actuation import apply_kernel
from quavmj.physics.rotors import lag_coefficients

__all__ = ["LagState", "make", "actuation", "series", "summary"]


class LagState(NamedTuple):
    """The command lag's exact per-step coefficients, its state and the lagged wrench that acts over the step."""

    decay: float  # e^{-h/tau}
    mean: float  # (tau/h)(1 - e^{-h/tau})
    y_thrust: np.ndarray  # (N,) the lag's state at the end of the step (NaN: before the first step)
    y_torque: np.ndarray  # (N,3)
    out_thrust: np.ndarray  # (N,) the mean over the step, what acts
    out_torque: np.ndarray  # (N,3)


def make(run) -> LagState:
    """The stage's state from ``airframe.command_lag``; the lag state is NaN until the first step takes the
    first command."""
    sc = run.sc
    n = sc.n
    decay, mean = lag_coefficients(float(sc.airframe.command_lag), sc.physics.timestep)
    return LagState(decay, mean, np.full(n, np.nan), np.full((n, 3), np.nan), np.zeros(n), np.zeros((n, 3)))


@numba.njit(cache=True, inline="always")
def actuation(k, w, st):
    """The received commands through the lag, then as :func:`quavmj.simulation.stages.core.actuation`."""
    # inlined into the loop: hands the kernel only the fields it uses (a call with all of ``w`` copies it)
    return _lag_kernel(w.ctrl, w.xfrc_applied, w.userdata, w.body_id, w.qvel_adr, w.ctrl_adr, w.R, w.mass,
                       w.inertia, w.rx_thrust, w.rx_torque, w.thrust_max, w.torque_max, w.D1, w.D2, w.wrench_mode,
                       w.clipped, w.sat_count, st)


# Called, not inlined: compiled once (cached) and shared by every loop that enables it (pipeline.py, "Compile time")
@numba.njit(cache=True)
def _lag_kernel(ctrl, xfrc, userdata, body_id, dof_adr, ctrl_adr, R, mass, inertia, rx_thrust, rx_torque,
                thrust_max, torque_max, D1, D2, wrench_mode, clipped, sat_count, st):
    """The work of :func:`actuation`, on the fields of ``w`` it hands over."""
    d, mu = st.decay, st.mean
    yF, yT, oF, oT = st.y_thrust, st.y_torque, st.out_thrust, st.out_torque
    for i in range(yF.shape[0]):
        c = rx_thrust[i]
        if not np.isfinite(yF[i]):  # first step: the lag starts at the first command
            yF[i] = c
            for j in range(3):
                yT[i, j] = rx_torque[i, j]
        oF[i] = c + (yF[i] - c) * mu
        yF[i] = c + (yF[i] - c) * d
        for j in range(3):
            c = rx_torque[i, j]
            oT[i, j] = c + (yT[i, j] - c) * mu
            yT[i, j] = c + (yT[i, j] - c) * d
    apply_kernel(ctrl, xfrc, userdata, body_id, dof_adr, ctrl_adr, R, mass, inertia, oF, oT, thrust_max,
                 torque_max, D1, D2, wrench_mode, clipped)
    for i in range(clipped.shape[0]):
        if clipped[i]:
            sat_count[i] += 1
    return 0


def series(run, st: LagState, r0: int, r1: int) -> dict:
    """No arrays of its own in ``timeseries.npz``: the lag reports only its time constant (:func:`summary`)."""
    return {}


def summary(run, st: LagState, k_end: int) -> tuple[dict, list[dict]]:
    """The lag's time constant in summary.json's ``airframe``."""
    return {"airframe": {"model": "ideal", "command_lag_s": float(run.sc.airframe.command_lag)}}, [{} for _ in range(run.sc.n)]
