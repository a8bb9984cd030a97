"""The compiled stages of the formation controller, each as the loop runs it, against an
independent numpy transcription of its equations (controllers/README.md) at random states.

The barrier helper (tested at hand values in test_controller_barrier) and the kinematics
matrices (test_controller_kinematics) are the only shared pieces.
"""

from __future__ import annotations

import numpy as np
import pytest

from quavmj.controllers import kinematics as kin
from quavmj.controllers.attitude import attitude_law
from quavmj.controllers.barrier import barrier_scalar
from quavmj.controllers.constraints import evaluate_bounds
from quavmj.controllers.filters import filters_stage
from quavmj.controllers.formation import store_stage
from quavmj.controllers.observer import observe_attitude
from quavmj.controllers.params import PAPER_OFFSETS, FormationParams
from quavmj.controllers.position import position_law
from quavmj.controllers.records import FormationState, pack
from quavmj.controllers.signals import N_SIGNALS, SIGNAL_LAYOUT
from quavmj.physics import reference_model as model

T = 1.3  # s, inside the bounds' transient
barrier = np.vectorize(barrier_scalar)


def _trig(eu):
    """The (7, N) trig record of the attitude law (rows kin.CPHI ... kin.SPSI)."""
    phi, th, psi = eu.T
    return np.stack([np.cos(phi), np.sin(phi), np.cos(th), np.sin(th), np.tan(th), np.cos(psi), np.sin(psi)])


def _col(sig, name):
    return sig[:, SIGNAL_LAYOUT[name]]


@pytest.fixture
def setup():
    """The paper's 4 agents near their references, with random small errors."""
    rng = np.random.default_rng(3)
    P = pack(FormationParams())
    S = FormationState.zeros(4)
    evaluate_bounds(P.cons, T, S.bnd)
    leader_pos, leader_vel = np.array([0.3, 0.4, 0.13]), np.array([0.19, -0.05, 0.1])
    state = dict(
        pos=np.asarray(PAPER_OFFSETS) + leader_pos + rng.normal(0, 0.05, (4, 3)),
        vel=rng.normal(0, 0.2, (4, 3)), euler=rng.normal(0, 0.1, (4, 3)) + [0, 0, 0.5],
        omega=rng.normal(0, 0.3, (4, 3)), leader_pos=leader_pos, leader_vel=leader_vel)
    S.xp3[:], S.xa3[:] = rng.normal(0, 0.5, (4, 3)), rng.normal(0, 0.5, (4, 3))
    S.s_p[:], S.s_a1[:], S.s_a2[:] = rng.normal(0, 0.1, (3, 4, 3))
    return P, S, state, rng


def test_position_law_is_eqs_34_36_44_45(setup):
    P, S, x, _ = setup
    sig = np.zeros((4, N_SIGNALS))
    position_law(False, x["pos"], x["vel"], x["leader_pos"], x["leader_vel"], P.position, P.graph, P.g,
                 P.ref_clip, P.barrier_clip, P.sign, S, sig)
    G, Q = P.graph, P.position
    A = np.zeros((4, 4))
    for i in range(4):
        A[i, G.indices[G.indptr[i]:G.indptr[i + 1]]] = G.weights[G.indptr[i]:G.indptr[i + 1]]
    q = x["pos"] - G.offsets
    e1 = (A.sum(1)[:, None] * q - A @ q) + G.pin[:, None] * (q - x["leader_pos"])  # (34)
    f = A @ x["vel"] + G.pin[:, None] * x["leader_vel"]
    np.testing.assert_allclose(_col(sig, "e1"), e1, rtol=0, atol=1e-14)
    up, lo = S.bnd[0, 0], S.bnd[0, 1]  # (b, ḃ) of the p1 box
    _, kbar, _, _, mu, m1 = barrier(e1, up[0] - G.offsets, G.offsets - lo[0], up[1], -lo[1], Q.beta1, Q.delta_k,
                                    Q.delta_c, Q.delta_d, P.barrier_clip)
    vup, vlo = S.bnd[1, 0], S.bnd[1, 1]
    a1 = np.clip((-(Q.k1 + kbar) * e1 + f - mu) / G.gamma_deg[:, None], P.ref_clip * vlo[0], P.ref_clip * vup[0])
    np.testing.assert_allclose(_col(sig, "alpha1"), a1, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(_col(sig, "margin_p1"), m1, rtol=1e-13)
    sd = (a1 - S.s_p) / Q.eta  # (41); the state itself advances in the filters stage
    np.testing.assert_allclose(S.sd_p, sd, rtol=1e-12, atol=1e-12)
    e2 = x["vel"] - a1
    _, kb2, ninv, _, mu2, m2 = barrier(e2, vup[0] - a1, a1 - vlo[0], vup[1] - sd, sd - vlo[1], Q.beta2, Q.delta_k,
                                       Q.delta_c, Q.delta_d, P.barrier_clip)
    ap2 = (-(Q.k2 + kb2) * e2 + sd + [0, 0, P.g] - S.xp3 - 3 * mu2 - 0.5 * Q.beta1 * ninv * e2
           - G.gamma_deg[:, None] * e1)  # (44) corrected
    np.testing.assert_allclose(_col(sig, "alpha_p2"), ap2, rtol=1e-12, atol=1e-11)
    np.testing.assert_allclose(_col(sig, "omega_p"), ap2 - Q.chibar * np.tanh(Q.chibar * e2 / Q.rho),  # (45)
                               rtol=1e-12, atol=1e-11)
    np.testing.assert_allclose(_col(sig, "margin_p2"), m2, rtol=1e-13)


def test_position_law_first_step_starts_the_filter_at_its_input(setup):
    P, S, x, _ = setup
    sig = np.zeros((4, N_SIGNALS))
    position_law(True, x["pos"], x["vel"], x["leader_pos"], x["leader_vel"], P.position, P.graph, P.g,
                 P.ref_clip, P.barrier_clip, P.sign, S, sig)
    np.testing.assert_array_equal(S.s_p, _col(sig, "alpha1"))
    np.testing.assert_array_equal(S.sd_p, 0.0)


def test_attitude_law_is_eqs_57_65_66(setup):
    P, S, x, rng = setup
    sig = np.zeros((4, N_SIGNALS))
    sigma_d = rng.normal(0, 0.1, (4, 3)) + [0, 0, 0.5]
    sig[:, SIGNAL_LAYOUT["sigma_d"]] = sigma_d
    attitude_law(False, x["euler"], x["omega"], P.attitude, P.inertia, P.ref_clip, P.barrier_clip, P.sign, S, sig)
    A, J, eu, om = P.attitude, P.inertia, x["euler"], x["omega"]
    e = eu - sigma_d
    e[:, 2] = kin.wrap_angle(e[:, 2])
    np.testing.assert_allclose(_col(sig, "e_att1"), e, rtol=0, atol=1e-15)
    up, lo = S.bnd[2, 0], S.bnd[2, 1]
    sd1 = (sigma_d - S.s_a1) / A.eta1
    _, kbar, _, _, mu, m3 = barrier(e, up[0] - sigma_d, sigma_d - lo[0], up[1] - sd1, sd1 - lo[1], A.beta3,
                                    A.delta_k, A.delta_c, A.delta_d, P.barrier_clip)
    Hinv = np.linalg.inv(model.euler_rate_matrix(eu))
    rup, rlo = S.bnd[3, 0], S.bnd[3, 1]
    a1 = np.einsum("nij,nj->ni", Hinv, -(A.k3 + kbar) * e + sd1 - 3 * mu)  # (57)
    a1 = np.clip(a1, P.ref_clip * rlo[0], P.ref_clip * rup[0])
    np.testing.assert_allclose(_col(sig, "alpha_att1"), a1, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(_col(sig, "margin_att1"), m3, rtol=1e-13)
    e2 = om - a1
    f = -np.cross(om, J * om) / J
    np.testing.assert_allclose(S.f_att, f, rtol=1e-13, atol=1e-15)
    H = model.euler_rate_matrix(eu)
    hth = np.einsum("nji,nj->ni", H, np.einsum("nij,nj->ni", H, e2))
    sd2 = (a1 - S.s_a2) / A.eta2
    _, kb4, ninv, _, mu4, m4 = barrier(e2, rup[0] - a1, a1 - rlo[0], rup[1] - sd2, sd2 - rlo[1], A.beta4, A.delta_k,
                                       A.delta_c, A.delta_d, P.barrier_clip)
    a2 = -(A.k4 + kb4) * e2 + sd2 - f - S.xa3 - 3 * mu4 - 0.5 * A.beta3 * ninv * hth  # (65) corrected
    np.testing.assert_allclose(_col(sig, "alpha_att2"), a2, rtol=1e-11, atol=1e-10)
    np.testing.assert_allclose(_col(sig, "omega_att"), a2 - A.chibar * np.tanh(A.chibar * e2 / A.rho),  # (66)
                               rtol=1e-11, atol=1e-10)
    np.testing.assert_allclose(_col(sig, "margin_att2"), m4, rtol=1e-13)
    np.testing.assert_allclose(S.trig[kin.CPSI], np.cos(eu[:, 2]), rtol=1e-15)


def test_filters_advance_every_state_by_one_explicit_step(setup):
    P, S, _, rng = setup
    before = [a.copy() for a in (S.s_p, S.s_a1, S.s_a2)]
    rates = rng.normal(size=(3, 4, 3))
    S.sd_p[:], S.sd_a1[:], S.sd_a2[:] = rates
    filters_stage(S, P.h)
    for s, s0, r in zip((S.s_p, S.s_a1, S.s_a2), before, rates):
        np.testing.assert_allclose(s, s0 + P.h * r, rtol=1e-15)


def test_store_keeps_the_sample_and_drives_of_the_next_observer_step(setup):
    P, S, x, rng = setup
    sig = np.zeros((4, N_SIGNALS))
    sig[:, SIGNAL_LAYOUT["sigma_d"]] = x["euler"]
    attitude_law(False, x["euler"], x["omega"], P.attitude, P.inertia, P.ref_clip, P.barrier_clip, P.sign, S, sig)
    S.u_a[:], S.u_p[:] = rng.normal(size=(2, 4, 3))
    thrust, torque = rng.uniform(10, 20, 4), np.zeros((4, 3))
    sent = np.zeros((4, 2))
    store_stage(T, x["pos"], x["euler"], thrust, torque, P.inertia, P.extraction.mass, P.g, S, sig, sent)
    np.testing.assert_array_equal(sent, sig[:, [SIGNAL_LAYOUT["trigger_p"].start, SIGNAL_LAYOUT["trigger_att"].start]])
    np.testing.assert_array_equal(torque, P.inertia * S.u_a)
    R = model.rotation_matrix(x["euler"])
    b_p = (thrust / P.extraction.mass)[:, None] * R[:, :, 2] - [0, 0, P.g]
    np.testing.assert_allclose(S.b_p, b_p, rtol=1e-13, atol=1e-14)
    np.testing.assert_array_equal(S.b_a, S.u_a + S.f_att)
    np.testing.assert_array_equal(S.y_p, x["pos"])
    np.testing.assert_array_equal(S.trig_prev, S.trig)
    assert S.t_prev[0] == T


def test_attitude_observer_estimates_a_constant_disturbance():
    """The attitude ESO stage on exact rigid-body data: D̂_Θ converges to the true D₂."""
    P = pack(FormationParams())
    n, h = 4, P.h
    S = FormationState.zeros(n)
    sig = np.zeros((n, N_SIGNALS))
    D2 = np.array([0.5, -0.3, 0.2])
    eu, om = np.tile([0.05, -0.04, 0.5], (n, 1)), np.zeros((n, 3))
    for k in range(3000):
        t = k * h
        observe_attitude(k == 0, t, eu, om, P.observer_att, h, S, sig)
        # the store stage's part for this observer: sample, trig, drive (no torque: b = f_Θ = 0)
        S.y_a[:], S.b_a[:], S.t_prev[0] = eu, 0.0, t
        S.trig_prev[:] = _trig(eu)
        om_next = om + h * D2
        eu = eu + h * np.einsum("nij,nj->ni", model.euler_rate_matrix(eu), 0.5 * (om + om_next))
        om = om_next
    np.testing.assert_allclose(_col(sig, "dist_est_att"), np.tile(D2, (n, 1)), atol=2e-3)
    np.testing.assert_allclose(_col(sig, "eps_att")[:, 0], 80.0)


def test_g3_clips_the_virtual_velocity_to_ref_clip_times_each_bound():
    """(36) with a large error on either side: α₁ is held at ref_clip·π̄^{p2} above and at
    ref_clip·π̲^{p2} below (G3), 0.9 · (±4.5) here, whatever the law asks for."""
    from quavmj.controllers.position import virtual_velocity1

    args = dict(ka1=4.0, kb1=4.0, ka1_dot=0.0, kb1_dot=0.0, k1=2.0, beta1=1.0, delta_k=0.1, delta_c=1.0,
                delta_d=1.0, clip=0.99, gamma_deg=1.0, v_lo=-4.5, v_hi=4.5, ref_clip=0.9)
    a_up, _ = virtual_velocity1(-3.0, 0.0, **args)  # e₁ < 0: α₁ = −(k₁ + k̄₁)e₁ − μ₁ > 6 m/s
    a_dn, _ = virtual_velocity1(3.0, 0.0, **args)
    assert a_up == 0.9 * 4.5 and a_dn == 0.9 * -4.5


def test_the_yaw_error_is_wrapped_and_roll_and_pitch_errors_are_not():
    """G4: ψ = 3.1 against ψ_d = −3.1 is an error of 6.2 − 2π = −0.083 rad, the short way round;
    the same numbers on roll or pitch are a plain difference (those never wrap)."""
    from quavmj.controllers.attitude import attitude_error1

    assert attitude_error1(3.1, -3.1, 2) == pytest.approx(6.2 - 2 * np.pi, abs=1e-15)
    assert attitude_error1(3.1, -3.1, 0) == attitude_error1(3.1, -3.1, 1) == pytest.approx(6.2, abs=1e-15)
