"""The realizable variant's pieces (controllers/realizable/, controllers/README.md §16), each against an
independent expectation: the physics mixer, closed forms, the reference model of eq. (1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quavmj.controllers.realizable.allocation import project_box, project_rotors
from quavmj.controllers.realizable.antiwindup import aux_advance
from quavmj.controllers.realizable.command_filter import filter_rate1, lag_inverse1
from quavmj.controllers.realizable.gains import (
    REALIZABLE_DEFAULTS,
    with_realizable_defaults,
)
from quavmj.controllers.realizable.predictor import lag_advance1, predict_agent
from quavmj.physics import reference_model as ref
from quavmj.physics.airframes import PRESETS, load_airframe
from quavmj.physics.rotors import lag_coefficients, mix, rotor_wrench


@pytest.mark.parametrize("preset", PRESETS)
def test_projection_is_what_the_airframes_mixer_realises(preset):
    """Random commands in and far outside the set: the projection equals the wrench of the physics
    mixer's rotor thrusts (quavmj.physics.rotors, written separately), and is unchanged inside."""
    af = load_airframe(preset)
    A, f_max = af.A, af.f_max
    Ainv = np.linalg.inv(A)[None]
    rng = np.random.default_rng(3)
    work, f = np.zeros((3, 4)), np.zeros((1, 4))
    inside = 0
    for _ in range(400):
        F = rng.uniform(-0.2, 1.3) * 4 * f_max
        tau = rng.normal(size=3) * af.torque_max * rng.choice([0.05, 0.5, 2.0])
        got = np.array(project_rotors(F, *tau, Ainv, f_max, 0, work))
        mix(F, *tau, Ainv, f_max, f, 0, np.zeros((3, 4)))
        want = np.array(rotor_wrench(A[None], f, 0))
        np.testing.assert_allclose(got, want, atol=1e-9 * 4 * f_max)
        thrusts = Ainv[0] @ got
        assert np.all(thrusts >= -1e-9) and np.all(thrusts <= f_max + 1e-9)
        if np.all((Ainv[0] @ np.r_[F, tau] >= 0) & (Ainv[0] @ np.r_[F, tau] <= f_max)):
            inside += 1
            assert tuple(got) == (F, *tau)
    assert 20 < inside < 380  # both cases were exercised


def test_projection_keeps_roll_pitch_before_yaw():
    """Thrust priority over yaw: a command whose yaw alone is infeasible keeps its roll/pitch exactly."""
    af = load_airframe("paper")
    Ainv = np.linalg.inv(af.A)[None]
    F, tx, ty = 2 * af.f_max, 0.3, -0.2
    Fr, txr, tyr, tzr = project_rotors(F, tx, ty, 50.0, Ainv, af.f_max, 0, np.zeros((3, 4)))
    assert (Fr, txr, tyr) == (F, tx, ty) and 0 < tzr < 50.0


def test_box_projection_and_nonfinite():
    assert project_box(60.0, 200.0, -300.0, 5.0, 48.0, 100.0, 100.0, 100.0) == (48.0, 100.0, -100.0, 5.0)
    assert project_box(float("nan"), 0.0, 0.0, 0.0, 48.0, 1.0, 1.0, 1.0) == (0.0, 0.0, 0.0, 0.0)


def test_auxiliary_system_is_the_exact_solution():
    """ζ̇ = −cζ + Δ with Δ held: ζ(h) = ζ₀e^{−ch} + Δ(1 − e^{−ch})/c; many steps reach Δ/c."""
    z0, d, c, h = 0.7, -3.0, 20.0, 0.001
    assert aux_advance(z0, d, c, h) == pytest.approx(z0 * math.exp(-c * h) + d * (1 - math.exp(-c * h)) / c, rel=1e-14)
    z = z0
    for _ in range(2000):
        z = aux_advance(z, d, c, h)
    assert z == pytest.approx(d / c, rel=1e-9)


def test_lag_inversion_makes_the_lagged_wrench_follow_the_filtered_command():
    """A first-order lag τ driven by c = ŵ + τṫ_f + g(t_f − ŵ) (ŵ: its exact state) tracks the filter
    output t_f with error decaying at g/τ; the lag driven by τ_d itself stays ~τ·rate behind."""
    tau, h, eta, gain = 0.145, 0.001, 0.01, 1.0
    decay, mean = lag_coefficients(tau, h)
    w = w_plain = tf = 0.0
    errs, plain = [], []
    for k in range(3000):
        td = 2.0 * math.sin(3.0 * k * h)  # the virtual control, 3 rad/s
        rate = filter_rate1(td, tf, eta)
        c = lag_inverse1(td, tf, rate, w, tau, gain)
        w, _ = lag_advance1(w, c, decay, mean)
        w_plain, _ = lag_advance1(w_plain, td, decay, mean)
        tf += h * rate
        if k > 1500:
            errs.append(abs(w - tf))
            plain.append(abs(w_plain - td))
    assert max(errs) < 2e-3 * 2.0  # the filter's Euler step only (exact inversion in continuous time)
    assert max(plain) > 0.5  # without it, the lag is 0.4 rad of phase at 3 rad/s
    assert lag_inverse1(1.5, 0.2, 9.0, 0.1, 0.0, 1.0) == 1.5  # no lag: the virtual control itself


def test_predictor_matches_the_reference_model_over_the_delay():
    """The state after D steps of buffered, lagged commands: the predictor against eq. (1) integrated
    by RK4 (quavmj.physics.reference_model) with the lag's exact step means. The commands change every
    step, so reading the buffer one slot off would show."""
    rng = np.random.default_rng(5)
    n, D, h, g, m = 1, 12, 0.001, 9.8, 1.4
    J = np.array([0.0211, 0.0219, 0.0366])
    tau = 0.02
    decay, meanf = lag_coefficients(tau, h)
    x0 = np.concatenate([rng.normal(size=3), rng.normal(size=3), rng.normal(size=3) * 0.2, rng.normal(size=3)])
    wa = np.array([[m * g, 0.1, -0.05, 0.02]])
    cmds = np.column_stack([m * g + rng.normal(size=D) * 3, rng.normal(size=(D, 3)) * 0.5])
    k = 40  # the step now: commands of steps k−D … k−1 sit in slots (k−D+j) mod (D+1)
    buf = np.zeros((D + 1, n, 4))
    for j in range(D):
        buf[(k - D + j) % (D + 1), 0] = cmds[j]
    buf[k % (D + 1), 0] = 1e3  # the slot of step k holds a stale command the predictor must not read
    pred, wpred = np.zeros((4, n, 3)), np.zeros((n, 4))
    zero = (0.0, 0.0, 0.0)
    predict_agent(0, k, D, x0[None, 0:3].copy(), x0[None, 3:6].copy(), x0[None, 6:9].copy(), x0[None, 9:12].copy(),
                  zero, zero, buf, wa, decay, meanf, m, *J, g, h, pred, wpred)
    w, means = wa[0].copy(), []
    for j in range(D):
        means.append(cmds[j] + (w - cmds[j]) * meanf)
        w = cmds[j] + (w - cmds[j]) * decay
    means = np.array(means)
    xs = ref.simulate(x0[None], h, means[:, None, 0], means[:, None, 1:], mass=np.array([m]), inertia=J[None], g=g)
    want = xs[-1, 0]
    np.testing.assert_allclose(wpred[0], w, rtol=1e-12)
    got = np.concatenate([pred[0, 0], pred[1, 0], pred[2, 0], pred[3, 0]])
    # first order in h (R held over each step): |error| ≈ D·h·(F/m)·|Σ̇|h = 1e-4 here
    np.testing.assert_allclose(got, want, atol=3e-4)
    assert np.abs(got - x0).max() > 1e-2  # and it moved: the prediction is not the measured state
    # the same buffer read one step late (what an off-by-one would do) is far outside that tolerance
    late = np.zeros_like(buf)
    for j in range(D):
        late[(k - D + j + 1) % (D + 1), 0] = cmds[j]
    late[(k - D) % (D + 1), 0] = cmds[0]
    predict_agent(0, k, D, x0[None, 0:3].copy(), x0[None, 3:6].copy(), x0[None, 6:9].copy(), x0[None, 9:12].copy(),
                  zero, zero, late, wa, decay, meanf, m, *J, g, h, pred, wpred)
    bad = np.concatenate([pred[0, 0], pred[1, 0], pred[2, 0], pred[3, 0]])
    assert np.abs(bad - want).max() > 3e-3


def test_realizable_defaults_replace_only_paper_defaults():
    from quavmj.controllers.params import AttitudeGains, ControllerGains

    g = with_realizable_defaults(ControllerGains(attitude=AttitudeGains(k3=7.0)))
    assert g.attitude.k3 == 7.0  # the user's value kept
    assert g.attitude.k4 == REALIZABLE_DEFAULTS[("attitude", "k4")]
    assert g.position.k1 == REALIZABLE_DEFAULTS[("position", "k1")]
    assert with_realizable_defaults(g) == g  # idempotent


def test_the_rate_loop_is_capped_against_the_lag():
    """k₄ ← min(k₄, LAG_BANDWIDTH/τ_m) per agent, k₃ scaled by the same factor, no lag: unchanged."""
    from quavmj.controllers.realizable.gains import LAG_BANDWIDTH, scale_to_lag

    g = np.ones((11, 3, 3))
    g[0], g[1] = 4.0, 20.0
    scale_to_lag(g, 0, 1, np.array([0.145, 0.02, 0.0]))
    np.testing.assert_allclose(g[1, 0], LAG_BANDWIDTH / 0.145)
    np.testing.assert_allclose(g[0, 0], 4.0 * (LAG_BANDWIDTH / 0.145) / 20.0)
    np.testing.assert_allclose(g[1, 1:], 20.0)  # 0.725 / 0.02 = 36 > 20: not capped; τ = 0: never
    np.testing.assert_allclose(g[0, 1:], 4.0)
    assert (g[2:] == 1.0).all()  # no other row touched


def test_the_attitude_trigger_floor_follows_the_loop_gains():
    """README §16.7 by hand: χ_Θ = (1 + k₃k₄)(1 + k₁k₂)·budget/g on the slowest axis, never below the
    paper's χ; at the variant's gains (1, 2, 4, 20) and 5 mm: 81·3·0.005/9.8 = 0.12398 rad/s²."""
    from quavmj.controllers.realizable.gains import trigger_threshold

    one = np.ones((2, 3))
    k4 = np.array([[20.0, 20.0, 20.0], [5.0, 20.0, 20.0]])  # agent 1's slowest axis: k₃k₄ = 4·5 = 20
    chi = trigger_threshold(np.full(2, 0.03), one, 2 * one, 4 * one, k4, 9.8, 0.005)
    np.testing.assert_allclose(chi, [81 * 3 * 0.005 / 9.8, 21 * 3 * 0.005 / 9.8], rtol=1e-12)
    assert trigger_threshold(np.full(2, 0.03), one, 2 * one, one, one, 9.8, 0.005).tolist() == [0.03, 0.03]


def test_the_variant_sets_its_trigger_floor_at_reset_only_where_chi_is_the_papers():
    """The record's χ_Θ after reset: the formula at the gains the lag left (k₄ = 0.725/τ_m), the user's χ
    kept, the paper variant untouched."""
    from quavmj.controllers.formation import FormationController
    from quavmj.controllers.interface import Airframe, Observation
    from quavmj.controllers.params import FormationParams, TriggerParams
    from quavmj.controllers.rows import TRG

    def chi_after_reset(params, tau):
        ctrl = FormationController(params)
        n = ctrl.n
        af = Airframe(np.full(n, 1.4), np.tile([0.0211, 0.0219, 0.0366], (n, 1)), np.full(n, 1e3),
                      np.full((n, 3), 1e3), 9.8, tau_m=np.full(n, tau))
        pos = np.asarray(ctrl.params.offsets, float)
        obs = Observation(pos, np.zeros((n, 3)), np.tile([0, 0, 0.5], (n, 1)), np.zeros((n, 3)), np.zeros(3),
                          np.zeros(3), np.zeros((n, 4)), np.zeros((n, 3, 3)), np.zeros(3))
        ctrl.reset(0.0, obs, af, ctrl.dt)
        return ctrl.kernel_args[0].trigger_att.params[TRG.chi]

    k4 = 0.725 / 0.065
    k3 = 4.0 * k4 / 20.0
    np.testing.assert_allclose(chi_after_reset(FormationParams(variant="realizable"), 0.065),
                               (1 + k3 * k4) * 3 * 0.005 / 9.8, rtol=1e-12)
    user = FormationParams(variant="realizable", trigger_att=TriggerParams(chi=0.05))
    assert np.all(chi_after_reset(user, 0.0) == 0.05)
    assert np.all(FormationController(FormationParams()).kernel_args[0].trigger_att.params[TRG.chi] == 0.03)
