"""Attitude kinematics of README §1: R(Σ)e₃, H(Σ), H(Σ)⁻¹, H(Σ)ᵀ and the yaw wrap.

One agent at a time on ZYX Euler angles ``(φ, θ, ψ)`` (z-up), from their trig values computed
once per step, written out by component so that the fused kernel compiles with numba (no batched
matmul there). Only what the controller calls lives here: the matrix forms a test compares with
are the reference model's (``quavmj.physics.reference_model``), written independently.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "wrap_angle",
    "thrust_axis3",
    "h_apply3",
    "h_inv_apply3",
    "h_t_apply3",
]

# Rows of the per-step trig record (FormationState.trig): computed once per step by the attitude
# law and shared by every product below.
CPHI, SPHI, CTH, STH, TTH, CPSI, SPSI = 0, 1, 2, 3, 4, 5, 6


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
def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to (−π, π] (guard G4), elementwise (array or scalar)."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)
