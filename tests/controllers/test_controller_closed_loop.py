"""Closed loop of the formation controller on the eq.-(1) reference model (RK4, MuJoCo-free),
paper scenario of controllers/README.md §3."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from quavmj.controllers.formation import FormationController
from quavmj.controllers.interface import Observation
from quavmj.controllers.params import FormationParams, TriggerParams
from quavmj.physics import reference_model as model

# controllers/README.md §3 nominal disturbance table (agents 0..3).
A1 = np.array([[0.3, 1.2, 1.3], [1.2, 1.3, 1.1], [1.2, 1.1, 1.2], [1.1, 1.3, 1.2]])
W1 = np.array([[0.4, 0.3, 0.5], [0.1, 0.2, 0.4], [0.3, 0.3, 0.3], [0.4, 0.3, 0.5]])
A2 = np.array([[1.1, 1.2, 1.2], [1.1, 1.1, 1.1], [1.3, 1.1, 1.2], [1.4, 1.2, 1.3]])
W2 = np.array([[0.5, 0.1, 0.4], [0.2, 0.3, 0.1], [0.3, 0.1, 0.4], [0.5, 0.2, 0.1]])


def leader(t: float) -> tuple[np.ndarray, np.ndarray]:
    """y₀(t) and its analytic derivative (controllers/README.md §3)."""
    w = np.pi / 8
    return (np.array([0.5 * np.sin(w * t), 0.5 * np.cos(w * t), 0.1 * t]),
            np.array([0.5 * w * np.cos(w * t), -0.5 * w * np.sin(w * t), 0.1]))


def run_paper(params: FormationParams, duration: float) -> dict[str, np.ndarray]:
    """controllers/README.md §11 loop on eq. (1) with RK4; D₂ torque held in the world frame over the step."""
    ctrl = FormationController(params)
    n, h = ctrl.n, ctrl.dt
    steps = int(round(duration / h))
    mass, inertia = 1.4, np.array([0.0211, 0.0219, 0.0366])
    x = np.zeros((n, 12))
    x[:, 0:3] = np.asarray(params.offsets)
    thrust, torque = np.zeros(n), np.zeros((n, 3))
    log = {k: np.empty((steps, n, 3)) for k in ("pos", "ref", "vel", "euler", "omega",
                                                 "dist_p", "dist_att", "d_hat_p", "d_hat_att")}
    log["signals"] = np.empty((steps, *ctrl.signals.shape))
    for k in range(steps):
        t = k * h
        y0, y0d = leader(t)
        obs = Observation(x[:, 0:3].copy(), x[:, 3:6].copy(), x[:, 6:9].copy(), x[:, 9:12].copy(),
                          y0, y0d)
        if k == 0:
            ctrl.reset(t, obs)
        ctrl.step(k, t, obs, thrust, torque)
        d1, d2 = A1 * np.sin(W1 * t), A2 * np.cos(W2 * t)
        force, wtorque = model.disturbance_wrench(d1, d2, x[:, 6:9], mass=mass, inertia=inertia)
        log["pos"][k], log["vel"][k], log["euler"][k], log["omega"][k] = (
            obs.pos, obs.vel, obs.euler, obs.omega)
        log["ref"][k] = y0 + np.asarray(params.offsets)
        log["dist_p"][k], log["dist_att"][k] = d1, d2
        log["signals"][k] = ctrl.signals
        x = model.rk4_step(x, h, thrust, torque, force, wtorque, mass=mass, inertia=inertia)
    log["t"] = np.arange(steps) * h
    log["counts_p"], log["counts_att"] = ctrl.counts()["p"], ctrl.counts()["att"]
    log["layout"] = ctrl.signal_layout
    log["leader"] = np.array([leader(t)[0] for t in log["t"]])
    return log


def min_margins(log, params: FormationParams) -> dict[str, float]:
    """Distance to the nearest bound per constraint group over the run (negative = violated)."""
    b = params.constraints.evaluate(log["t"], log["leader"], 4)
    out = {}
    for g, x in zip(("p1", "p2", "att1", "att2"), ("pos", "vel", "euler", "omega")):
        lo, hi = b[g]
        out[g] = float(np.min(np.minimum(log[x] - lo, hi - log[x])))
    return out


def _params(mode: str = "aetm") -> FormationParams:
    return FormationParams(trigger_p=TriggerParams(mode=mode), trigger_att=TriggerParams(mode=mode))


@pytest.fixture(scope="module")
def paper_3s():
    """The first 3 s of the paper scenario (AETM), shared by the tests that read it."""
    p = _params()
    return p, run_paper(p, 3.0)


def test_first_three_seconds_hold_constraints_and_converge(paper_3s):
    p, log = paper_3s
    margins = min_margins(log, p)
    assert all(m > 0 for m in margins.values()), margins
    assert margins["p1"] > 1.9 and margins["p2"] > 1.5 and margins["att2"] > 1.5
    err = np.linalg.norm(log["pos"] - log["ref"], axis=2)
    np.testing.assert_allclose(err[0], 0.5, atol=1e-12)  # every agent starts 0.5 m off
    assert err[-1].max() < 0.05
    sd = log["signals"][:, :, log["layout"]["sigma_d"]]
    # G1 is active for Q1 at t = 0 (45° demand) and the tilt stays below π/6.
    np.testing.assert_allclose(np.abs(sd[0, 0, :2]).max(), 0.9 * np.pi / 6)
    assert np.abs(log["euler"][:, :, :2]).max() < np.pi / 6
    # After t_s the position estimate follows the true disturbance.
    late = log["t"] > 2.5
    dhat = log["signals"][late][:, :, log["layout"]["dist_est_p"]]
    assert np.abs(dhat - log["dist_p"][late]).max() < 0.1
    thrust = log["signals"][:, :, log["layout"]["thrust"]]
    assert thrust.min() > 0


def test_the_attitude_disturbance_estimate_follows_the_true_one_after_t_s(paper_3s):
    """As the position one does: after t_s (ln ε₀ / (κ ln(1+κ)) = 1.99 s for the paper's κ = 2,
    ε₀ = 80) the attitude observer's D̂_Θ = x̂₃ follows the true D₂ = A₂ cos(W₂t) (amplitudes 1.1-1.4
    rad/s²) within 0.1 rad/s² (measured: 0.018 after 2.5 s; an observer driven by u − f_Θ instead
    of u + f_Θ is off by more than 1)."""
    from quavmj.controllers.observer import switch_time

    p, log = paper_3s
    assert switch_time(p.observer_att.kappa, p.observer_att.eps0) < 2.0
    late = log["t"] > 2.5
    dhat = log["signals"][late][:, :, log["layout"]["dist_est_att"]]
    assert np.abs(dhat - log["dist_att"][late]).max() < 0.1


def test_the_attitude_observer_is_driven_by_the_models_input_while_the_rates_are_large():
    """The observer's known drive must be the model's b_Θ = u_Θ + f_Θ (f_Θ = −J⁻¹(Ω × JΩ)): a
    wrong drive is absorbed into D̂_Θ as soon as the rates are large, which under the TGESO is only
    before t_s. So the fixed-gain ESO (ε ≡ ε₀ from t = 0) over the first second, rates up to 10 rad/s:
    |D̂_Θ − D₂| stays below 3 rad/s² after its first 50 ms (measured 1.72 here; driven by
    u_Θ − f_Θ it is 22-59 rad/s²)."""
    p = _params()
    p = dataclasses.replace(p, observer_att=dataclasses.replace(p.observer_att, mode="fixed"))
    log = run_paper(p, 1.0)
    assert np.abs(log["omega"]).max() > 8.0  # the gyroscopic term is not negligible here
    after = log["t"] >= 0.05
    dhat = log["signals"][after][:, :, log["layout"]["dist_est_att"]]
    assert np.abs(dhat - log["dist_att"][after]).max() < 3.0


@pytest.mark.slow
def test_paper_scenario_40s_tracks_holds_constraints_and_orders_triggers():
    counts = {}
    for mode in ("aetm", "fixed", "time"):
        p = _params(mode)
        log = run_paper(p, 40.0)
        margins = min_margins(log, p)
        assert all(m > 0 for m in margins.values()), (mode, margins)
        err = np.linalg.norm(log["pos"] - log["ref"], axis=2)
        assert err[log["t"] >= 10.0].max() < 0.01, mode
        counts[mode] = (log["counts_p"][1], log["counts_att"][1])
    assert counts["time"] == (40000, 40000)
    for loop in (0, 1):
        assert counts["time"][loop] > counts["fixed"][loop] > counts["aetm"][loop], counts


def test_the_compiled_controller_holds_an_exact_hover_on_the_reference_model():
    """A closed form instead of the same source compiled twice: the leader at rest, every agent on
    its slot at rest with yaw ψ_d, no disturbance. Every error is zero, so (44) reduces to g e₃,
    (52) to F = m g and (65) to τ = 0, and eq. (1) keeps the state where it is.
    Tolerances from a measured rounding bound (this machine, 300 steps): F − m g = 0 exactly
    (1.4 · 9.8 is computed once either way); |τ| ≤ 8.8e-15 N m (the trig of ψ_d = 0.5 through H,
    H⁻¹ leaves ~1e-16 rad/s² in the attitude law, times J and the gains); the state drifts
    1.2e-13 from its start (RK4 rounding of τ ≈ 1e-14 integrated over 0.3 s). The bounds below
    are about 100× those. What breaks the equilibrium fails by orders more (gravity compensation with
    the wrong sign: F far from m g); terms that vanish at zero error and level attitude are the
    other tests' to check."""
    p = _params()
    ctrl = FormationController(p)
    n, h = ctrl.n, ctrl.dt
    mass, inertia = 1.4, np.array([0.0211, 0.0219, 0.0366])
    y0, y0d = np.array([0.3, -0.2, 1.0]), np.zeros(3)
    x = np.zeros((n, 12))
    x[:, 0:3] = np.asarray(p.offsets) + y0
    x[:, 8] = 0.5  # ψ = ψ_d (FormationParams.psi_d)
    x0 = x.copy()
    thrust, torque = np.zeros(n), np.zeros((n, 3))
    zero = np.zeros((n, 3))
    for k in range(300):
        obs = Observation(x[:, 0:3].copy(), x[:, 3:6].copy(), x[:, 6:9].copy(), x[:, 9:12].copy(), y0, y0d)
        if k == 0:
            ctrl.reset(0.0, obs)
        ctrl.step(k, k * h, obs, thrust, torque)
        np.testing.assert_array_equal(thrust, np.full(n, mass * 9.8), err_msg=f"step {k}")
        assert np.abs(torque).max() < 1e-12, (k, torque)
        force, wtorque = model.disturbance_wrench(zero, zero, x[:, 6:9], mass=mass, inertia=inertia)
        x = model.rk4_step(x, h, thrust, torque, force, wtorque, mass=mass, inertia=inertia)
    assert np.abs(x - x0).max() < 1e-11


def test_literal_signs_of_44_65_cross_a_barrier_within_a_quarter_second():
    """Correction #5 (controllers/README.md §13): the paper's + signs on 3μ and (β/2)N⁻¹ diverge at about 0.22 s."""
    p = dataclasses.replace(_params(), literal_signs=True)
    with np.errstate(all="ignore"):
        log = run_paper(p, 0.3)
    lay = log["layout"]
    m = np.concatenate([log["signals"][:, :, lay[g]] for g in
                        ("margin_p2", "margin_att1", "margin_att2")], axis=2).min(axis=(1, 2))
    crossed = np.flatnonzero(~(m > 0))
    assert crossed.size and 0.1 < log["t"][crossed[0]] < 0.25
    ok = run_paper(_params(), 0.3)["signals"][:, :, lay["margin_att2"]]
    assert ok.min() > 1.5
