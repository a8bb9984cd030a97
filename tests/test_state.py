"""State read-out: R from qpos (not the stale xmat), ZYX Euler angles, compiled vs reference path."""

from __future__ import annotations

import mujoco
import numpy as np

from quavmj.physics import reference_model as ref
from quavmj.physics.scene import SceneConfig, build_scene, euler_to_quat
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


def test_compiled_kernel_equals_the_python_reference_path():
    scene = _random_scene(n=5, seed=2)
    mujoco.mj_step(scene.model, scene.data, 3)
    a, b = PlantState.empty(5), PlantState.empty(5)
    args = (scene.data.qpos, scene.data.qvel, scene.qpos_adr, scene.qvel_adr)
    read_state_kernel(*args, a.pos, a.vel, a.quat, a.R, a.euler, a.omega)
    getattr(read_state_kernel, "py_func", read_state_kernel)(*args, b.pos, b.vel, b.quat, b.R, b.euler, b.omega)
    for name in ("pos", "vel", "quat", "R", "euler", "omega"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-15, err_msg=name)


def test_empty_state_has_the_documented_shapes():
    s = PlantState.empty(7)
    assert s.n == 7
    assert (s.pos.shape, s.vel.shape, s.quat.shape, s.R.shape, s.euler.shape, s.omega.shape) == (
        (7, 3), (7, 3), (7, 4), (7, 3, 3), (7, 3), (7, 3))
