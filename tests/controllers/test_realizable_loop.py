"""The realizable variant in closed loop on the eq.-(1) reference model (RK4, MuJoCo-free): against the
paper's kernel where the two must agree, and with a command delay and a lag it must compensate."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from quavmj.controllers.formation import FormationController
from quavmj.controllers.interface import Airframe, Observation
from quavmj.controllers.params import FormationParams
from quavmj.physics import reference_model as model

M, J = 1.4, np.array([0.0211, 0.0219, 0.0366])


def leader(t):
    w = np.pi / 8
    return (np.array([0.5 * np.sin(w * t), 0.5 * np.cos(w * t), 0.1 * t]),
            np.array([0.5 * w * np.cos(w * t), -0.5 * w * np.sin(w * t), 0.1]),
            np.array([-0.5 * w * w * np.sin(w * t), -0.5 * w * w * np.cos(w * t), 0.0]))


def fly(ctrl, duration, *, delay=0, tau=0.0, thrust_max=1e6, torque_max=1e6):
    """The loop of tests/controllers/test_controller_closed_loop.py with the command delayed ``delay`` steps and
    lagged (first order, exact over the step) by ``tau``; returns the tracking error (K, N)."""
    n, h = ctrl.n, ctrl.dt
    steps = round(duration / h)
    x = np.zeros((n, 12))
    x[:, 0:3] = np.asarray(ctrl.params.offsets) + np.array([0.05, -0.05, 0.02])
    x[:, 8] = 0.5  # start at ψ_d: this test is about the delay, not the yaw transient
    F, tau_c = np.zeros(n), np.zeros((n, 3))
    buf = [(np.full(n, M * 9.8), np.zeros((n, 3)))] * delay
    wF, wT = np.full(n, M * 9.8), np.zeros((n, 3))
    decay = np.exp(-h / tau) if tau > 0 else 0.0
    mean = (tau / h) * (1 - decay) if tau > 0 else 0.0
    af = Airframe(np.full(n, M), np.tile(J, (n, 1)), np.full(n, thrust_max), np.full((n, 3), torque_max), 9.8,
                  tau_m=np.full(n, tau))
    err = np.empty((steps, n))
    for k in range(steps):
        t = k * h
        y0, y0d, y0dd = leader(t)
        obs = Observation(x[:, 0:3].copy(), x[:, 3:6].copy(), x[:, 6:9].copy(), x[:, 9:12].copy(), y0, y0d,
                          np.zeros((n, 4)), np.zeros((n, 3, 3)), y0dd)
        if k == 0:
            ctrl.reset(t, obs, af, h)
        ctrl.step(k, t, obs, F, tau_c)
        buf.append((F.copy(), tau_c.copy()))
        cF, cT = buf.pop(0)
        aF, aT = cF + (wF - cF) * mean, cT + (wT - cT) * mean
        wF, wT = cF + (wF - cF) * decay, cT + (wT - cT) * decay
        err[k] = np.linalg.norm(x[:, 0:3] - (y0 + np.asarray(ctrl.params.offsets)), axis=1)
        x = model.rk4_step(x, h, aF, aT, mass=M, inertia=J)
    return err


def _params(**kw):
    return FormationParams(variant="realizable", **kw)


def test_without_lag_delay_or_limits_the_variant_is_the_paper_law():
    """No lag, no delay, a set that never binds: the variant's command is the paper's kernel's (same
    gains, the trigger's floor left at the paper's χ) to rounding (its drives are J·(J⁻¹τ) instead of
    u_Θ), so every mechanism is inert there."""
    from quavmj.controllers.realizable.params import RealizableParams

    real = FormationController(_params(realizable=RealizableParams(trigger_budget=0.0)))
    paper = FormationController(dataclasses.replace(real.params, variant="paper"))
    assert real.kernel is not paper.kernel
    e_real = fly(real, 0.6)
    e_paper = fly(paper, 0.6)
    np.testing.assert_allclose(e_real, e_paper, rtol=1e-7, atol=1e-10)


@pytest.mark.slow  # several seconds of Python loop
def test_the_predictor_carries_a_20_ms_command_delay():
    """20 ms between command and actuator. With an exact prediction the delayed loop is the undelayed
    one shifted by D h (controllers/README.md §16.4): the predictor's run stays closer to the undelayed run shifted
    by 20 steps than the same controller with the predictor off (the law on the measured state)."""
    D = 20
    ref = fly(FormationController(_params()), 3.0)
    on = fly(FormationController(_params(command_delay=0.02)), 3.0, delay=D)
    off_params = _params(command_delay=0.02)
    off = fly(FormationController(dataclasses.replace(
        off_params, realizable=dataclasses.replace(off_params.realizable, predictor=False))), 3.0, delay=D)
    assert np.isfinite(on).all()
    d_on = np.abs(on[D:] - ref[:-D]).max()
    d_off = np.abs(off[D:] - ref[:-D]).max() if np.isfinite(off).all() else np.inf
    assert d_on < 0.5 * d_off, (d_on, d_off)


@pytest.mark.slow
def test_the_lag_inversion_carries_a_100_ms_actuator_lag():
    """A 100 ms first-order lag on the whole wrench: the variant, told τ_m at reset (lag model, inversion,
    rate loop capped at k₄ = 7.25), converges to the formation."""
    told = fly(FormationController(_params()), 6.0, tau=0.1)
    assert np.isfinite(told).all() and told[-500:].max() < 0.02, told[-500:].max()


def test_the_thrust_lag_is_inverted_through_its_command_filter():
    """README §16.3 on the thrust: step 0 commands F_d(0) (filter started at it, lag model empty);
    step 1, with the lag model at F_d(0) and the filter not yet moved, c = F_d(0) + (τ/η)(F_d(1) − F_d(0)),
    η = max(eta_cmd, τ/thrust_lead): the lead capped (here at 2.5 for τ = 50 ms, 5 for eta_cmd alone).
    F_d is what the same controller commands with the inversion off (identical up to step 1)."""
    from quavmj.controllers.realizable.params import RealizableParams

    tau, eta, n, h = 0.05, 0.01, 4, 0.001

    def two_steps(lead):
        from quavmj.controllers.params import TriggerParams

        ctrl = FormationController(_params(realizable=RealizableParams(eta_cmd=eta, thrust_lead=lead),
                                           trigger_p=TriggerParams(mode="time")))  # F moves every step
        af = Airframe(np.full(n, M), np.tile(J, (n, 1)), np.full(n, 1e6), np.full((n, 3), 1e6), 9.8,
                      tau_m=np.full(n, tau))
        x = np.zeros((n, 12))
        x[:, 0:3] = np.asarray(ctrl.params.offsets) + np.array([0.05, -0.05, 0.02])
        x[:, 8] = 0.5
        F, tq, out = np.zeros(n), np.zeros((n, 3)), []
        for k in range(2):
            y0, y0d, y0dd = leader(k * h)
            obs = Observation(x[:, 0:3].copy(), x[:, 3:6].copy(), x[:, 6:9].copy(), x[:, 9:12].copy(), y0, y0d,
                              np.zeros((n, 4)), np.zeros((n, 3, 3)), y0dd)
            if k == 0:
                ctrl.reset(0.0, obs, af, h)
            ctrl.step(k, k * h, obs, F, tq)
            out.append(F.copy())
        return out

    (f0, f1), (c0, c1), (_, d1) = two_steps(0.0), two_steps(2.5), two_steps(10.0)
    assert abs(f1[0] - f0[0]) > 1e-3  # agent 0's desired thrust moved (the others rest): the lead is exercised
    np.testing.assert_allclose(c0, f0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(c1, f0 + 2.5 * (f1 - f0), rtol=1e-9, atol=1e-12)  # η_F = τ/2.5 = 20 ms
    np.testing.assert_allclose(d1, f0 + (tau / eta) * (f1 - f0), rtol=1e-9, atol=1e-12)  # η_F = eta_cmd
