"""Focused tests, each able to fail on one frame or sign convention (controllers/README.md §1–§2)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from quavmj.physics import reference_model as ref
from quavmj.physics.actuation import apply
from quavmj.physics.scene import build_scene
from quavmj.physics.scene_config import SceneConfig
from quavmj.physics.state import PlantState, read_state

EULER = np.array([[0.3, -0.2, 0.7], [-0.4, 0.25, -2.0]])
J = np.array([0.0211, 0.0219, 0.0366])


def _step(scene, state, thrust, torque, D1=None, D2=None, steps=1):
    n = scene.n
    D1 = np.zeros((n, 3)) if D1 is None else np.asarray(D1, float)
    D2 = np.zeros((n, 3)) if D2 is None else np.asarray(D2, float)
    for _ in range(steps):
        apply(scene, state, thrust, torque, D1, D2)
        mujoco.mj_step(scene.model, scene.data)
        read_state(scene, state)


def test_hover_thrust_m_g_holds_altitude():
    mass = np.array([1.0, 1.4, 2.5])
    scene = build_scene(SceneConfig(n_agents=3, mass=mass, gravity=9.8))
    state = PlantState.empty(3)
    read_state(scene, state)
    p0 = state.pos.copy()
    _step(scene, state, mass * 9.8, np.zeros((3, 3)), steps=1000)
    np.testing.assert_allclose(state.pos, p0, rtol=0, atol=1e-10)
    np.testing.assert_allclose(state.vel, 0.0, atol=1e-10)


def test_thrust_acts_along_body_z_after_a_rotation():
    scene = build_scene(SceneConfig(n_agents=2, init_euler=EULER, gravity=0.0))
    state = PlantState.empty(2)
    read_state(scene, state)
    F = np.array([10.0, 20.0])
    apply(scene, state, F, np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)))
    mujoco.mj_forward(scene.model, scene.data)
    qacc = scene.data.qacc.reshape(2, 6)
    expected = ref.rotation_matrix(EULER)[:, :, 2] * (F / 1.4)[:, None]
    np.testing.assert_allclose(qacc[:, 0:3], expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(qacc[:, 3:6], 0.0, atol=1e-12)  # through the COM: no rotation


def test_free_joint_angular_velocity_is_body_frame():
    # Yawed +90 deg: body x = world y. qvel[3:6] = (1, 0, 0) must turn the body about world y.
    euler = np.array([[0.0, 0.0, np.pi / 2]])
    scene = build_scene(SceneConfig(n_agents=1, init_euler=euler, init_omega=[[1.0, 0, 0]], gravity=0.0, sensors=True))
    state = PlantState.empty(1)
    read_state(scene, state)
    np.testing.assert_allclose(state.omega, [[1.0, 0, 0]])
    np.testing.assert_allclose(scene.data.sensor("quad_0/gyro").data, [1.0, 0, 0], atol=1e-12)
    _step(scene, state, [0.0], np.zeros((1, 3)), steps=100)  # 0.1 s, torque-free, J diag: spins about x_B
    R0 = ref.rotation_matrix(euler[0])
    Rx = ref.rotation_matrix([0.1, 0.0, 0.0])
    np.testing.assert_allclose(state.R[0], R0 @ Rx, atol=1e-9)  # body-frame rate: R' = R [w]
    assert np.abs(state.R[0] - Rx @ R0).max() > 0.05  # the world-frame reading would differ


def test_pure_world_force_gives_acceleration_d1_and_no_rotation():
    D1 = np.array([[0.3, -0.5, 1.2], [-1.0, 0.2, 0.4]])
    scene = build_scene(SceneConfig(n_agents=2, init_euler=EULER, gravity=0.0, mass=[1.4, 0.9]))
    state = PlantState.empty(2)
    read_state(scene, state)
    p0, R0 = state.pos.copy(), state.R.copy()
    _step(scene, state, np.zeros(2), np.zeros((2, 3)), D1=D1, steps=500)
    t = 0.5
    np.testing.assert_allclose(state.pos, p0 + 0.5 * D1 * t**2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(state.vel, D1 * t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(state.omega, 0.0, atol=1e-14)
    np.testing.assert_allclose(state.R, R0, atol=1e-14)


def test_world_torque_r_j_d2_gives_body_angular_acceleration_d2():
    D2 = np.array([[1.0, -2.0, 0.5], [0.3, 0.7, -1.5]])
    scene = build_scene(SceneConfig(n_agents=2, init_euler=EULER, gravity=0.0))
    state = PlantState.empty(2)
    read_state(scene, state)
    apply(scene, state, np.zeros(2), np.zeros((2, 3)), np.zeros((2, 3)), D2)
    mujoco.mj_forward(scene.model, scene.data)
    qacc = scene.data.qacc.reshape(2, 6)
    np.testing.assert_allclose(qacc[:, 3:6], D2, rtol=0, atol=1e-12)  # body-frame angular acceleration
    np.testing.assert_allclose(qacc[:, 0:3], 0.0, atol=1e-12)  # at the COM: no translation


def test_gyroscopic_term_omega_cross_j_omega():
    omega = np.array([[2.0, 3.0, -1.0], [-0.5, 4.0, 2.5]])
    scene = build_scene(SceneConfig(n_agents=2, init_euler=EULER, init_omega=omega, gravity=0.0))
    mujoco.mj_forward(scene.model, scene.data)
    qacc = scene.data.qacc.reshape(2, 6)
    np.testing.assert_allclose(qacc[:, 3:6], -np.cross(omega, J * omega) / J, rtol=1e-12, atol=1e-12)


def test_euler_rates_follow_h_sigma_omega():
    omega = np.array([[0.8, -0.6, 1.1], [-1.2, 0.4, 0.7]])
    h = 1e-3
    scene = build_scene(SceneConfig(n_agents=2, init_euler=EULER, init_omega=omega, gravity=0.0))
    state = PlantState.empty(2)
    read_state(scene, state)
    eul, om = [state.euler.copy()], [state.omega.copy()]
    for _ in range(200):
        _step(scene, state, np.zeros(2), np.zeros((2, 3)))
        eul.append(state.euler.copy())
        om.append(state.omega.copy())
    eul, om = np.unwrap(np.array(eul), axis=0), np.array(om)
    rate = (eul[2:] - eul[:-2]) / (2 * h)  # central difference, error h^2/6 |Sigma'''| ~ 1e-6 here
    expected = np.einsum("knij,knj->kni", ref.euler_rate_matrix(eul[1:-1]), om[1:-1])
    np.testing.assert_allclose(rate, expected, rtol=0, atol=1e-5)


def test_agents_do_not_affect_each_other():
    init = dict(n_agents=3, init_euler=np.vstack([EULER, [0.1, 0.1, 0.1]]), init_omega=np.full((3, 3), 0.5))
    runs = []
    for wild in (False, True):
        scene = build_scene(SceneConfig(**init))
        state = PlantState.empty(3)
        read_state(scene, state)
        thrust = np.full(3, 13.72)
        torque = np.zeros((3, 3))
        D1 = np.zeros((3, 3))
        if wild:  # agent 0 alone gets a large thrust, torque and disturbance
            thrust[0], torque[0], D1[0] = 40.0, [2.0, -1.0, 0.5], [5.0, 5.0, 5.0]
        _step(scene, state, thrust, torque, D1=D1, steps=300)
        runs.append((state.pos.copy(), state.R.copy()))
    (pa, Ra), (pb, Rb) = runs
    assert np.abs(pa[0] - pb[0]).max() > 0.1  # agent 0 did move differently
    np.testing.assert_array_equal(pa[1:], pb[1:])
    np.testing.assert_array_equal(Ra[1:], Rb[1:])


@pytest.mark.parametrize("n", [1, 64])
@pytest.mark.parametrize("actuation", ["actuators", "wrench"])
def test_n_agent_scenes_compile_and_step(n, actuation):
    scene = build_scene(SceneConfig(n_agents=n, actuation=actuation))
    assert scene.n == n and scene.model.nbody == 1 + n and scene.model.nq == 7 * n
    assert scene.model.nu == (4 * n if actuation == "actuators" else 0)
    state = PlantState.empty(n)
    read_state(scene, state)
    p0 = state.pos.copy()
    _step(scene, state, np.full(n, 1.4 * 9.8), np.zeros((n, 3)), steps=20)
    np.testing.assert_allclose(state.pos, p0, atol=1e-12)
    assert len({tuple(p) for p in np.round(p0, 6)}) == n  # distinct default start positions
