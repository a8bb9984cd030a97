"""One step of the realizable variant: the paper's stages on the predicted state, with the command
kept feasible, its saturation fed back and the actuator lag inverted (README §16.5, in order).

1. bounds at t_k + D h (the instant the command acts)      ``constraints.evaluate_bounds``
2. observers on the measured state, driven by the modelled applied wrench   ``observer``
3. prediction over the delay D                             ``predictor.predict_agent``
4. position law on the prediction, + k₂ζ_p (anti-windup)    ``position.position_law``
5. position trigger → u_p, extraction (52) → F             ``trigger``, ``extraction``
6. attitude law on the prediction                          ``attitude.attitude_law``
7. τ_d = J(ω_Θ + k₄ζ_Θ), command filter, lag inversion, projection onto the feasible set,
   auxiliary systems; ω_Θ ← J⁻¹τ_r                          :func:`realize_stage`
8. attitude trigger → u_Θ                                  ``trigger``
9. DSC filters, then the store: τ = J u_Θ, the commands into the delay buffer, the lag model
   advanced with the command that reaches the actuator now, the observers' drives from it
                                                           :func:`realizable_store`
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quavmj.controllers.attitude import attitude_law, gyro_term3
from quavmj.controllers.constraints import evaluate_bounds
from quavmj.controllers.extraction import extraction_stage
from quavmj.controllers.filters import filters_stage
from quavmj.controllers.kinematics import (
    CPHI,
    CPSI,
    CTH,
    SPHI,
    SPSI,
    STH,
    TTH,
    thrust_axis3,
)
from quavmj.controllers.observer import observe_attitude, observe_position
from quavmj.controllers.position import position_law
from quavmj.controllers.realizable.allocation import project_box, project_rotors
from quavmj.controllers.realizable.antiwindup import aux_advance
from quavmj.controllers.realizable.command_filter import filter_rate1, lag_inverse1
from quavmj.controllers.realizable.predictor import lag_advance1, predict_agent
from quavmj.controllers.realizable.records import MODE_ROTORS, PL, RG
from quavmj.controllers.rows import ATT, EXT, POS, Z
from quavmj.controllers.signals import (
    C_E1,
    C_EA,
    C_EA1,
    C_EP,
    C_F,
    C_HA,
    C_HP,
    C_NA,
    C_NP,
    C_TA,
    C_TP,
    C_UA,
    C_UP,
    C_WA,
    C_WP,
)
from quavmj.controllers.trigger import trigger_stage

__all__ = ["predict_stage", "realizable_step", "realizable_store", "realize_stage"]


@njit(cache=True, inline="always")
def predict_stage(first, k, t, pos, vel, euler, omega, leader_pos, leader_vel, leader_acc, P, S, R, Q):
    """Step 3 for every agent (or a copy of the measured state when D = 0 or the predictor is off)."""
    D = R.delay if R.predictor else 0
    pl, z, pred = R.plant, S.z, Q.pred
    if first:  # the actuator's initial wrench: hover thrust before the first packet (radio), else set at store
        for i in range(pos.shape[0]):
            for m in range(Q.buf.shape[0]):
                Q.buf[m, i, 0] = pl[PL.mass, i] * P.g
                for c in range(1, 4):
                    Q.buf[m, i, c] = 0.0
            if R.delay > 0:
                Q.wa[i, 0] = pl[PL.mass, i] * P.g
                for c in range(1, 4):
                    Q.wa[i, c] = 0.0
    T = D * P.h
    for c in range(3):
        Q.lead[0, c] = leader_pos[c] + T * leader_vel[c] + 0.5 * T * T * leader_acc[c]
        Q.lead[1, c] = leader_vel[c] + T * leader_acc[c]
    for i in range(pos.shape[0]):
        if D == 0 or first:
            for c in range(3):
                pred[0, i, c], pred[1, i, c] = pos[i, c], vel[i, c]
                pred[2, i, c], pred[3, i, c] = euler[i, c], omega[i, c]
            for c in range(4):
                Q.wpred[i, c] = Q.wa[i, c]
        else:
            predict_agent(i, k, D, pos, vel, euler, omega, (z[Z.xp3, i, 0], z[Z.xp3, i, 1], z[Z.xp3, i, 2]),
                          (z[Z.xa3, i, 0], z[Z.xa3, i, 1], z[Z.xa3, i, 2]), Q.buf, Q.wa, pl[PL.decay, i],
                          pl[PL.mean, i], pl[PL.mass, i], P.inertia[i, 0], P.inertia[i, 1], P.inertia[i, 2], P.g,
                          P.h, pred, Q.wpred)


@njit(cache=True, inline="always")
def antiwindup_position(P, R, Q, signals):
    """Step 4's feedback: ω_p += aw·k₂ζ_p (the proportional term written on z = e₂ − ζ_p)."""
    q, aw = P.position.gains, R.gains[RG.aw_gain]
    for i in range(signals.shape[0]):
        for c in range(3):
            signals[i, C_WP + c] += aw * q[POS.k2, i, c] * Q.zeta_p[i, c]


@njit(cache=True, inline="always")
def realize_stage(first, thrust, P, S, R, Q, signals):
    """Step 7 for every agent: the torque the attitude law asks for made realizable (module docstring)."""
    pl, gn, q, J, h = R.plant, R.gains, P.attitude.gains, P.inertia, P.h
    eta, lag_gain, c_aw, aw = gn[RG.eta_cmd], gn[RG.lag_gain], gn[RG.aw_rate], gn[RG.aw_gain]
    rotors = R.mode[0] == MODE_ROTORS
    tr = S.trig
    for i in range(thrust.shape[0]):
        tau = pl[PL.tau, i]
        td0 = J[i, 0] * (signals[i, C_WA] + aw * q[ATT.k4, i, 0] * Q.zeta_a[i, 0])
        td1 = J[i, 1] * (signals[i, C_WA + 1] + aw * q[ATT.k4, i, 1] * Q.zeta_a[i, 1])
        td2 = J[i, 2] * (signals[i, C_WA + 2] + aw * q[ATT.k4, i, 2] * Q.zeta_a[i, 2])
        if first:
            Q.tf[i, 0], Q.tf[i, 1], Q.tf[i, 2] = td0, td1, td2
        Q.tfd[i, 0] = filter_rate1(td0, Q.tf[i, 0], eta)
        Q.tfd[i, 1] = filter_rate1(td1, Q.tf[i, 1], eta)
        Q.tfd[i, 2] = filter_rate1(td2, Q.tf[i, 2], eta)
        c0 = lag_inverse1(td0, Q.tf[i, 0], Q.tfd[i, 0], Q.wpred[i, 1], tau, lag_gain)
        c1 = lag_inverse1(td1, Q.tf[i, 1], Q.tfd[i, 1], Q.wpred[i, 2], tau, lag_gain)
        c2 = lag_inverse1(td2, Q.tf[i, 2], Q.tfd[i, 2], Q.wpred[i, 3], tau, lag_gain)
        F = thrust[i]
        lead = gn[RG.thrust_lead]
        if lead > 0.0:  # the thrust's own command filter and lag inversion, lead τ_m/η_F ≤ lead (§16.3)
            if first:
                Q.tF[i] = F
            Q.tFd[i] = filter_rate1(F, Q.tF[i], max(eta, tau / lead))
            F = lag_inverse1(F, Q.tF[i], Q.tFd[i], Q.wpred[i, 0], tau, lag_gain)
        if rotors:
            Fr, t0, t1, t2 = project_rotors(F, c0, c1, c2, R.Ainv, R.fmax[i], i, Q.work)
        else:
            Fr, t0, t1, t2 = project_box(F, c0, c1, c2, pl[PL.F_max, i], pl[PL.t0, i], pl[PL.t1, i],
                                         pl[PL.t2, i])
        if Fr != F or t0 != c0 or t1 != c1 or t2 != c2:
            Q.sat[i] += 1
        # the auxiliary systems: Δ in the loops' units (angular and linear acceleration)
        Q.zeta_a[i, 0] = aux_advance(Q.zeta_a[i, 0], (t0 - c0) / J[i, 0], c_aw, h)
        Q.zeta_a[i, 1] = aux_advance(Q.zeta_a[i, 1], (t1 - c1) / J[i, 1], c_aw, h)
        Q.zeta_a[i, 2] = aux_advance(Q.zeta_a[i, 2], (t2 - c2) / J[i, 2], c_aw, h)
        ax = thrust_axis3(tr[CPHI, i], tr[SPHI, i], tr[CTH, i], tr[STH, i], tr[CPSI, i], tr[SPSI, i])
        dF = (Fr - F) / P.extraction.params[EXT.mass, i]
        for c in range(3):
            Q.zeta_p[i, c] = aux_advance(Q.zeta_p[i, c], dF * ax[c], c_aw, h)
        thrust[i] = Fr
        signals[i, C_F] = Fr
        signals[i, C_WA] = t0 / J[i, 0]
        signals[i, C_WA + 1] = t1 / J[i, 1]
        signals[i, C_WA + 2] = t2 / J[i, 2]


@njit(cache=True, inline="always")
def command_filter_advance(Q, h):
    for i in range(Q.tf.shape[0]):
        Q.tF[i] += h * Q.tFd[i]
        for c in range(3):
            Q.tf[i, c] += h * Q.tfd[i, c]


@njit(cache=True, inline="always")
def realizable_store(first, k, t, pos, euler, omega, thrust, torque, P, S, R, Q, signals, transmitted):
    """Step 9 (module docstring): outputs, delay buffer, lag model, the observers' samples and drives."""
    z, tr_prev, J, g = S.z, S.trig_prev, P.inertia, P.g
    pl, D = R.plant, R.delay
    slot, arrive = k % (D + 1), (k - D) % (D + 1)
    for i in range(pos.shape[0]):
        for c in range(3):
            torque[i, c] = J[i, c] * z[Z.u_a, i, c]
        Q.buf[slot, i, 0] = thrust[i]
        for c in range(3):
            Q.buf[slot, i, c + 1] = torque[i, c]
        if first and D == 0:  # the rotors' lag starts at the first command (quavmj.physics rotor stage)
            for c in range(4):
                Q.wa[i, c] = Q.buf[slot, i, c]
        Q.wa[i, 0], m0 = lag_advance1(Q.wa[i, 0], Q.buf[arrive, i, 0], pl[PL.decay, i], pl[PL.mean, i])
        Q.wa[i, 1], m1 = lag_advance1(Q.wa[i, 1], Q.buf[arrive, i, 1], pl[PL.decay, i], pl[PL.mean, i])
        Q.wa[i, 2], m2 = lag_advance1(Q.wa[i, 2], Q.buf[arrive, i, 2], pl[PL.decay, i], pl[PL.mean, i])
        Q.wa[i, 3], m3 = lag_advance1(Q.wa[i, 3], Q.buf[arrive, i, 3], pl[PL.decay, i], pl[PL.mean, i])
        # trig of the measured Σ_k (the laws ran on the prediction): R e₃ and the attitude observer's H
        cphi, sphi = np.cos(euler[i, 0]), np.sin(euler[i, 0])
        cth, sth = np.cos(euler[i, 1]), np.sin(euler[i, 1])
        tr_prev[CPHI, i], tr_prev[SPHI, i], tr_prev[CTH, i], tr_prev[STH, i] = cphi, sphi, cth, sth
        tr_prev[TTH, i] = sth / cth
        tr_prev[CPSI, i], tr_prev[SPSI, i] = np.cos(euler[i, 2]), np.sin(euler[i, 2])
        ax = thrust_axis3(cphi, sphi, cth, sth, tr_prev[CPSI, i], tr_prev[SPSI, i])
        fm = m0 / pl[PL.mass, i]
        f = gyro_term3(omega[i, 0], omega[i, 1], omega[i, 2], J[i, 0], J[i, 1], J[i, 2])
        for c in range(3):
            z[Z.y_p, i, c] = pos[i, c]
            z[Z.y_a, i, c] = euler[i, c]
            z[Z.b_p, i, c] = fm * ax[c]
            signals[i, C_UP + c] = z[Z.u_p, i, c]
            signals[i, C_UA + c] = z[Z.u_a, i, c]
        z[Z.b_p, i, 2] -= g
        z[Z.b_a, i, 0] = m1 / J[i, 0] + f[0]
        z[Z.b_a, i, 1] = m2 / J[i, 1] + f[1]
        z[Z.b_a, i, 2] = m3 / J[i, 2] + f[2]
        transmitted[i, 0] = signals[i, C_TP]
        transmitted[i, 1] = signals[i, C_TA]
    S.t_prev[0] = t


@njit(cache=True)  # called by the run's loop, not inlined
def realizable_step(k, t, pos, vel, quat, R_, euler, omega, leader_pos, leader_vel, leader_acc, thrust, torque,
                    signals, transmitted, P, S, R, Q):
    """One step of the realizable variant for all agents (module docstring); protocol v2 kernel with
    ``kernel_args = (FormationRecord, FormationState, RealizableRecord, RealizableState)``."""
    first = k == 0
    D = R.delay if R.predictor else 0
    evaluate_bounds(P.cons, t + D * P.h, S.bnd)
    observe_position(first, t, pos, vel, P.observer_p, P.h, S, signals)
    observe_attitude(first, t, euler, omega, P.observer_att, P.h, S, signals)
    predict_stage(first, k, t, pos, vel, euler, omega, leader_pos, leader_vel, leader_acc, P, S, R, Q)
    pp, pv, pe, pw = Q.pred[0], Q.pred[1], Q.pred[2], Q.pred[3]
    position_law(first, pp, pv, Q.lead[0], Q.lead[1], P.position, P.graph, P.g, P.ref_clip,
                 P.barrier_clip, P.sign, S, signals)
    antiwindup_position(P, R, Q, signals)
    u_p, u_a = S.z[Z.u_p], S.z[Z.u_a]
    trigger_stage(first, P.trigger_p, signals, C_E1, C_WP, u_p, S.counts[0], C_TP, C_EP, C_HP, C_NP)
    extraction_stage(P.extraction, u_p, thrust, signals)
    attitude_law(first, pe, pw, P.attitude, P.inertia, P.ref_clip, P.barrier_clip, P.sign, S, signals)
    realize_stage(first, thrust, P, S, R, Q, signals)
    trigger_stage(first, P.trigger_att, signals, C_EA1, C_WA, u_a, S.counts[1], C_TA, C_EA, C_HA, C_NA)
    filters_stage(S, P.h)
    command_filter_advance(Q, P.h)
    realizable_store(first, k, t, pos, euler, omega, thrust, torque, P, S, R, Q, signals, transmitted)
