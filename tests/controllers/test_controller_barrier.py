"""The barrier helper of controllers/README.md §6 at hand-chosen e, k."""

import math

import numpy as np

from quavmj.controllers.barrier import barrier_scalar


def _terms(e, ka, kb, kad, kbd, beta=0.5, dk=0.01, dc=1.5, dd=1.5, clip=0.999):
    return [float(o) for o in barrier_scalar(e, ka, kb, kad, kbd, beta, dk, dc, dd, clip)]


def test_positive_error_uses_upper_width():
    k, kbar, ninv, chi, mu, margin = _terms(0.5, 2.0, 1.0, 0.4, -0.1)
    assert k == 2.0
    assert math.isclose(kbar, 0.4 / 2.0 + 0.01, rel_tol=1e-14)
    assert math.isclose(ninv, 4.0 - 0.25, rel_tol=1e-14)
    assert math.isclose(chi, 1.0 / (2.25 * 4.0 - 0.25), rel_tol=1e-14)  # 1/8.75
    assert math.isclose(mu, 0.5 * (1 / 8.75) * math.tanh(0.25 / 8.75**2) / 1.0, rel_tol=1e-12)
    assert math.isclose(margin, 1.5, rel_tol=1e-14)


def test_negative_and_zero_error_use_lower_width():
    k, kbar, ninv, chi, mu, margin = _terms(-0.5, 2.0, 1.0, 0.4, -0.1)
    assert (k, margin) == (1.0, 0.5)
    assert math.isclose(kbar, 0.11, rel_tol=1e-14)
    assert math.isclose(ninv, 0.75, rel_tol=1e-14)
    assert math.isclose(chi, 0.5, rel_tol=1e-14)  # 1/(2.25 - 0.25)
    assert math.isclose(mu, -0.5 * 0.5 * math.tanh(0.0625), rel_tol=1e-12)
    k0, *_, mu0, _ = _terms(0.0, 2.0, 1.0, 0.0, 0.0)
    assert (k0, mu0) == (1.0, 0.0)


def test_guard_g5_keeps_terms_finite_when_crossed():
    k, kbar, ninv, chi, mu, margin = _terms(1.5, 1.0, 1.0, 0.0, 0.0)
    assert math.isclose(ninv, 1.0 - 0.999**2, rel_tol=1e-12)
    assert math.isclose(chi, 1.0 / (2.25 - 0.999**2), rel_tol=1e-12)
    assert margin == -0.5
    assert np.isfinite([kbar, mu]).all()
