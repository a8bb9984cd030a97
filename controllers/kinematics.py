"""Attitude kinematics of README §1: R(Σ), H(Σ), H(Σ)⁻¹ and the yaw wrap.

Everything acts on ``(N, 3)`` Euler angles ``(φ, θ, ψ)`` (ZYX, z-up) and is written out by
component so that the per-step kernel compiles with numba (no batched matmul there).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "euler_trig",
    "thrust_axis",
    "rotation_matrix",
    "euler_rate_matrix",
    "euler_rate_matrix_inv",
    "h_apply",
    "h_inv_apply",
    "h_t_apply",
    "wrap_angle",
    "thrust_axis3",
    "h_apply3",
    "h_inv_apply3",
    "h_t_apply3",
]

# Trig rows of ``euler_trig`` (computed once per step and shared by every product below).
CPHI, SPHI, CTH, STH, TTH, CPSI, SPSI = 0, 1, 2, 3, 4, 5, 6


# Scalar forms (one agent, trig values as scalars): what the fused kernel calls. The array
# forms below loop over them so both compute the same floating-point operations.

@njit(cache=True)
def thrust_axis3(cphi, sphi, cth, sth, cpsi, spsi):
    """R(Σ)e₃ for one agent (README §1), as a 3-tuple."""
    return (cpsi * sth * cphi + spsi * sphi, spsi * sth * cphi - cpsi * sphi, cth * cphi)


@njit(cache=True)
def h_apply3(cphi, sphi, cth, tth, w0, w1, w2):
    """H(Σ) w for one agent (Σ̇ = H Ω of eq. 1), as a 3-tuple."""
    return (w0 + sphi * tth * w1 + cphi * tth * w2, cphi * w1 - sphi * w2,
            (sphi * w1 + cphi * w2) / cth)


@njit(cache=True)
def h_inv_apply3(cphi, sphi, cth, sth, w0, w1, w2):
    """H(Σ)⁻¹ w for one agent (eq. 57, observer innovation), as a 3-tuple."""
    return (w0 - sth * w2, cphi * w1 + sphi * cth * w2, -sphi * w1 + cphi * cth * w2)


@njit(cache=True)
def h_t_apply3(cphi, sphi, cth, tth, w0, w1, w2):
    """H(Σ)ᵀ w for one agent (the HᵀH e_Θ2 term of eq. 65), as a 3-tuple."""
    return (w0, sphi * tth * w0 + cphi * w1 + sphi / cth * w2,
            cphi * tth * w0 - sphi * w1 + cphi / cth * w2)


@njit(cache=True)
def thrust_axis(tr: np.ndarray) -> np.ndarray:
    """Third column of R(Σ) (README §1): world direction of body +z, ``(N, 3)``, from ``euler_trig``."""
    out = np.empty((tr.shape[1], 3))
    for i in range(tr.shape[1]):
        out[i, 0], out[i, 1], out[i, 2] = thrust_axis3(tr[CPHI, i], tr[SPHI, i], tr[CTH, i],
                                                       tr[STH, i], tr[CPSI, i], tr[SPSI, i])
    return out


@njit(cache=True)
def rotation_matrix(euler: np.ndarray) -> np.ndarray:
    """R = R_z(ψ) R_y(θ) R_x(φ), body → world (README §1), ``(N, 3)`` → ``(N, 3, 3)``."""
    n = euler.shape[0]
    cphi, sphi = np.cos(euler[:, 0]), np.sin(euler[:, 0])
    cth, sth = np.cos(euler[:, 1]), np.sin(euler[:, 1])
    cpsi, spsi = np.cos(euler[:, 2]), np.sin(euler[:, 2])
    R = np.empty((n, 3, 3))
    R[:, 0, 0] = cpsi * cth
    R[:, 0, 1] = cpsi * sth * sphi - spsi * cphi
    R[:, 0, 2] = cpsi * sth * cphi + spsi * sphi
    R[:, 1, 0] = spsi * cth
    R[:, 1, 1] = spsi * sth * sphi + cpsi * cphi
    R[:, 1, 2] = spsi * sth * cphi - cpsi * sphi
    R[:, 2, 0] = -sth
    R[:, 2, 1] = cth * sphi
    R[:, 2, 2] = cth * cphi
    return R


@njit(cache=True)
def euler_rate_matrix(euler: np.ndarray) -> np.ndarray:
    """H(Σ) with Σ̇ = H Ω (README §1), ``(N, 3, 3)``; used by tests and diagnostics."""
    n = euler.shape[0]
    cphi, sphi = np.cos(euler[:, 0]), np.sin(euler[:, 0])
    cth, tth = np.cos(euler[:, 1]), np.tan(euler[:, 1])
    H = np.zeros((n, 3, 3))
    H[:, 0, 0] = 1.0
    H[:, 0, 1] = sphi * tth
    H[:, 0, 2] = cphi * tth
    H[:, 1, 1] = cphi
    H[:, 1, 2] = -sphi
    H[:, 2, 1] = sphi / cth
    H[:, 2, 2] = cphi / cth
    return H


@njit(cache=True)
def euler_rate_matrix_inv(euler: np.ndarray) -> np.ndarray:
    """H(Σ)⁻¹ (README §1), ``(N, 3, 3)``."""
    n = euler.shape[0]
    cphi, sphi = np.cos(euler[:, 0]), np.sin(euler[:, 0])
    cth, sth = np.cos(euler[:, 1]), np.sin(euler[:, 1])
    Hi = np.zeros((n, 3, 3))
    Hi[:, 0, 0] = 1.0
    Hi[:, 0, 2] = -sth
    Hi[:, 1, 1] = cphi
    Hi[:, 1, 2] = sphi * cth
    Hi[:, 2, 1] = -sphi
    Hi[:, 2, 2] = cphi * cth
    return Hi


@njit(cache=True)
def euler_trig(euler: np.ndarray) -> np.ndarray:
    """``(7, N)`` rows cφ, sφ, cθ, sθ, tθ, cψ, sψ: the per-step trig of Σ, computed once."""
    tr = np.empty((7, euler.shape[0]))
    for i in range(euler.shape[0]):
        tr[CPHI, i] = np.cos(euler[i, 0])
        tr[SPHI, i] = np.sin(euler[i, 0])
        tr[CTH, i] = np.cos(euler[i, 1])
        tr[STH, i] = np.sin(euler[i, 1])
        tr[TTH, i] = tr[STH, i] / tr[CTH, i]
        tr[CPSI, i] = np.cos(euler[i, 2])
        tr[SPSI, i] = np.sin(euler[i, 2])
    return tr


@njit(cache=True)
def h_apply(tr: np.ndarray, w: np.ndarray) -> np.ndarray:
    """H(Σ) w per agent (the Σ̇ = H Ω map of eq. 1), from ``tr = euler_trig(Σ)``."""
    out = np.empty_like(w)
    for i in range(w.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = h_apply3(tr[CPHI, i], tr[SPHI, i], tr[CTH, i],
                                                   tr[TTH, i], w[i, 0], w[i, 1], w[i, 2])
    return out


@njit(cache=True)
def h_inv_apply(tr: np.ndarray, w: np.ndarray) -> np.ndarray:
    """H(Σ)⁻¹ w per agent (eq. 57 and the attitude-observer innovation, correction #16 in README §13)."""
    out = np.empty_like(w)
    for i in range(w.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = h_inv_apply3(tr[CPHI, i], tr[SPHI, i], tr[CTH, i],
                                                       tr[STH, i], w[i, 0], w[i, 1], w[i, 2])
    return out


@njit(cache=True)
def h_t_apply(tr: np.ndarray, w: np.ndarray) -> np.ndarray:
    """H(Σ)ᵀ w per agent (the HᵀH e_Θ2 term of eq. 65)."""
    out = np.empty_like(w)
    for i in range(w.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = h_t_apply3(tr[CPHI, i], tr[SPHI, i], tr[CTH, i],
                                                     tr[TTH, i], w[i, 0], w[i, 1], w[i, 2])
    return out


@njit(cache=True)
def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to (−π, π] (guard G4), elementwise (array or scalar)."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)
