"""Thrust and desired attitude from the held thrust-acceleration vector u_p: eq. (52) in the
z-up frame with guards G1 (tilt clamp) and G2 (minimum vertical demand), README §7.

:func:`extraction_stage` is the stage of the compiled controller (README §11 step 7);
:func:`extract1` its equation for one agent.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quavmj.controllers.rows import EXT
from quavmj.controllers.signals import C_F, C_SD

__all__ = ["extraction_stage", "extract1"]


@njit(cache=True)
def extract1(u0, u1, u2, c, s, mass, u3_min, tilt_max, tilt_clamp):
    """(52) with G1, G2 for one agent, given c = cos ψ_d, s = sin ψ_d: ``(F, φ_d, θ_d)``.

    u₃' = max(u₃, u3_min) (G2); θ_d = atan((u₁c + u₂s)/u₃'); φ_d = atan((u₁s − u₂c)cosθ_d/u₃');
    both clipped to ±tilt_max if ``tilt_clamp`` (G1); F = m u₃'/(cosφ_d cosθ_d) > 0. With no
    guard active, (F/m)R(Σ_d)e₃ = u exactly.
    """
    u3 = np.maximum(u2, u3_min)
    theta = np.arctan((u0 * c + u1 * s) / u3)
    cth = np.cos(theta)
    phi = np.arctan((u0 * s - u1 * c) * cth / u3)
    if tilt_clamp:
        th_c = np.minimum(np.maximum(theta, -tilt_max), tilt_max)
        if th_c != theta:  # clamped: cos θ_d changes (otherwise reuse it)
            theta = th_c
            cth = np.cos(theta)
        phi = np.minimum(np.maximum(phi, -tilt_max), tilt_max)
    return mass * u3 / (np.cos(phi) * cth), phi, theta


@njit(cache=True, inline="always")  # inlined into formation_step: no call per stage
def extraction_stage(X, u_p, thrust, signals):
    """F and Σ_d = (φ_d, θ_d, ψ_d) of every agent from its held u_p ``(N,3)``: F into ``thrust (N,)``
    and the thrust column, Σ_d into the sigma_d columns of ``signals``. ``X`` is the
    :class:`~quavmj.controllers.records.ExtractionRecord`."""
    q = X.params
    last_psi = np.nan
    cpsi = spsi = 0.0
    for i in range(u_p.shape[0]):
        psi_d = q[EXT.psi_d, i]
        if psi_d != last_psi:  # agents usually share ψ_d: reuse its cos/sin
            cpsi, spsi, last_psi = np.cos(psi_d), np.sin(psi_d), psi_d
        F, phi_d, theta_d = extract1(u_p[i, 0], u_p[i, 1], u_p[i, 2], cpsi, spsi, q[EXT.mass, i], q[EXT.u3_min, i],
                                     q[EXT.tilt_max, i], X.tilt_clamp)
        thrust[i] = F
        signals[i, C_F] = F
        signals[i, C_SD] = phi_d
        signals[i, C_SD + 1] = theta_d
        signals[i, C_SD + 2] = psi_d
