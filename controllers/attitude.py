"""Attitude loop (README §8): attitude error and virtual rate (57) with G3, and the corrected
angular-acceleration law (65) with the robust term (66).

:func:`attitude_law` is the stage the compiled controller runs (README §11 step 8); the scalar
functions below are its equations on one agent and axis.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quavmj.controllers.barrier import barrier_scalar
from quavmj.controllers.filters import filter_rate
from quavmj.controllers.kinematics import (
    CPHI,
    CPSI,
    CTH,
    SPHI,
    SPSI,
    STH,
    TTH,
    h_apply3,
    h_inv_apply3,
    h_t_apply3,
    wrap_angle,
)
from quavmj.controllers.rows import ATT, Z
from quavmj.controllers.signals import C_AA1, C_AA2, C_EA1, C_EA2, C_M3, C_M4, C_SD, C_WA

__all__ = ["attitude_law", "attitude_error1", "virtual_rate_pre1", "gyro_term3", "angular_acceleration1"]


@njit(cache=True)
def attitude_error1(euler_c, sigma_d_c, c):
    """e_Θ1 = Σ − Σ_d on axis ``c``, yaw (c = 2) wrapped (G4)."""
    e = euler_c - sigma_d_c
    return wrap_angle(e) if c == 2 else e


@njit(cache=True)
def virtual_rate_pre1(e, sigma_d, s_dot, a_lo, a_hi, a_lo_dot, a_hi_dot, k3, beta3, delta_k,
                      delta_c, delta_d, clip):
    """The bracket of (57) on one axis, −(k₃+k̄₃)e_Θ1 + ς̇_Θ1 − 3μ₃ (before H⁻¹), and margin₃;
    widths k_a3 = π̄^{Θ1} − Σ_d, k_b3 = Σ_d − π̲^{Θ1}."""
    _, kbar, _, _, mu, margin = barrier_scalar(
        e, a_hi - sigma_d, sigma_d - a_lo, a_hi_dot - s_dot, s_dot - a_lo_dot, beta3, delta_k,
        delta_c, delta_d, clip)
    return -(k3 + kbar) * e + s_dot - 3.0 * mu, margin


@njit(cache=True)
def gyro_term3(w0, w1, w2, j0, j1, j2):
    """f_Θ = −J⁻¹(Ω × JΩ) for one agent with diagonal J, as a 3-tuple."""
    jw0, jw1, jw2 = j0 * w0, j1 * w1, j2 * w2
    return (-(w1 * jw2 - w2 * jw1) / j0, -(w2 * jw0 - w0 * jw2) / j1,
            -(w0 * jw1 - w1 * jw0) / j2)


@njit(cache=True)
def angular_acceleration1(e2, hth_e, a1, s_dot, r_lo, r_hi, r_lo_dot, r_hi_dot, f_theta, d_hat,
                          k4, beta3, beta4, delta_k, delta_c, delta_d, clip, chibar, rho, sign):
    """(65) corrected and (66) on one axis, given e_Θ2 and (HᵀH e_Θ2) on that axis:
    α_Θ2 = −(k₄+k̄₄)e_Θ2 + ς̇_Θ2 − f_Θ − D̂_Θ + sign·(3μ₄ + (β₃/2)N₄⁻¹(HᵀH e_Θ2)),
    ω_Θ = α_Θ2 − χ̄_Θ tanh(χ̄_Θ e_Θ2/ρ_Θ) [rad/s²]; ``sign`` = −1 (corrected) or +1 (literal).
    Returns ``(α_Θ2, ω_Θ, margin₄)``."""
    _, kbar, n_inv, _, mu, margin = barrier_scalar(
        e2, r_hi - a1, a1 - r_lo, r_hi_dot - s_dot, s_dot - r_lo_dot, beta4, delta_k, delta_c,
        delta_d, clip)
    a2 = -(k4 + kbar) * e2 + s_dot - f_theta - d_hat + sign * (3.0 * mu + 0.5 * beta3 * n_inv * hth_e)
    return a2, a2 - chibar * np.tanh(chibar * e2 / rho), margin


@njit(cache=True, inline="always")  # inlined into formation_step: no call per stage
def attitude_law(first, euler, omega, A, inertia, ref_clip, clip, sign, S, signals):
    """README §11 step 8 for every agent: trig(Σ_k) (kept in ``S.trig``), e_Θ1 and the virtual rate
    α_Θ1 = H⁻¹[…] of (57) clipped to ref_clip·[π̲^{Θ2}, π̄^{Θ2}] (G3), e_Θ2 = Ω − α_Θ1, f_Θ (kept
    in row f_att of ``S.z``), α_Θ2 and ω_Θ of (65), (66) with D̂_Θ = x̂₃ of this step; the DSC filter rates
    of (55), (62) into rows sd_a1, sd_a2 (the states advance in the filters stage).

    ``A`` is the :class:`~quavmj.controllers.records.AttitudeRecord`; Σ_d is read from the
    sigma_d columns of ``signals`` (the extraction stage). Writes e_att1, alpha_att1, margin_att1,
    e_att2, alpha_att2, omega_att, margin_att2.
    """
    q, z, bnd, tr = A.gains, S.z, S.bnd, S.trig
    for i in range(euler.shape[0]):
        # trig of Σ_k, shared by H, H⁻¹, Hᵀ here and R e₃ in the store stage
        cphi, sphi = np.cos(euler[i, 0]), np.sin(euler[i, 0])
        cth, sth = np.cos(euler[i, 1]), np.sin(euler[i, 1])
        tth = sth / cth
        tr[CPHI, i], tr[SPHI, i], tr[CTH, i], tr[STH, i], tr[TTH, i] = cphi, sphi, cth, sth, tth
        tr[CPSI, i], tr[SPSI, i] = np.cos(euler[i, 2]), np.sin(euler[i, 2])
        for c in range(3):
            sgd = signals[i, C_SD + c]
            if first:
                z[Z.s_a1, i, c] = sgd
            sd = filter_rate(sgd, z[Z.s_a1, i, c], q[ATT.eta1, i, c])
            z[Z.sd_a1, i, c] = sd
            e = attitude_error1(euler[i, c], sgd, c)
            v, m3 = virtual_rate_pre1(e, sgd, sd, bnd[2, 1, 0, i, c], bnd[2, 0, 0, i, c], bnd[2, 1, 1, i, c],
                                      bnd[2, 0, 1, i, c], q[ATT.k3, i, c], q[ATT.beta3, i, c], q[ATT.delta_k, i, c],
                                      q[ATT.delta_c, i, c], q[ATT.delta_d, i, c], clip)
            signals[i, C_EA1 + c] = e
            signals[i, C_AA1 + c] = v  # the bracket of (57); H⁻¹ and G3 below
            signals[i, C_M3 + c] = m3
        aa = h_inv_apply3(cphi, sphi, cth, sth, signals[i, C_AA1], signals[i, C_AA1 + 1],
                          signals[i, C_AA1 + 2])
        f = gyro_term3(omega[i, 0], omega[i, 1], omega[i, 2], inertia[i, 0], inertia[i, 1], inertia[i, 2])
        for c in range(3):
            z[Z.f_att, i, c] = f[c]
            aa1 = np.minimum(np.maximum(aa[c], ref_clip * bnd[3, 1, 0, i, c]), ref_clip * bnd[3, 0, 0, i, c])
            signals[i, C_AA1 + c] = aa1
            signals[i, C_EA2 + c] = omega[i, c] - aa1
        e20, e21, e22 = signals[i, C_EA2], signals[i, C_EA2 + 1], signals[i, C_EA2 + 2]
        he = h_apply3(cphi, sphi, cth, tth, e20, e21, e22)
        hth_e = h_t_apply3(cphi, sphi, cth, tth, he[0], he[1], he[2])
        for c in range(3):
            aa1 = signals[i, C_AA1 + c]
            if first:
                z[Z.s_a2, i, c] = aa1
            sd = filter_rate(aa1, z[Z.s_a2, i, c], q[ATT.eta2, i, c])
            z[Z.sd_a2, i, c] = sd
            aa2, w, m4 = angular_acceleration1(
                signals[i, C_EA2 + c], hth_e[c], aa1, sd, bnd[3, 1, 0, i, c], bnd[3, 0, 0, i, c], bnd[3, 1, 1, i, c],
                bnd[3, 0, 1, i, c], f[c], z[Z.xa3, i, c], q[ATT.k4, i, c], q[ATT.beta3, i, c], q[ATT.beta4, i, c],
                q[ATT.delta_k, i, c], q[ATT.delta_c, i, c], q[ATT.delta_d, i, c], clip, q[ATT.chibar, i, c],
                q[ATT.rho, i, c], sign)
            signals[i, C_AA2 + c] = aa2
            signals[i, C_WA + c] = w
            signals[i, C_M4 + c] = m4
