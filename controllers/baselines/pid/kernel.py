"""The compiled part of the cascaded PID baseline: its signal layout, gain and state records, and
the kernel of protocol v2 (``pid_step``). The controller class is in ``pid.py``."""


from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from quavmj.controllers.baselines.triggers import TRIGGER_SIGNALS, trigger_columns
from quavmj.controllers.extraction import extract1
from quavmj.controllers.records import TriggerRecord
from quavmj.controllers.signals import layout
from quavmj.controllers.trigger import trigger_stage

_SIGNALS = (
    ("e_p", 3), ("e_v", 3), ("int_p", 3), ("acc_des", 3), ("acc_cmd", 3), ("euler_des", 3),
    ("e_att", 3), ("rate_des", 3), ("e_rate", 3), ("int_rate", 3), ("alpha_des", 3),
    ("alpha_cmd", 3), ("thrust_cmd", 1), ("sat_p", 3), ("sat_rate", 3),
)



#: name → columns of ``signals``. e_p, e_v: the (mixed) errors fed back [m], [m/s]; int_p: I_p
#: used at this call [m s]; acc_des: a_d after the tilt cone (continuous) [m/s²]; acc_cmd: the
#: held u_p [m/s²]; euler_des: Σ_d [rad]; e_att: Σ_d − Σ (yaw wrapped) [rad]; rate_des: Ω_d
#: [rad/s]; e_rate: Ω_d − Ω [rad/s]; int_rate: I_Ω used at this call [rad]; alpha_des: α_d after
#: the torque clip (continuous) [rad/s²]; alpha_cmd: the held u_Θ [rad/s²]; thrust_cmd: F [N];
#: sat_p, sat_rate: 1 where that axis's integrator was frozen (conditional integration);
#: trigger_*, trig_err_*, trig_thr_*, count_*: the columns of ``trigger.trigger_stage``.
SIGNAL_LAYOUT, N_SIGNALS = layout(_SIGNALS + TRIGGER_SIGNALS)
_c = {k: v.start for k, v in SIGNAL_LAYOUT.items()}
C_EP, C_EV, C_IP, C_AD, C_AC, C_SD = (_c[k] for k in ("e_p", "e_v", "int_p", "acc_des", "acc_cmd",
                                                      "euler_des"))
C_EA, C_RD, C_ER, C_IR, C_WD, C_WC = (_c[k] for k in ("e_att", "rate_des", "e_rate", "int_rate",
                                                      "alpha_des", "alpha_cmd"))
C_F, C_SP, C_SR = _c["thrust_cmd"], _c["sat_p"], _c["sat_rate"]
C_TP, C_TEP, C_THP, C_NP = trigger_columns(SIGNAL_LAYOUT, "p")
C_TA, C_TEA, C_THA, C_NA = trigger_columns(SIGNAL_LAYOUT, "att")

# ---- parameters: pid_params.py ----------------------------------------------------------


class PIDGains(NamedTuple):
    """Per-agent gains and limits the kernel reads, built in ``reset`` (airframe, period)."""

    dt: float  # s, the controller period T (integrators, rate derivative)
    g: float  # m/s²
    conditional: int  # 1: conditional integration on
    consensus: float  # w
    mass: np.ndarray  # (N,) kg
    inertia: np.ndarray  # (N,3) kg m², diag J
    thrust_max: np.ndarray  # (N,) N
    torque_max: np.ndarray  # (N,3) N m
    kp: np.ndarray  # (N,3) 1/s²
    ki: np.ndarray  # (N,3) 1/s³
    kd: np.ndarray  # (N,3) 1/s
    vel_max: np.ndarray  # (N,3) m/s, clip of the correction velocity k_p e_p / k_d (inf: off)
    ip_max: np.ndarray  # (N,3) m s, |I_p| clamp (= int_p_limit/k_i; 0 where k_i = 0)
    tan_tilt: np.ndarray  # (N,) tan(tilt_max)
    az_min: np.ndarray  # (N,) m/s²
    cpsi: np.ndarray  # (N,) cos ψ_d
    spsi: np.ndarray  # (N,) sin ψ_d
    psi_d: np.ndarray  # (N,) rad
    k_att: np.ndarray  # (N,3) 1/s
    rate_max: np.ndarray  # (N,3) rad/s
    kp_rate: np.ndarray  # (N,3) 1/s
    ki_rate: np.ndarray  # (N,3) 1/s²
    kd_rate: np.ndarray  # (N,3) -
    ir_max: np.ndarray  # (N,3) rad, |I_Ω| clamp
    offsets: np.ndarray  # (N,3) m, χ_i
    indptr: np.ndarray  # (N+1,) int64, CSR in-neighbour lists of the adjacency
    indices: np.ndarray  # (E,) int64
    weights: np.ndarray  # (E,) a_ij
    trigger_p: TriggerRecord
    trigger_att: TriggerRecord


class PIDState(NamedTuple):
    """Mutable state, preallocated: integrators, held commands, Ω of the last call, counts."""

    int_p: np.ndarray  # (N,3) m s, I_p
    int_r: np.ndarray  # (N,3) rad, I_Ω
    u_p: np.ndarray  # (N,3) m/s², held a_d
    u_a: np.ndarray  # (N,3) rad/s², held α_d
    omega_prev: np.ndarray  # (N,3) rad/s
    counts: np.ndarray  # (2,N) int64: transmissions of the position and the attitude loop
    first: np.ndarray  # (1,) int64: 1 until the first call after reset

    @classmethod
    def zeros(cls, n: int) -> PIDState:
        """A reset state for ``n`` agents: integrators and held commands zero, ``first`` set so the first
        call has no Ω history."""
        return cls(np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)),
                   np.zeros((n, 3)), np.zeros((2, n), dtype=np.int64), np.ones(1, dtype=np.int64))


@njit(cache=True, inline="always")
def pid_position_law(R, pos, vel, leader_pos, leader_vel, leader_acc, P, S, signals):
    """Outer loop for every agent: e_p, e_v (formation form), a_raw, the tilt cone → a_d
    (acc_des), then the integrator update with the clamp and conditional integration."""
    kp, ki, kd, ipm, tan_tilt, az_min, vmax = P.kp, P.ki, P.kd, P.ip_max, P.tan_tilt, P.az_min, P.vel_max
    mass, fmax, off, indptr, indices, weights = P.mass, P.thrust_max, P.offsets, P.indptr, P.indices, P.weights
    w, g, dt, cond = P.consensus, P.g, P.dt, P.conditional
    I = S.int_p
    for i in range(pos.shape[0]):
        e0 = e1 = e2 = 0.0
        a0 = a1 = a2 = 0.0
        v0 = v1 = v2 = False
        for c in range(3):
            qi = pos[i, c] - off[i, c]
            e = leader_pos[c] - qi
            ev = leader_vel[c] - vel[i, c]
            if w > 0.0:
                cx = 0.0
                cv = 0.0
                for ed in range(indptr[i], indptr[i + 1]):
                    j = indices[ed]
                    cx += weights[ed] * (qi - (pos[j, c] - off[j, c]))
                    cv += weights[ed] * (vel[i, c] - vel[j, c])
                e = (1.0 - w) * e - w * cx
                ev = (1.0 - w) * ev - w * cv
            # k_p e_p = k_d v_c with the correction velocity v_c clipped to ±vel_max
            pe = kp[i, c] * e
            clip = False
            if kd[i, c] > 0.0:
                vc = pe / kd[i, c]
                vm = vmax[i, c]
                if vc > vm or vc < -vm:
                    clip = True
                    pe = kd[i, c] * (vm if vc > vm else -vm)
            a = leader_acc[c] + pe + ki[i, c] * I[i, c] + kd[i, c] * ev
            signals[i, C_EP + c] = e
            signals[i, C_EV + c] = ev
            signals[i, C_IP + c] = I[i, c]
            if c == 0:
                e0, a0, v0 = e, a, clip
            elif c == 1:
                e1, a1, v1 = e, a, clip
            else:
                e2, a2, v2 = e, a + g, clip
        # tilt cone: a_z ≥ acc_z_min, ‖a_xy‖ ≤ a_z tan(tilt_max)
        low = a2 < az_min[i]
        az = az_min[i] if low else a2
        hn = math.sqrt(a0 * a0 + a1 * a1)
        hmax = az * tan_tilt[i]
        cone = hn > hmax
        s = hmax / hn if cone else 1.0
        d0, d1 = a0 * s, a1 * s
        signals[i, C_AD] = d0
        signals[i, C_AD + 1] = d1
        signals[i, C_AD + 2] = az
        # thrust the continuous demand would need along the current axis
        fc = mass[i] * (d0 * R[i, 0, 2] + d1 * R[i, 1, 2] + az * R[i, 2, 2])
        f0 = cond != 0 and (v0 or (cone and e0 * a0 > 0.0))
        f1 = cond != 0 and (v1 or (cone and e1 * a1 > 0.0))
        f2 = cond != 0 and (v2 or (fc >= fmax[i] and e2 > 0.0) or ((fc <= 0.0 or low) and e2 < 0.0))
        for c in range(3):
            frozen = f0 if c == 0 else (f1 if c == 1 else f2)
            ec = e0 if c == 0 else (e1 if c == 1 else e2)
            if not frozen:
                v = I[i, c] + dt * ec
                lim = ipm[i, c]
                I[i, c] = lim if v > lim else (-lim if v < -lim else v)
            signals[i, C_SP + c] = 1.0 if frozen else 0.0


@njit(cache=True, inline="always")
def pid_attitude_law(first, R, euler, omega, P, S, thrust, signals):
    """Inner loop for every agent from the held u_p: F (projection, clipped), Σ_d (52), e_Σ,
    Ω_d = clip(H⁻¹ k_att e_Σ), rate PID → α_d with the torque clip (alpha_des), then the rate
    integrator update with the clamp and conditional integration. Writes F into ``thrust``."""
    mass, fmax, J, tmax, cpsi, spsi, psi_d = P.mass, P.thrust_max, P.inertia, P.torque_max, P.cpsi, P.spsi, P.psi_d
    az_min, k_att, rmax, kpr, kir, kdr, irm = P.az_min, P.k_att, P.rate_max, P.kp_rate, P.ki_rate, P.kd_rate, P.ir_max
    dt, cond = P.dt, P.conditional
    u_p, I, wprev = S.u_p, S.int_r, S.omega_prev
    for i in range(euler.shape[0]):
        u0, u1, u2 = u_p[i, 0], u_p[i, 1], u_p[i, 2]
        F = mass[i] * (u0 * R[i, 0, 2] + u1 * R[i, 1, 2] + u2 * R[i, 2, 2])
        F = 0.0 if F < 0.0 else (fmax[i] if F > fmax[i] else F)
        thrust[i] = F
        signals[i, C_F] = F
        _, phi_d, theta_d = extract1(u0, u1, u2, cpsi[i], spsi[i], mass[i], az_min[i], 1.0, 0)
        # e_Σ = Σ_d − Σ, yaw wrapped to (−π, π]
        es0 = phi_d - euler[i, 0]
        es1 = theta_d - euler[i, 1]
        es2 = psi_d[i] - euler[i, 2]
        es2 = math.pi - ((math.pi - es2) % (2.0 * math.pi))
        signals[i, C_SD] = phi_d
        signals[i, C_SD + 1] = theta_d
        signals[i, C_SD + 2] = psi_d[i]
        signals[i, C_EA] = es0
        signals[i, C_EA + 1] = es1
        signals[i, C_EA + 2] = es2
        # Ω_d = H(Σ)⁻¹ (k_att ⊙ e_Σ), clipped per body axis
        cf, sf = math.cos(euler[i, 0]), math.sin(euler[i, 0])
        ct, st = math.cos(euler[i, 1]), math.sin(euler[i, 1])
        s0, s1, s2 = k_att[i, 0] * es0, k_att[i, 1] * es1, k_att[i, 2] * es2
        r0 = s0 - st * s2
        r1 = cf * s1 + sf * ct * s2
        r2 = -sf * s1 + cf * ct * s2
        w0, w1, w2 = omega[i, 0], omega[i, 1], omega[i, 2]
        j0, j1, j2 = J[i, 0], J[i, 1], J[i, 2]
        # Ω × JΩ
        g0 = w1 * (j2 * w2) - w2 * (j1 * w1)
        g1 = w2 * (j0 * w0) - w0 * (j2 * w2)
        g2 = w0 * (j1 * w1) - w1 * (j0 * w0)
        for c in range(3):
            rd = r0 if c == 0 else (r1 if c == 1 else r2)
            rm = rmax[i, c]
            rd = rm if rd > rm else (-rm if rd < -rm else rd)
            er = rd - omega[i, c]
            dw = 0.0 if first else (omega[i, c] - wprev[i, c]) / dt
            a = kpr[i, c] * er + kir[i, c] * I[i, c] - kdr[i, c] * dw
            gc = g0 if c == 0 else (g1 if c == 1 else g2)
            jc = j0 if c == 0 else (j1 if c == 1 else j2)
            tau = jc * a + gc
            tm = tmax[i, c]
            hi, lo = tau > tm, tau < -tm
            tau = tm if hi else (-tm if lo else tau)
            signals[i, C_RD + c] = rd
            signals[i, C_ER + c] = er
            signals[i, C_IR + c] = I[i, c]
            signals[i, C_WD + c] = (tau - gc) / jc
            frozen = cond != 0 and ((hi and er > 0.0) or (lo and er < 0.0))
            if not frozen:
                v = I[i, c] + dt * er
                lim = irm[i, c]
                I[i, c] = lim if v > lim else (-lim if v < -lim else v)
            signals[i, C_SR + c] = 1.0 if frozen else 0.0
            wprev[i, c] = omega[i, c]


@njit(cache=True)
def _sanitize(i, thrust, torque, signals, S):
    """Agent i had a non-finite input: motors off, non-finite signals and state zeroed."""
    thrust[i] = 0.0
    for c in range(3):
        torque[i, c] = 0.0
    for c in range(signals.shape[1]):
        if not math.isfinite(signals[i, c]):
            signals[i, c] = 0.0
    for a in (S.int_p, S.int_r, S.u_p, S.u_a, S.omega_prev):
        for c in range(3):
            if not math.isfinite(a[i, c]):
                a[i, c] = 0.0


@njit(cache=True)
def pid_step(k, t, pos, vel, quat, R, euler, omega, leader_pos, leader_vel, leader_acc,
             thrust, torque, signals, transmitted, P, S):
    """One call of the cascaded PID formation controller for all agents (protocol v2 kernel).

    Outer loop → position trigger (a_d → u_p) → thrust, Σ_d and inner loop from u_p → attitude
    trigger (α_d → u_Θ) → τ = clip(J u_Θ + Ω × JΩ). ``P``: :class:`PIDGains`; ``S``:
    :class:`PIDState` (mutated). ``quat``, ``k`` and ``t`` are not used (the first call after
    reset is ``S.first``); R gives the thrust axis, the Euler angles the attitude error.
    """
    first = S.first[0] != 0
    J, tmax, u_p, u_a, counts = P.inertia, P.torque_max, S.u_p, S.u_a, S.counts
    pid_position_law(R, pos, vel, leader_pos, leader_vel, leader_acc, P, S, signals)
    trigger_stage(first, P.trigger_p, signals, C_EP, C_AD, u_p, counts[0], C_TP, C_TEP, C_THP, C_NP)
    pid_attitude_law(first, R, euler, omega, P, S, thrust, signals)
    trigger_stage(first, P.trigger_att, signals, C_ER, C_WD, u_a, counts[1], C_TA, C_TEA, C_THA, C_NA)
    for i in range(pos.shape[0]):
        w0, w1, w2 = omega[i, 0], omega[i, 1], omega[i, 2]
        j0, j1, j2 = J[i, 0], J[i, 1], J[i, 2]
        g0 = w1 * (j2 * w2) - w2 * (j1 * w1)
        g1 = w2 * (j0 * w0) - w0 * (j2 * w2)
        g2 = w0 * (j1 * w1) - w1 * (j0 * w0)
        ok = math.isfinite(thrust[i])
        for c in range(3):
            gc = g0 if c == 0 else (g1 if c == 1 else g2)
            tau = J[i, c] * u_a[i, c] + gc
            tm = tmax[i, c]
            tau = tm if tau > tm else (-tm if tau < -tm else tau)
            torque[i, c] = tau
            ok = ok and math.isfinite(tau)
            signals[i, C_AC + c] = u_p[i, c]
            signals[i, C_WC + c] = u_a[i, c]
        if not ok:
            _sanitize(i, thrust, torque, signals, S)
        transmitted[i, 0] = signals[i, C_TP]
        transmitted[i, 1] = signals[i, C_TA]
    S.first[0] = 0


# ---- the controller ------------------------------------------------------------------------
