"""Observers of controllers/README.md §5 on exact double-integrator data with a known disturbance."""

import math

import numpy as np
import pytest

from quavmj.controllers.observer import check_hurwitz, epsilon1, is_hurwitz, switch_time
from quavmj.controllers.offline import simulate_observer
from quavmj.controllers.params import FormationParams, ObserverParams
from quavmj.controllers.records import pack

H = 1e-3


def _data(duration):
    """p(t) analytic; D(t) known; drive b = p'' − D sampled at t_k. p(0) is up to 2.8 m from 0."""
    t = np.arange(0.0, duration, H)
    p = np.stack([np.sin(t) + 1.0, np.cos(2 * t) + 1.8, 0.5 * t**2 - 1.0], -1)
    a = np.stack([-np.sin(t), -4 * np.cos(2 * t), np.ones_like(t)], -1)
    D = np.stack([0.5 * np.sin(0.4 * t), np.ones_like(t), -0.3 * np.cos(0.3 * t)], -1)
    return t, p[:, None, :], (a - D)[:, None, :], D


def test_epsilon_schedule_eq14():
    ts = switch_time(2.0, 80.0)
    assert math.isclose(ts, math.log(80) / (2 * math.log(3)), rel_tol=1e-15)
    assert math.isclose(ts, 1.9943, abs_tol=1e-4)
    e = lambda t, fixed=0: epsilon1(t, 2.0, 80.0, ts, fixed)  # noqa: E731
    assert e(0.0) == 1.0
    assert math.isclose(e(1.0), 9.0, rel_tol=1e-13)  # 3^(2·1)
    assert math.isclose(e(ts - 1e-12), 80.0, rel_tol=1e-9)  # continuous at t_s
    assert e(ts) == 80.0 and e(5.0) == 80.0
    assert e(0.0, fixed=1) == 80.0


@pytest.mark.parametrize("fixed", [False, True])
def test_estimate_converges_to_known_disturbance(fixed):
    t, y, drive, D = _data(4.0)
    x = simulate_observer(t, y, drive, fixed=fixed)
    late = t > 3.0
    # ramp-lag bound ḋ_max γ₂/(γ₃ε₀) = 0.2·3/(1.5·80) = 0.005
    assert np.abs(x[late, 2, 0] - D[late]).max() < 0.01
    assert np.abs(x[late, 0, 0] - y[late, 0]).max() < 1e-6


def test_tgeso_cold_start_peak_two_orders_below_fixed_gain_eso():
    t, y, drive, D = _data(1.0)
    peak = {}
    for fixed in (False, True):
        x = simulate_observer(t, y, drive, fixed=fixed)  # cold: x̂(0) = 0
        peak[fixed] = np.abs(x[:, 2, 0] - D).max()
    assert peak[True] > 1000.0  # thousands of m/s² (controllers/README.md §14)
    assert peak[False] < 100.0  # tens
    assert peak[True] / peak[False] >= 100.0


def test_warm_start_does_not_peak():
    t, y, drive, D = _data(1.0)
    x0 = np.zeros((3, 1, 3))
    x0[0] = y[0]
    x0[1] = [[np.cos(0.0), -2 * np.sin(0.0), 0.0]]
    x = simulate_observer(t, y, drive, fixed=True, x0=x0)
    assert np.abs(x[:, 2, 0] - D).max() < 2.0


@pytest.mark.parametrize("gamma", [(1, 1, 1.5), (1, 3, 25), (1, 10, 100)])
def test_paper_literal_gains_are_rejected_as_not_hurwitz(gamma):
    assert not is_hurwitz(gamma)
    with pytest.raises(ValueError, match=r"observer_p\.gamma.*agent 0.*not Hurwitz"):
        pack(FormationParams(observer_p=ObserverParams(gamma=gamma)))
    with pytest.raises(ValueError, match=r"observer_att\.gamma.*not Hurwitz"):
        pack(FormationParams(observer_att=ObserverParams(gamma=gamma, mode="fixed",
                                                    innovation="hinv")))
    pack(FormationParams(observer_p=ObserverParams(gamma=gamma, allow_non_hurwitz=True)))


def test_corrected_and_linear_readings_are_hurwitz():
    assert is_hurwitz((1, 3, 1.5))
    assert is_hurwitz((1, 3, 25), eps=80.0, linear=True)  # controllers/README.md §5: linear reading is Hurwitz
    check_hurwitz("g", np.array([[1.0, 3.0, 1.5]]), [[1.0, 80.0]], linear=False)


def test_literal_conventional_eso_diverges_fast():
    t, y, drive, D = _data(0.1)
    x = simulate_observer(t, y, drive, fixed=True, gamma=(1, 3, 25))
    err = np.abs(x[:, 2, 0] - D).max(axis=1)
    assert err[t <= 0.08].max() > 10.0 and err[-1] > 1e3


def test_forward_euler_is_less_accurate_than_trap():
    t, y, drive, D = _data(4.0)
    late = t > 3.0
    errs = {d: np.abs(simulate_observer(t, y, drive, disc=d)[late, 2, 0] - D[late]).max()
            for d in ("trap", "euler")}
    assert errs["euler"] > 2 * errs["trap"]


def test_the_attitude_observer_steps_across_plus_minus_pi_by_the_short_way():
    """A yaw measurement just across ±π from the estimate is an innovation of 0.02 rad, not
    −2π + 0.02 (G4): the estimate moves a little towards it, and the disturbance estimate with it."""
    from quavmj.controllers.observer import eso_attitude1

    h, L1, L2, L3 = 1e-3, 240.0, 19200.0, 512000.0
    level = (1.0, 0.0, 1.0, 0.0, 0.0)  # cφ, sφ, cθ, sθ, tθ at Σ = 0
    x1, zero = (0.0, 0.0, math.pi - 0.01), (0.0, 0.0, 0.0)
    y = (0.0, 0.0, -math.pi + 0.01)
    x1n, x2n, x3n = eso_attitude1(x1, zero, zero, y, level, zero, L1, L2, L3, h, 0, 1)
    innovation = 0.02
    assert x1n[2] - x1[2] == pytest.approx(h * (0.5 * h * L2 * innovation + L1 * innovation), rel=1e-9)
    assert x2n[2] == pytest.approx(h * L2 * innovation, rel=1e-9)
    assert x3n[2] == pytest.approx(h * L3 * innovation, rel=1e-9)
    # the same step away from the seam: identical increments (the wrap changes nothing else)
    a, b, c = eso_attitude1((0.0, 0.0, 0.5), zero, zero, (0.0, 0.0, 0.52), level, zero, L1, L2, L3, h, 0, 1)
    assert (a[2] - 0.5, b[2], c[2]) == pytest.approx((x1n[2] - x1[2], x2n[2], x3n[2]), rel=1e-9)
