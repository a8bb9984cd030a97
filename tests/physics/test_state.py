"""State read-out: R from qpos (not the stale xmat), ZYX Euler angles of hand-made attitudes."""

from __future__ import annotations

import mujoco
import numpy as np

from quavmj.physics import reference_model as ref
from quavmj.physics.scene import build_scene, euler_to_quat
from quavmj.physics.scene_config import SceneConfig
from quavmj.physics.state import PlantState, read_state, read_state_kernel


def _random_scene(n=6, seed=0, integrator="Euler"):
    rng = np.random.default_rng(seed)
    config = SceneConfig(
        n_agents=n,
        init_euler=rng.uniform([-3, -1.5, -3], [3, 1.5, 3], (n, 3)),
        init_omega=rng.normal(scale=2.0, size=(n, 3)),
        init_vel=rng.normal(size=(n, 3)),
        integrator=integrator,
    )
    return build_scene(config)


def test_rotation_comes_from_qpos_not_the_stale_xmat():
    scene = _random_scene()
    state = PlantState.empty(scene.n)
    mujoco.mj_step(scene.model, scene.data, 10)
    read_state(scene, state)
    qpos = scene.data.qpos.reshape(scene.n, 7)
    for i in range(scene.n):
        M = np.empty(9)
        mujoco.mju_quat2Mat(M, qpos[i, 3:7] / np.linalg.norm(qpos[i, 3:7]))
        np.testing.assert_allclose(state.R[i], M.reshape(3, 3), atol=1e-15)
    # After mj_step (Euler), xmat still describes the state before the step.
    stale = scene.data.xmat[scene.body_id].reshape(-1, 3, 3)
    assert np.abs(stale - state.R).max() > 1e-4
    np.testing.assert_allclose(state.pos, qpos[:, 0:3], atol=0)
    np.testing.assert_allclose(state.vel, scene.data.qvel.reshape(-1, 6)[:, 0:3], atol=0)
    np.testing.assert_allclose(state.omega, scene.data.qvel.reshape(-1, 6)[:, 3:6], atol=0)


def test_euler_angles_are_zyx_and_consistent_with_r():
    scene = _random_scene(n=8, seed=1)
    state = PlantState.empty(scene.n)
    read_state(scene, state)
    np.testing.assert_allclose(ref.rotation_matrix(state.euler), state.R, atol=1e-14)
    assert (np.abs(state.euler[:, 1]) <= np.pi / 2).all()


def test_gimbal_lock_gives_finite_angles():
    # theta = +-pi/2: rounding can push the asin argument past 1; it is clipped (no NaN).
    euler = np.array([[0.2, np.pi / 2, 0.1], [0.0, -np.pi / 2, 0.0]])
    q = euler_to_quat(euler) * (1 + 1e-15)
    qpos = np.hstack([np.zeros((2, 3)), q]).ravel()
    state = PlantState.empty(2)
    read_state_kernel(qpos, np.zeros(12), np.array([0, 7]), np.array([0, 6]), state.pos, state.vel,
                      state.quat, state.R, state.euler, state.omega)
    assert np.isfinite(state.euler).all()
    np.testing.assert_allclose(state.euler[:, 1], [np.pi / 2, -np.pi / 2], atol=1e-7)
    np.testing.assert_allclose(state.R, ref.rotation_matrix(euler), atol=1e-7)


def _axis_quat(axis, angle):
    q = np.empty(4)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, float), angle)
    return q


def test_read_out_of_hand_made_attitudes_against_mujocos_own_conversions():
    """Independent values, not the kernel's own py_func: each attitude is composed by MuJoCo as
    q = q_z(ψ) q_y(θ) q_x(φ) (ZYX), so the read-out must return (φ, θ, ψ) themselves, R must be
    MuJoCo's mju_quat2Mat, and pos, vel and Ω the qpos/qvel slots they name (distinct values: a
    swapped slot shows). Tolerances from the rounding measured here: Euler angles 1.1e-15 rad,
    R 4.4e-16 (a few ulp): bounds 1e-14 and 4e-15."""
    cases = [(0.4, -0.3, 2.5), (-1.2, 0.7, -3.0), (0.0, 1.2, 0.1), (2.9, -1.4, -0.2), (0.1, 0.2, 0.3)]
    n = len(cases)
    qpos, qvel = np.zeros(7 * n), np.zeros(6 * n)
    for i, (phi, th, psi) in enumerate(cases):
        zy, q = np.empty(4), np.empty(4)
        mujoco.mju_mulQuat(zy, _axis_quat([0, 0, 1], psi), _axis_quat([0, 1, 0], th))
        mujoco.mju_mulQuat(q, zy, _axis_quat([1, 0, 0], phi))
        qpos[7 * i: 7 * i + 7] = [i + 0.1, -i - 0.2, 2 * i + 0.3, *q]
        qvel[6 * i: 6 * i + 6] = np.arange(6) + 10 * i + 1
    s = PlantState.empty(n)
    read_state_kernel(qpos, qvel, np.arange(n) * 7, np.arange(n) * 6, s.pos, s.vel, s.quat, s.R, s.euler, s.omega)
    np.testing.assert_allclose(s.euler, cases, rtol=0, atol=1e-14)
    M = np.empty(9)
    for i in range(n):
        mujoco.mju_quat2Mat(M, qpos[7 * i + 3: 7 * i + 7])
        np.testing.assert_allclose(s.R[i], M.reshape(3, 3), rtol=0, atol=4e-15, err_msg=f"agent {i}")
    q6 = qvel.reshape(n, 6)
    np.testing.assert_array_equal(s.pos, qpos.reshape(n, 7)[:, 0:3])
    np.testing.assert_array_equal(s.vel, q6[:, 0:3])
    np.testing.assert_array_equal(s.omega, q6[:, 3:6])


def test_empty_state_has_the_documented_shapes():
    s = PlantState.empty(7)
    assert s.n == 7
    assert (s.pos.shape, s.vel.shape, s.quat.shape, s.R.shape, s.euler.shape, s.omega.shape) == (
        (7, 3), (7, 3), (7, 4), (7, 3, 3), (7, 3), (7, 3))
