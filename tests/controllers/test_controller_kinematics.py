"""Kinematics of controllers/README.md §1: the per-agent products H w, H⁻¹ w, Hᵀ w and R e₃ the
controller calls, against the reference model's matrices (written independently, in numpy) and
hand values; the yaw wrap."""

import numpy as np

from quavmj.controllers import kinematics as kin
from quavmj.physics import reference_model as model

RNG = np.random.default_rng(3)
EULER = np.column_stack([RNG.uniform(-1.2, 1.2, 8), RNG.uniform(-1.2, 1.2, 8), RNG.uniform(-3, 3, 8)])


def _trig(e):
    """cφ, sφ, cθ, sθ, tθ, cψ, sψ of one agent, as the attitude law stores them."""
    phi, th, psi = e
    return np.cos(phi), np.sin(phi), np.cos(th), np.sin(th), np.tan(th), np.cos(psi), np.sin(psi)


def _apply(product, e, w):
    cphi, sphi, cth, sth, tth, _, _ = _trig(e)
    fourth = sth if product is kin.h_inv_apply3 else tth
    return np.array(product(cphi, sphi, cth, fourth, *w))


def test_h_inverse_undoes_h():
    for e in EULER:
        w = RNG.normal(size=3)
        np.testing.assert_allclose(_apply(kin.h_inv_apply3, e, _apply(kin.h_apply3, e, w)), w, atol=1e-12)
        np.testing.assert_allclose(_apply(kin.h_apply3, e, _apply(kin.h_inv_apply3, e, w)), w, atol=1e-12)


def test_hand_values_at_known_angles():
    e = np.array([np.pi / 6, np.pi / 4, 0.3])
    s, c = 0.5, np.sqrt(3) / 2  # sin, cos of 30°
    H = np.array([[1, s * 1.0, c * 1.0], [0, c, -s], [0, s * np.sqrt(2), c * np.sqrt(2)]])
    for j in range(3):  # H's columns: H applied to the unit vectors
        np.testing.assert_allclose(_apply(kin.h_apply3, e, np.eye(3)[j]), H[:, j], atol=1e-12)
    cases = {(0.0, 0.0, 0.0): (0, 0, 1), (0.0, np.pi / 2, 0.0): (1, 0, 0), (np.pi / 2, 0.0, 0.0): (0, -1, 0),
             (np.pi / 2, 0.0, np.pi / 2): (1, 0, 0)}
    for (phi, th, psi), axis in cases.items():
        cphi, sphi, cth, sth, _, cpsi, spsi = _trig((phi, th, psi))
        np.testing.assert_allclose(kin.thrust_axis3(cphi, sphi, cth, sth, cpsi, spsi), axis, atol=1e-15)


def test_componentwise_products_match_the_reference_models_matrices():
    H, R = model.euler_rate_matrix(EULER), model.rotation_matrix(EULER)
    for i, e in enumerate(EULER):
        w = RNG.normal(size=3)
        np.testing.assert_allclose(_apply(kin.h_apply3, e, w), H[i] @ w, atol=1e-12)
        np.testing.assert_allclose(_apply(kin.h_inv_apply3, e, w), np.linalg.solve(H[i], w), atol=1e-12)
        np.testing.assert_allclose(_apply(kin.h_t_apply3, e, w), H[i].T @ w, atol=1e-12)
        cphi, sphi, cth, sth, _, cpsi, spsi = _trig(e)
        np.testing.assert_allclose(kin.thrust_axis3(cphi, sphi, cth, sth, cpsi, spsi), R[i, :, 2], atol=1e-14)


def test_wrap_angle_range():
    a = np.array([0.0, np.pi, -np.pi, 3 * np.pi / 2, -3 * np.pi / 2, 7.0])
    np.testing.assert_allclose(kin.wrap_angle(a), [0, np.pi, np.pi, -np.pi / 2, np.pi / 2, 7 - 2 * np.pi],
                               atol=1e-12)
