"""The compiled part of the SE(3) baseline: its signal layout, gain and state records, and
the kernel of protocol v2 (``se3_step``). The controller class is in ``se3.py``."""


from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from quavmj.controllers.baselines.triggers import TRIGGER_SIGNALS, trigger_columns
from quavmj.controllers.records import TriggerRecord
from quavmj.controllers.signals import layout
from quavmj.controllers.trigger import trigger_stage

#: Guard: ‖A/m‖ below A_MIN_REL·g has no usable direction (b₃d falls back to R e₃).
A_MIN_REL = 1e-6
#: Guard: ‖b₃d × b₁c‖ below this and b₁c is replaced by the body x (then y) axis.
_CROSS_MIN = 1e-6

_SIGNALS = (
    ("e_x", 3), ("e_v", 3), ("e_R", 3), ("e_Omega", 3), ("force_des", 3), ("thrust_cmd", 1),
    ("tilt_des", 1),
    ("omega_p", 3), ("u_p", 3), ("omega_att", 3), ("u_att", 3),
)



#: name → columns of ``signals``. e_x, e_v: the (mixed) errors fed back; force_des: A [N]
#: (continuous); thrust_cmd: F [N]; tilt_des: ∠(b₃d, e₃) [rad] of the held u_p; omega_p / u_p:
#: A/m continuous / held [m/s²]; omega_att / u_att: M/J continuous / held [rad/s²]; trigger_*,
#: trig_err_*, trig_thr_*, count_*: the trigger columns of ``trigger.trigger_stage``.
SIGNAL_LAYOUT, N_SIGNALS = layout(_SIGNALS + TRIGGER_SIGNALS)
_c = {k: v.start for k, v in SIGNAL_LAYOUT.items()}
C_EX, C_EV, C_ER, C_EW, C_FD, C_F, C_TILT = (_c[k] for k in ("e_x", "e_v", "e_R", "e_Omega", "force_des",
                                                                 "thrust_cmd", "tilt_des"))
C_WP, C_UP, C_WA, C_UA = _c["omega_p"], _c["u_p"], _c["omega_att"], _c["u_att"]
C_TP, C_EP, C_HP, C_NP = trigger_columns(SIGNAL_LAYOUT, "p")
C_TA, C_EA, C_HA, C_NA = trigger_columns(SIGNAL_LAYOUT, "att")

# ---- parameters: se3_params.py ----------------------------------------------------------


class SE3Record(NamedTuple):
    """What the kernel reads, built in ``reset`` from the parameters and the airframe."""

    mass: np.ndarray  # (N,) kg
    inertia: np.ndarray  # (N,3) kg m², diag J
    g: float  # m/s²
    kx: np.ndarray  # (N,3) N/m, m ω_x²
    kv: np.ndarray  # (N,3) N s/m, 2 ζ_x m ω_x
    kR: np.ndarray  # (N,3) N m/rad, J ω_R²
    kW: np.ndarray  # (N,3) N m s/rad, 2 ζ_R J ω_R
    cpsi: np.ndarray  # (N,) cos ψ_d
    spsi: np.ndarray  # (N,) sin ψ_d
    offsets: np.ndarray  # (N,3) m, χ_i
    indptr: np.ndarray  # (N+1,) int64, CSR in-neighbour lists of the adjacency
    indices: np.ndarray  # (E,) int64, j of each edge a_ij
    weights: np.ndarray  # (E,) a_ij
    consensus: float  # w
    a_min: float  # m/s², A_MIN_REL·g
    trigger_p: TriggerRecord
    trigger_att: TriggerRecord


class SE3State(NamedTuple):
    """Mutable state, preallocated: held commands, transmission counts, the first-call flag."""

    u_p: np.ndarray  # (N,3) m/s², held A/m
    u_a: np.ndarray  # (N,3) rad/s², held M/J
    counts: np.ndarray  # (2,N) int64: transmissions of the position and the attitude loop
    first: np.ndarray  # (1,) int64: 1 until the first call after reset

    @classmethod
    def zeros(cls, n: int) -> SE3State:
        """A reset state for ``n`` agents: nothing held, no transmissions, ``first`` set."""
        return cls(np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((2, n), dtype=np.int64),
                   np.ones(1, dtype=np.int64))


@njit(cache=True)
def se3_position_law(pos, vel, leader_pos, leader_vel, leader_acc, P, signals):
    """e_x, e_v (formation form, module docstring) and A = −k_x e_x − k_v e_v + m g e₃ + m ÿ₀ for
    every agent; writes e_x, e_v, force_des and omega_p = A/m."""
    mass, kx, kv, off = P.mass, P.kx, P.kv, P.offsets
    indptr, indices, weights, w, g = P.indptr, P.indices, P.weights, P.consensus, P.g
    for i in range(pos.shape[0]):
        m = mass[i]
        for c in range(3):
            qi = pos[i, c] - off[i, c]
            ex = qi - leader_pos[c]
            ev = vel[i, c] - leader_vel[c]
            if w > 0.0:
                cx = 0.0
                cv = 0.0
                for ed in range(indptr[i], indptr[i + 1]):
                    j = indices[ed]
                    cx += weights[ed] * (qi - (pos[j, c] - off[j, c]))
                    cv += weights[ed] * (vel[i, c] - vel[j, c])
                ex = (1.0 - w) * ex + w * cx
                ev = (1.0 - w) * ev + w * cv
            a = -kx[i, c] * ex - kv[i, c] * ev + m * leader_acc[c]
            if c == 2:
                a += m * g
            signals[i, C_EX + c] = ex
            signals[i, C_EV + c] = ev
            signals[i, C_FD + c] = a
            signals[i, C_WP + c] = a / m


@njit(cache=True)
def se3_attitude_law(R, omega, P, u_p, thrust, signals):
    """From the held u_p = A/m: F = m u_p·(R e₃), R_d = [b₁d b₂d b₃d] (guards in the module
    docstring), e_R = ½ vee(R_dᵀR − RᵀR_d), e_Ω = Ω, and ω_att = M/J with
    M = −k_R e_R − k_Ω e_Ω + Ω × JΩ (Lee's M with Ω_d = Ω̇_d = 0). Writes F into ``thrust``."""
    mass, J, kR, kW, cpsi, spsi, a_min = P.mass, P.inertia, P.kR, P.kW, P.cpsi, P.spsi, P.a_min
    for i in range(R.shape[0]):
        u0, u1, u2 = u_p[i, 0], u_p[i, 1], u_p[i, 2]
        # F = A·(R e₃): thrust along the current body z axis.
        F = mass[i] * (u0 * R[i, 0, 2] + u1 * R[i, 1, 2] + u2 * R[i, 2, 2])
        thrust[i] = F
        signals[i, C_F] = F
        nu = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        if nu < a_min:
            b30, b31, b32 = R[i, 0, 2], R[i, 1, 2], R[i, 2, 2]
        else:
            b30, b31, b32 = u0 / nu, u1 / nu, u2 / nu
        # b₂d = b₃d × b₁c / ‖·‖ with b₁c = (cos ψ_d, sin ψ_d, 0); fallbacks R e₁, R e₂.
        c0, c1, c2 = cpsi[i], spsi[i], 0.0
        b20, b21, b22 = b31 * c2 - b32 * c1, b32 * c0 - b30 * c2, b30 * c1 - b31 * c0
        n2 = math.sqrt(b20 * b20 + b21 * b21 + b22 * b22)
        if n2 < _CROSS_MIN:
            c0, c1, c2 = R[i, 0, 0], R[i, 1, 0], R[i, 2, 0]
            b20, b21, b22 = b31 * c2 - b32 * c1, b32 * c0 - b30 * c2, b30 * c1 - b31 * c0
            n2 = math.sqrt(b20 * b20 + b21 * b21 + b22 * b22)
            if n2 < _CROSS_MIN:
                c0, c1, c2 = R[i, 0, 1], R[i, 1, 1], R[i, 2, 1]
                b20, b21, b22 = b31 * c2 - b32 * c1, b32 * c0 - b30 * c2, b30 * c1 - b31 * c0
                n2 = math.sqrt(b20 * b20 + b21 * b21 + b22 * b22)
        b20, b21, b22 = b20 / n2, b21 / n2, b22 / n2
        # b₁d = b₂d × b₃d
        b10, b11, b12 = b21 * b32 - b22 * b31, b22 * b30 - b20 * b32, b20 * b31 - b21 * b30
        # Q = R_dᵀR: Q_ab = b_a·(R e_b); e_R = ½ vee(Q − Qᵀ) = ½ (Q₂₁ − Q₁₂, Q₀₂ − Q₂₀, Q₁₀ − Q₀₁).
        q01 = b10 * R[i, 0, 1] + b11 * R[i, 1, 1] + b12 * R[i, 2, 1]
        q02 = b10 * R[i, 0, 2] + b11 * R[i, 1, 2] + b12 * R[i, 2, 2]
        q10 = b20 * R[i, 0, 0] + b21 * R[i, 1, 0] + b22 * R[i, 2, 0]
        q12 = b20 * R[i, 0, 2] + b21 * R[i, 1, 2] + b22 * R[i, 2, 2]
        q20 = b30 * R[i, 0, 0] + b31 * R[i, 1, 0] + b32 * R[i, 2, 0]
        q21 = b30 * R[i, 0, 1] + b31 * R[i, 1, 1] + b32 * R[i, 2, 1]
        er0, er1, er2 = 0.5 * (q21 - q12), 0.5 * (q02 - q20), 0.5 * (q10 - q01)
        w0, w1, w2 = omega[i, 0], omega[i, 1], omega[i, 2]
        j0, j1, j2 = J[i, 0], J[i, 1], J[i, 2]
        # Ω × JΩ
        g0 = w1 * (j2 * w2) - w2 * (j1 * w1)
        g1 = w2 * (j0 * w0) - w0 * (j2 * w2)
        g2 = w0 * (j1 * w1) - w1 * (j0 * w0)
        signals[i, C_ER] = er0
        signals[i, C_ER + 1] = er1
        signals[i, C_ER + 2] = er2
        signals[i, C_EW] = w0
        signals[i, C_EW + 1] = w1
        signals[i, C_EW + 2] = w2
        signals[i, C_WA] = (-kR[i, 0] * er0 - kW[i, 0] * w0 + g0) / j0
        signals[i, C_WA + 1] = (-kR[i, 1] * er1 - kW[i, 1] * w1 + g1) / j1
        signals[i, C_WA + 2] = (-kR[i, 2] * er2 - kW[i, 2] * w2 + g2) / j2
        signals[i, C_TILT] = math.acos(min(1.0, max(-1.0, b32)))


@njit(cache=True)
def se3_step(k, t, pos, vel, quat, R, euler, omega, leader_pos, leader_vel, leader_acc,
             thrust, torque, signals, transmitted, P, S):
    """One call of the SE(3) formation controller for all agents (protocol v2 kernel).

    Position law → position trigger (ω_p → u_p) → thrust and attitude law from u_p → attitude
    trigger (ω_att → u_att) → τ = J u_att. ``P``: :class:`SE3Record`; ``S``: :class:`SE3State`
    (mutated). ``quat`` and ``euler`` are not used (the geometry uses ``R``); ``k`` and ``t`` are
    not used either (the first call after reset is ``S.first``).
    """
    first = S.first[0] != 0
    u_p, u_a, counts, J = S.u_p, S.u_a, S.counts, P.inertia
    se3_position_law(pos, vel, leader_pos, leader_vel, leader_acc, P, signals)
    trigger_stage(first, P.trigger_p, signals, C_EX, C_WP, u_p, counts[0], C_TP, C_EP, C_HP, C_NP)
    se3_attitude_law(R, omega, P, u_p, thrust, signals)
    trigger_stage(first, P.trigger_att, signals, C_ER, C_WA, u_a, counts[1], C_TA, C_EA, C_HA, C_NA)
    for i in range(pos.shape[0]):
        ok = math.isfinite(thrust[i])
        for c in range(3):
            torque[i, c] = J[i, c] * u_a[i, c]
            ok = ok and math.isfinite(torque[i, c])
        if not ok:  # non-finite input: no command, and clear the held ones so the next call resends
            thrust[i] = 0.0
            for c in range(3):
                torque[i, c] = 0.0
                u_p[i, c] = 0.0
                u_a[i, c] = 0.0
        for c in range(3):
            signals[i, C_UP + c] = u_p[i, c]
            signals[i, C_UA + c] = u_a[i, c]
        transmitted[i, 0] = signals[i, C_TP]
        transmitted[i, 1] = signals[i, C_TA]
    S.first[0] = 0


# ---- the controller ------------------------------------------------------------------------
