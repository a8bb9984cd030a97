"""Third-order extended state observers (TGESO (13), (14), (30) and the fixed-gain ESO), README §5.

Channel-wise on 3-vectors, one observer per agent and loop::

    ỹ = y − x̂₁;  x̂₁' = K(x̂₂) + L₁ỹ;  x̂₂' = b + x̂₃ + L₂ M ỹ;  x̂₃' = L₃ M ỹ;  D̂ = x̂₃

with L_j = γ_j ε^j ("power", default) or γ_j ε ("linear" reading of the paper's baseline),
ε(t) of eq. (14) for the TGESO and ε ≡ ε₀ for the fixed-gain ESO. Discretisations
(README §5): "trap" (exact for a ZOH input on a double integrator: matches RK4), "semi"
(matches semi-implicit Euler), "euler" (plain forward Euler, for the errata study only).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from quavmj.controllers.kinematics import CPHI, CTH, SPHI, STH, TTH, h_apply3, h_inv_apply3, wrap_angle
from quavmj.controllers.rows import OBS, Z
from quavmj.controllers.signals import C_DA, C_DP, C_XA, C_XP

__all__ = [
    "DISC_TRAP", "DISC_SEMI", "DISC_EULER", "DISCRETISATIONS",
    "switch_time", "is_hurwitz", "check_hurwitz", "epsilon1", "observer_gains1", "eso_position_axis",
    "eso_attitude1", "observe_loop", "observe_position", "observe_attitude",
]

DISC_TRAP, DISC_SEMI, DISC_EULER = 0, 1, 2
DISCRETISATIONS = {"trap": DISC_TRAP, "semi": DISC_SEMI, "euler": DISC_EULER}


def switch_time(kappa: float, eps0: float) -> float:
    """t_s = ln ε₀ / (κ ln(1+κ)) of eq. (14): the instant (1+κ)^{κt} reaches ε₀."""
    return math.log(eps0) / (kappa * math.log1p(kappa))


@njit(cache=True)
def epsilon1(t: float, kappa: float, eps0: float, ts: float, fixed: int) -> float:
    """ε(t) of eq. (14) for one agent: (1+κ)^{κt} for t < t_s, ε₀ after; ε₀ if ``fixed``."""
    if fixed or t >= ts:
        return eps0
    return (1.0 + kappa) ** (kappa * t)


@njit(cache=True)
def observer_gains1(eps: float, g1: float, g2: float, g3: float, linear: int):
    """(L₁, L₂, L₃) for one agent: γ_j ε^j, or γ_j ε if ``linear``."""
    if linear:
        return g1 * eps, g2 * eps, g3 * eps
    return g1 * eps, g2 * eps * eps, g3 * eps * eps * eps


def is_hurwitz(gamma, eps: float = 1.0, linear: bool = False) -> bool:
    """Routh test of s³ + L₁s² + L₂s + L₃ (L₁, L₂, L₃ > 0 and L₁L₂ > L₃).

    In the power form the roots scale with ε, so the answer is that of s³+γ₁s²+γ₂s+γ₃.
    """
    g1, g2, g3 = (float(x) for x in gamma)
    if linear:
        l1, l2, l3 = g1 * eps, g2 * eps, g3 * eps
    else:
        l1, l2, l3 = g1 * eps, g2 * eps**2, g3 * eps**3
    return l1 > 0 and l2 > 0 and l3 > 0 and l1 * l2 > l3


def check_hurwitz(name: str, gamma: np.ndarray, eps_values, linear: bool) -> None:
    """ValueError naming the parameter and agent if any γ row is not Hurwitz (corrections #14, #15 in README §13)."""
    for i, row in enumerate(np.atleast_2d(gamma)):
        for eps in eps_values[i]:
            if not is_hurwitz(row, eps, linear):
                roots = np.roots([1.0, *(row * (np.array([eps, eps, eps]) if linear
                                              else np.array([eps, eps**2, eps**3])))])
                raise ValueError(
                    f"{name}: gains {tuple(float(x) for x in row)} for agent {i} are not Hurwitz "
                    f"(s³+γ₁s²+γ₂s+γ₃ needs γ₁γ₂ > γ₃; roots {np.round(roots, 3).tolist()} at ε={eps:g}); "
                    "set allow_non_hurwitz=True to run them anyway"
                )


@njit(cache=True)
def eso_position_axis(x1, x2, x3, y, drive, L1, L2, L3, h: float, disc: int):
    """One position-observer step on one agent and axis (README §5, M = I, K(x̂₂) = x̂₂): the new
    (x̂₁, x̂₂, x̂₃) from the sample ``y``, the drive b = (F/m)R(Σ)e₃ − g e₃ with the applied F and
    gains at ε: x̂₂⁺ = x̂₂ + h(b + x̂₃ + L₂ỹ), x̂₃⁺ = x̂₃ + hL₃ỹ, x̂₁⁺ = x̂₁ + h(K + L₁ỹ) with
    K = ½(x̂₂ + x̂₂⁺) ("trap"), x̂₂⁺ ("semi") or x̂₂ ("euler")."""
    yt = y - x1
    x2n = x2 + h * (drive + x3 + L2 * yt)
    x3n = x3 + h * L3 * yt
    if disc == 0:
        kk = 0.5 * (x2 + x2n)
    elif disc == 1:
        kk = x2n
    else:
        kk = x2
    return x1 + h * (kk + L1 * yt), x2n, x3n


@njit(cache=True)
def eso_attitude1(x1, x2, x3, y, trig, drive, L1, L2, L3, h: float, disc: int, hinv: int):
    """One attitude-observer step for one agent on 3-tuples (README §5, K(x̂₂) = H(Σ)x̂₂):
    ``trig = (cφ, sφ, cθ, sθ, tθ)`` of the stored sample Σ. The yaw innovation is wrapped (G4);
    ``hinv``: M = H(Σ)⁻¹ (correction #16, default) or M = I (literal eq. 30); ``drive``
    b = J⁻¹τ − J⁻¹(Ω × JΩ). Returns the new ``(x̂₁, x̂₂, x̂₃)`` as three 3-tuples."""
    cphi, sphi, cth, sth, tth = trig
    yt0 = y[0] - x1[0]
    yt1 = y[1] - x1[1]
    yt2 = wrap_angle(y[2] - x1[2])
    if hinv:
        m0, m1, m2 = h_inv_apply3(cphi, sphi, cth, sth, yt0, yt1, yt2)
    else:
        m0, m1, m2 = yt0, yt1, yt2
    n0 = x2[0] + h * (drive[0] + x3[0] + L2 * m0)
    n1 = x2[1] + h * (drive[1] + x3[1] + L2 * m1)
    n2 = x2[2] + h * (drive[2] + x3[2] + L2 * m2)
    x3n = (x3[0] + h * L3 * m0, x3[1] + h * L3 * m1, x3[2] + h * L3 * m2)
    if disc == 0:
        k0, k1, k2 = h_apply3(cphi, sphi, cth, tth, 0.5 * (x2[0] + n0), 0.5 * (x2[1] + n1),
                              0.5 * (x2[2] + n2))
    elif disc == 1:
        k0, k1, k2 = h_apply3(cphi, sphi, cth, tth, n0, n1, n2)
    else:
        k0, k1, k2 = h_apply3(cphi, sphi, cth, tth, x2[0], x2[1], x2[2])
    x1n = (x1[0] + h * (k0 + L1 * yt0), x1[1] + h * (k1 + L1 * yt1), x1[2] + h * (k2 + L1 * yt2))
    return x1n, (n0, n1, n2), x3n


@njit(cache=True, inline="always")  # inlined into observe_position / observe_attitude: no call per stage
def observe_loop(first, t, y, rate, O, h, S, signals, X1, X2, X3, Y, B, C_EPS, C_D, attitude):
    """README §11 step 4, one loop, every agent: advance x̂ from t_{k−1} to t_k with the stored
    sample y_{k−1} (row ``Y`` of ``z``), drive b_{k−1} (row ``B``) and ε(t_{k−1}); at k = 0
    initialise it instead (warm: x̂₁ = ``y``, x̂₂ = ``rate``; cold: zero). ``O`` is the loop's
    :class:`~quavmj.controllers.records.ObserverRecord`, ``S`` the state (t_prev; rows X1..X3 of
    ``z`` hold x̂₁..x̂₃). ``attitude``: the step is :func:`eso_attitude1` (K(x̂₂) = H(Σ)x̂₂, H at
    ``S.trig_prev``), else :func:`eso_position_axis` per axis. Writes ε(t_k) into column
    ``C_EPS`` and D̂ = x̂₃ into columns ``C_D`` .. ``C_D + 2`` of ``signals``.
    """
    z, sch, gamma, tr, tp = S.z, O.schedule, O.gamma, S.trig_prev, S.t_prev[0]
    # ε(t_{k−1}) and ε(t_k) are the same for agents with the same (κ, ε₀): computed once per run of them
    last_k = last_e = last_ts = np.nan
    eps_prev = eps_now = 0.0
    for i in range(y.shape[0]):
        kap, e0, ts = sch[OBS.kappa, i], sch[OBS.eps0, i], sch[OBS.ts, i]
        if not (kap == last_k and e0 == last_e and ts == last_ts):
            last_k, last_e, last_ts = kap, e0, ts
            eps_prev = epsilon1(tp, kap, e0, ts, O.fixed)
            eps_now = epsilon1(t, kap, e0, ts, O.fixed)
        if first:
            for c in range(3):
                z[X1, i, c] = z[X2, i, c] = z[X3, i, c] = 0.0
                if not O.cold:
                    z[X1, i, c] = y[i, c]
                    z[X2, i, c] = rate[i, c]
        else:
            L1, L2, L3 = observer_gains1(eps_prev, gamma[i, 0], gamma[i, 1], gamma[i, 2], O.linear)
            if attitude:
                x1n, x2n, x3n = eso_attitude1(
                    (z[X1, i, 0], z[X1, i, 1], z[X1, i, 2]), (z[X2, i, 0], z[X2, i, 1], z[X2, i, 2]),
                    (z[X3, i, 0], z[X3, i, 1], z[X3, i, 2]), (z[Y, i, 0], z[Y, i, 1], z[Y, i, 2]),
                    (tr[CPHI, i], tr[SPHI, i], tr[CTH, i], tr[STH, i], tr[TTH, i]),
                    (z[B, i, 0], z[B, i, 1], z[B, i, 2]), L1, L2, L3, h, O.disc, O.hinv)
                for c in range(3):
                    z[X1, i, c], z[X2, i, c], z[X3, i, c] = x1n[c], x2n[c], x3n[c]
            else:
                for c in range(3):
                    z[X1, i, c], z[X2, i, c], z[X3, i, c] = eso_position_axis(
                        z[X1, i, c], z[X2, i, c], z[X3, i, c], z[Y, i, c], z[B, i, c], L1, L2, L3, h, O.disc)
        signals[i, C_EPS] = eps_now
        for c in range(3):
            signals[i, C_D + c] = z[X3, i, c]


@njit(cache=True, inline="always")  # inlined into formation_step: no call per stage
def observe_position(first, t, pos, vel, O, h, S, signals):
    """README §11 step 4, position loop: :func:`observe_loop` on (p, v) with K(x̂₂) = x̂₂, M = I;
    state rows xp1..xp3, y_p, b_p of ``z``. Writes ε(t_k) and D̂_p = x̂₃ into ``signals``."""
    observe_loop(first, t, pos, vel, O, h, S, signals, Z.xp1, Z.xp2, Z.xp3, Z.y_p, Z.b_p, C_XP, C_DP, 0)


@njit(cache=True, inline="always")  # inlined into formation_step: no call per stage
def observe_attitude(first, t, euler, omega, O, h, S, signals):
    """README §11 step 4, attitude loop: :func:`observe_loop` on (Σ, Ω) with K(x̂₂) = H(Σ)x̂₂
    and the innovation through M = H⁻¹ (``O.hinv``), H at the stored sample (``S.trig_prev``);
    state rows xa1..xa3, y_a, b_a of ``z``. Writes ε(t_k) and D̂_Θ = x̂₃ into ``signals``."""
    observe_loop(first, t, euler, omega, O, h, S, signals, Z.xa1, Z.xa2, Z.xa3, Z.y_a, Z.b_a, C_XA, C_DA, 1)


