"""Four rotors: allocation, the mixer that inverts it, the rotor lag, the wrench the rotors produce.

Pure kernels (numpy in, numpy out; numba-compiled, no allocation), for all agents at once where a
stage calls them. Units: thrust [N], torque [N m], positions [m], time constants [s].

Geometry. Rotor ``r`` sits at ``p_r = (x_r, y_r, z_r)`` in the body frame (from the COM) and pushes
``f_r`` along body +z. Its force produces the moment ``p_r x f_r e3 = (y_r f_r, -x_r f_r, 0)`` (so
the arm's moment comes from the geometry, not from a hand-written torque; ``z_r`` drops out) and
its drag torque yaws the body by ``spin_r k_tau f_r``::

    [F, tau_x, tau_y, tau_z]^T = A f,   A = [[1 ...], [y_r ...], [-x_r ...], [spin_r k_tau ...]]

Mixer. The command ``u = (F, tau)`` maps to ``f = A^-1 u`` when that is inside ``[0, f_max]`` for
every rotor. When it is not, the command is saturated in this priority (the order of PX4's and
the Crazyflie firmware's mixers: attitude before heading):

1. the collective thrust is clamped to what the rotors can give with zero torque;
2. roll and pitch torque are scaled by the largest ``s`` in [0, 1] that keeps every rotor feasible
   (their direction is kept);
3. yaw torque likewise, by the largest ``t`` in [0, 1] on what is left.

So a command whose only infeasible part is its yaw keeps its roll/pitch torque exactly.

Lag. Each rotor's thrust follows its command through a first-order lag, ``df/dt = (c - f) / tau``,
with ``tau = tau_up`` when the command is above the thrust and ``tau_down`` below (drone-models'
asymmetric spin-up/spin-down). With the command held over a step of length h the solution is
exact: ``f(t+h) = c + (f - c) e^{-h/tau}``, and the force applied over the step is its exact mean,
``c + (f - c) (tau/h)(1 - e^{-h/tau})``: the impulse over the step is the true one, and ``tau = 0``
gives the command itself (the ideal airframe).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["allocation_matrix", "lag_coefficients", "mix", "lag_step", "rotor_wrench"]

#: Feasibility slack of the mixer [N]: a rotor within it of a limit counts as at the limit.
EPS = 1e-12


def allocation_matrix(positions: np.ndarray, spin: np.ndarray, k_tau: float) -> np.ndarray:
    """``A (4,4)``: ``[F, tau_x, tau_y, tau_z] = A f`` for rotor thrusts ``f (4,)`` (module docstring)."""
    p = np.asarray(positions, dtype=float)
    return np.array([np.ones(4), p[:, 1], -p[:, 0], np.asarray(spin, dtype=float) * k_tau])


def lag_coefficients(tau: float, h: float) -> tuple[float, float]:
    """``(decay, mean)`` of the exact lag over one step h: ``f(t+h) = c + (f-c) decay`` and the
    step's mean thrust ``c + (f-c) mean``; ``tau = 0`` gives ``(0, 0)``."""
    if tau <= 0.0:
        return 0.0, 0.0
    decay = math.exp(-h / tau)
    return decay, (tau / h) * (1.0 - decay)


@numba.njit(cache=True, inline="always")
def _largest_step(work, base, direction, f_max, scale_max):
    """The largest s in [0, scale_max] with ``work[base] + s work[direction]`` in [0, f_max] for all 4 rotors."""
    s = scale_max
    for r in range(4):
        d = work[direction, r]
        if d > 0.0:
            s = min(s, (f_max - work[base, r]) / d)
        elif d < 0.0:
            s = min(s, work[base, r] / -d)
    return max(s, 0.0)


# The kernels index whole (N, ...) arrays with the agent i: a per-agent view (``f[i]``) costs a
# reference-count pair each in compiled code, several times per agent and step.
@numba.njit(cache=True, inline="always")
def mix(F, tx, ty, tz, Ainv, f_max, f, i, work) -> bool:
    """Agent i's rotor thrusts ``f[i] (4,)`` (written) for the command ``(F, tx, ty, tz)``; True if saturated.

    ``Ainv (N,4,4)`` holds ``A^-1`` of each agent, ``f_max`` is agent i's per-rotor limit [N],
    ``f (N,4)``, ``work (3,4)`` scratch space. A non-finite command is treated as zero and reported
    as saturated (never passed on).
    """
    sat = False
    if not (math.isfinite(F) and math.isfinite(tx) and math.isfinite(ty) and math.isfinite(tz)):
        F, tx, ty, tz, sat = 0.0, 0.0, 0.0, 0.0, True
    inside = True
    for r in range(4):
        v = Ainv[i, r, 0] * F + Ainv[i, r, 1] * tx + Ainv[i, r, 2] * ty + Ainv[i, r, 3] * tz
        f[i, r] = v
        if not (-EPS <= v <= f_max + EPS):
            inside = False
    if inside:
        for r in range(4):
            f[i, r] = min(max(f[i, r], 0.0), f_max)
        return sat
    # rows of work: 0 the base, 1 the direction being scaled, 2 the yaw direction
    # 1. collective thrust: the largest F' in [0, F] (or 0) with A^-1 (F', 0, 0, 0) feasible
    for r in range(4):
        work[0, r] = 0.0
        work[1, r] = Ainv[i, r, 0]
    Fc = _largest_step(work, 0, 1, f_max, max(F, 0.0))
    for r in range(4):
        work[0, r] = Ainv[i, r, 0] * Fc
        work[1, r] = Ainv[i, r, 1] * tx + Ainv[i, r, 2] * ty
        work[2, r] = Ainv[i, r, 3] * tz
    # 2. roll and pitch, direction kept; 3. yaw on what is left
    s = _largest_step(work, 0, 1, f_max, 1.0)
    for r in range(4):
        work[0, r] += s * work[1, r]
    t = _largest_step(work, 0, 2, f_max, 1.0)
    for r in range(4):
        f[i, r] = min(max(work[0, r] + t * work[2, r], 0.0), f_max)
    return True


@numba.njit(cache=True, inline="always")
def lag_step(cmd, f, coef, applied, i):
    """One step of agent i's four rotors' lag: ``f[i]`` advances to the end of the step (in place),
    ``applied[i]`` gets the step's mean thrust. ``coef (N,4)``: decay and mean factor spinning up,
    then spinning down (:func:`lag_coefficients`); ``cmd``, ``f``, ``applied`` ``(N,4)``."""
    for r in range(4):
        c, x = cmd[i, r], f[i, r]
        if c >= x:
            decay, mean = coef[i, 0], coef[i, 1]
        else:
            decay, mean = coef[i, 2], coef[i, 3]
        applied[i, r] = c + (x - c) * mean
        f[i, r] = c + (x - c) * decay


@numba.njit(cache=True, inline="always")
def rotor_wrench(A, thrusts, i):
    """``(F, tau_x, tau_y, tau_z)`` of agent i's rotor thrusts ``thrusts[i] (4,)``: the rows of ``A[i]``."""
    F = A[i, 0, 0] * thrusts[i, 0] + A[i, 0, 1] * thrusts[i, 1] + A[i, 0, 2] * thrusts[i, 2] + A[i, 0, 3] * thrusts[i, 3]
    tx = A[i, 1, 0] * thrusts[i, 0] + A[i, 1, 1] * thrusts[i, 1] + A[i, 1, 2] * thrusts[i, 2] + A[i, 1, 3] * thrusts[i, 3]
    ty = A[i, 2, 0] * thrusts[i, 0] + A[i, 2, 1] * thrusts[i, 1] + A[i, 2, 2] * thrusts[i, 2] + A[i, 2, 3] * thrusts[i, 3]
    tz = A[i, 3, 0] * thrusts[i, 0] + A[i, 3, 1] * thrusts[i, 1] + A[i, 3, 2] * thrusts[i, 2] + A[i, 3, 3] * thrusts[i, 3]
    return F, tx, ty, tz
