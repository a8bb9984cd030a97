"""Kinematics of controllers/README.md §1: R, H, H⁻¹, the component-wise products and the yaw wrap."""

import numpy as np

from quavmj.physics import reference_model as model
from quavmj.controllers import kinematics as kin

RNG = np.random.default_rng(3)
EULER = np.column_stack([RNG.uniform(-1.2, 1.2, 8), RNG.uniform(-1.2, 1.2, 8), RNG.uniform(-3, 3, 8)])


def test_h_times_h_inverse_is_identity():
    H, Hi = kin.euler_rate_matrix(EULER), kin.euler_rate_matrix_inv(EULER)
    np.testing.assert_allclose(H @ Hi, np.broadcast_to(np.eye(3), H.shape), atol=1e-12)
    np.testing.assert_allclose(Hi @ H, np.broadcast_to(np.eye(3), H.shape), atol=1e-12)


def test_hand_values_at_known_angles():
    e = np.array([[np.pi / 6, np.pi / 4, 0.3]])
    H = kin.euler_rate_matrix(e)[0]
    s, c = 0.5, np.sqrt(3) / 2  # sin, cos of 30°
    expected = np.array([[1, s * 1.0, c * 1.0], [0, c, -s], [0, s * np.sqrt(2), c * np.sqrt(2)]])
    np.testing.assert_allclose(H, expected, atol=1e-12)
    R = kin.rotation_matrix(np.array([[0.0, 0.0, np.pi / 2]]))[0]
    np.testing.assert_allclose(R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)


def test_componentwise_products_match_matrices_and_reference_model():
    w = RNG.normal(size=(8, 3))
    H, Hi = kin.euler_rate_matrix(EULER), kin.euler_rate_matrix_inv(EULER)
    tr = kin.euler_trig(EULER)
    np.testing.assert_allclose(kin.h_apply(tr, w), np.einsum("nij,nj->ni", H, w), atol=1e-12)
    np.testing.assert_allclose(kin.h_inv_apply(tr, w), np.einsum("nij,nj->ni", Hi, w), atol=1e-12)
    np.testing.assert_allclose(kin.h_t_apply(tr, w), np.einsum("nji,nj->ni", H, w), atol=1e-12)
    np.testing.assert_allclose(kin.rotation_matrix(EULER), model.rotation_matrix(EULER), atol=1e-14)
    np.testing.assert_allclose(H, model.euler_rate_matrix(EULER), atol=1e-14)
    np.testing.assert_allclose(kin.thrust_axis(kin.euler_trig(EULER)), model.rotation_matrix(EULER)[:, :, 2], atol=1e-14)


def test_wrap_angle_range():
    a = np.array([0.0, np.pi, -np.pi, 3 * np.pi / 2, -3 * np.pi / 2, 7.0])
    np.testing.assert_allclose(kin.wrap_angle(a), [0, np.pi, np.pi, -np.pi / 2, np.pi / 2, 7 - 2 * np.pi],
                               atol=1e-12)
