"""Eq. (52) z-up with guards G1, G2 (controllers/README.md §7), through the extraction stage the loop runs."""

import numpy as np

from quavmj.controllers.extraction import extraction_stage
from quavmj.controllers.records import ExtractionRecord
from quavmj.controllers.signals import C_F, C_SD, N_SIGNALS
from quavmj.physics import reference_model as model


def _extract(u, psi, tilt_clamp=True, tilt_max=0.9 * np.pi / 6, u3_min=0.2 * 9.8, m=1.4):
    n = u.shape[0]
    X = ExtractionRecord(np.stack([np.full(n, m), np.full(n, psi), np.full(n, u3_min), np.full(n, tilt_max)]), int(tilt_clamp))
    F, sig = np.zeros(n), np.zeros((n, N_SIGNALS))
    extraction_stage(X, np.ascontiguousarray(u, dtype=float), F, sig)
    np.testing.assert_array_equal(sig[:, C_F], F)
    return F, sig[:, C_SD:C_SD + 3]


def test_round_trip_reproduces_u_when_no_guard_is_active():
    rng = np.random.default_rng(7)
    u = np.column_stack([rng.uniform(-2, 2, 50), rng.uniform(-2, 2, 50), rng.uniform(8, 12, 50)])
    for psi in (0.0, 0.5, -2.5):
        F, sd = _extract(u, psi)
        assert np.all(np.abs(sd[:, :2]) < 0.9 * np.pi / 6)  # no clamp active
        np.testing.assert_allclose(sd[:, 2], psi)
        vec = (F / 1.4)[:, None] * model.rotation_matrix(sd)[:, :, 2]
        np.testing.assert_allclose(vec, u, atol=1e-12)


def test_hover_and_hand_values():
    F, sd = _extract(np.array([[0.0, 0.0, 9.8], [9.8, 0.0, 9.8]]), 0.0)
    np.testing.assert_allclose(F[0], 1.4 * 9.8)
    np.testing.assert_allclose(sd[0], [0, 0, 0], atol=1e-15)
    # u = (g, 0, g) at ψ = 0 asks for θ = 45°: clamped to 27°; the vertical part is kept.
    np.testing.assert_allclose(sd[1, 1], 0.9 * np.pi / 6)
    np.testing.assert_allclose(F[1] * np.cos(sd[1, 1]), 1.4 * 9.8)
    F2, sd2 = _extract(np.array([[9.8, 0.0, 9.8]]), 0.0, tilt_clamp=False)
    np.testing.assert_allclose(sd2[0, 1], np.pi / 4)


def test_guard_g2_floors_the_vertical_demand():
    F, sd = _extract(np.array([[0.0, 0.0, -5.0]]), 0.3)
    np.testing.assert_allclose(F, 1.4 * 0.2 * 9.8)
    assert F[0] > 0
