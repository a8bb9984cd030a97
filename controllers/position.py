"""Position loop (README §6): consensus error (34), virtual velocity (36) with guard G3, and the
corrected thrust-acceleration law (44) with the robust term (45).

:func:`position_law` is the stage the compiled controller runs (README §11 step 5); the two
scalar laws below are its equations on one agent and axis.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quavmj.controllers.barrier import barrier_scalar
from quavmj.controllers.filters import filter_rate
from quavmj.controllers.rows import POS, Z
from quavmj.controllers.signals import C_A1, C_AP2, C_E1, C_E2, C_M1, C_M2, C_WP

__all__ = ["position_law", "virtual_velocity1", "thrust_acceleration1"]


@njit(cache=True)
def virtual_velocity1(e1, f, ka1, kb1, ka1_dot, kb1_dot, k1, beta1, delta_k, delta_c, delta_d,
                      clip, gamma_deg, v_lo, v_hi, ref_clip):
    """α₁ = [−(k₁ + k̄₁)e₁ + f − μ₁]/Γ_i (36), clipped to ref_clip·[π̲^{p2}, π̄^{p2}] (G3), for one
    agent and axis. Returns ``(α₁, margin₁)`` with margin₁ = k − |e₁| of the p1 barrier."""
    _, kbar, _, _, mu, margin = barrier_scalar(e1, ka1, kb1, ka1_dot, kb1_dot, beta1, delta_k,
                                               delta_c, delta_d, clip)
    a1 = (-(k1 + kbar) * e1 + f - mu) / gamma_deg
    return np.minimum(np.maximum(a1, ref_clip * v_lo), ref_clip * v_hi), margin


@njit(cache=True)
def thrust_acceleration1(vel, a1, s_dot, e1, v_lo, v_hi, v_lo_dot, v_hi_dot, d_hat, g_c, k2,
                         beta1, beta2, delta_k, delta_c, delta_d, clip, gamma_deg, chibar, rho,
                         sign):
    """(44) corrected and (45) for one agent and axis: e₂ = v − α₁ with widths from the velocity
    bounds around α₁ (correction #12),
    α_p2 = −(k₂+k̄₂)e₂ + ς̇_p + g e₃ − D̂_p + sign·(3μ₂ + (β₁/2)N₂⁻¹e₂) − Γ_i e₁ and
    ω_p = α_p2 − χ̄ tanh(χ̄e₂/ρ). ``g_c`` is the axis's component of g e₃; ``sign`` = −1
    (corrected) or +1 (the paper's literal signs, correction #5).
    Returns ``(e₂, α_p2, ω_p, margin₂)``.
    """
    e2 = vel - a1
    _, kbar, n_inv, _, mu, margin = barrier_scalar(
        e2, v_hi - a1, a1 - v_lo, v_hi_dot - s_dot, s_dot - v_lo_dot, beta2, delta_k, delta_c,
        delta_d, clip)
    ap2 = -(k2 + kbar) * e2 + s_dot - d_hat - gamma_deg * e1 + sign * (
        3.0 * mu + 0.5 * beta1 * n_inv * e2)
    ap2 = ap2 + g_c
    return e2, ap2, ap2 - chibar * np.tanh(chibar * e2 / rho), margin


@njit(cache=True, inline="always")  # inlined into formation_step: no call per stage
def position_law(first, pos, vel, leader_pos, leader_vel, P, G, g, ref_clip, clip, sign, S, signals):
    """README §11 step 5 for every agent: e₁ and f of (34) over the CSR in-neighbour lists, α₁ (36),
    the DSC filter rate ς̇_p of (41) (its state advances in the filters stage), e₂, α_p2 and
    ω_p (44), (45) with D̂_p = x̂₃ of this step.

    ``P`` is the :class:`~quavmj.controllers.records.PositionRecord`, ``G`` the
    :class:`~quavmj.controllers.records.GraphRecord`, ``S`` the state (reads ``bnd`` and rows xp3, s_p
    of ``z``; writes sd_p, and s_p = α₁ at k = 0). Writes e1, alpha1, margin_p1, e2,
    alpha_p2, omega_p, margin_p2 into ``signals``.
    """
    # One array per record, indexed directly (no view per gain: each view costs a reference-count pair).
    offsets, indptr, indices, weights, pin, gam = G.offsets, G.indptr, G.indices, G.weights, G.pin, G.gamma_deg
    q, z, bnd = P.gains, S.z, S.bnd
    net = S.nb_on[0] == 1  # the neighbour channel: received values, links out of range weigh 0
    nb_pos, nb_vel, nb_live = S.nb_pos, S.nb_vel, S.nb_live
    for i in range(pos.shape[0]):
        for c in range(3):
            # (34): e₁ = Σ_j a_ij[(p_i − χ_i) − (p_j − χ_j)] + b_i(p_i − χ_i − y₀)
            qi = pos[i, c] - offsets[i, c]
            e1 = pin[i] * (qi - leader_pos[c])
            f = pin[i] * leader_vel[c]
            for ed in range(indptr[i], indptr[i + 1]):
                j = indices[ed]
                if net:
                    a = weights[ed] * nb_live[ed]
                    e1 += a * (qi - (nb_pos[ed, c] - offsets[j, c]))
                    f += a * nb_vel[ed, c]
                else:
                    e1 += weights[ed] * (qi - (pos[j, c] - offsets[j, c]))
                    f += weights[ed] * vel[j, c]
            vhi, vhi_d, vlo, vlo_d = bnd[1, 0, 0, i, c], bnd[1, 0, 1, i, c], bnd[1, 1, 0, i, c], bnd[1, 1, 1, i, c]
            al1, m1 = virtual_velocity1(
                e1, f, bnd[0, 0, 0, i, c] - offsets[i, c], offsets[i, c] - bnd[0, 1, 0, i, c],
                bnd[0, 0, 1, i, c], -bnd[0, 1, 1, i, c], q[POS.k1, i, c], q[POS.beta1, i, c], q[POS.delta_k, i, c],
                q[POS.delta_c, i, c], q[POS.delta_d, i, c], clip, gam[i], vlo, vhi, ref_clip)
            if first:
                z[Z.s_p, i, c] = al1
            sd = filter_rate(al1, z[Z.s_p, i, c], q[POS.eta, i, c])
            z[Z.sd_p, i, c] = sd
            e2, ap2, w, m2 = thrust_acceleration1(
                vel[i, c], al1, sd, e1, vlo, vhi, vlo_d, vhi_d, z[Z.xp3, i, c], g if c == 2 else 0.0,
                q[POS.k2, i, c], q[POS.beta1, i, c], q[POS.beta2, i, c], q[POS.delta_k, i, c], q[POS.delta_c, i, c],
                q[POS.delta_d, i, c], clip, gam[i], q[POS.chibar, i, c], q[POS.rho, i, c], sign)
            signals[i, C_E1 + c] = e1
            signals[i, C_A1 + c] = al1
            signals[i, C_M1 + c] = m1
            signals[i, C_E2 + c] = e2
            signals[i, C_AP2 + c] = ap2
            signals[i, C_WP + c] = w
            signals[i, C_M2 + c] = m2
