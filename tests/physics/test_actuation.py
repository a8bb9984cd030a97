"""Commands and disturbances written into MuJoCo: both modes, clipping reported, bad shapes."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from quavmj.physics import reference_model as ref
from quavmj.physics import wrench_callback as stage_forces
from quavmj.physics.actuation import apply, apply_kernel
from quavmj.physics.scene import build_scene
from quavmj.physics.scene_config import SceneConfig
from quavmj.physics.state import PlantState, read_state

EULER = np.array([[0.3, -0.2, 0.7], [-0.4, 0.25, -2.0], [0.0, 0.0, 0.0]])
THRUST = np.array([10.0, 20.0, 13.72])
TORQUE = np.array([[0.1, -0.2, 0.05], [-1.0, 0.5, 0.3], [0.0, 0.0, 0.0]])
D1 = np.array([[0.3, -0.5, 1.2], [-1.0, 0.2, 0.4], [0.0, 0.0, 0.0]])
D2 = np.array([[1.0, -2.0, 0.5], [0.3, 0.7, -1.5], [0.0, 0.1, 0.0]])


def _scene(actuation="actuators", **kw):
    scene = build_scene(SceneConfig(n_agents=3, init_euler=EULER, actuation=actuation, **kw))
    state = PlantState.empty(3)
    read_state(scene, state)
    return scene, state


def _disturbance_wrench(scene):
    force, torque = ref.disturbance_wrench(D1, D2, EULER, mass=scene.mass, inertia=scene.inertia)
    return np.hstack([force, torque])


def test_actuator_mode_writes_ctrl_and_only_the_disturbance_into_xfrc():
    scene, state = _scene()
    scene.data.xfrc_applied[:] = 7.0  # xfrc persists in MuJoCo: the agents' rows must be overwritten
    assert apply(scene, state, THRUST, TORQUE, D1, D2) == 0
    ctrl = scene.data.ctrl.reshape(3, 4)
    np.testing.assert_array_equal(ctrl[:, 0], THRUST)
    np.testing.assert_array_equal(ctrl[:, 1:], TORQUE)
    np.testing.assert_allclose(scene.data.xfrc_applied[scene.body_id], _disturbance_wrench(scene), atol=1e-15)


def test_wrench_mode_writes_the_disturbance_into_xfrc_and_the_callback_the_command():
    scene, state = _scene("wrench")
    assert apply(scene, state, THRUST, TORQUE, D1, D2) == 0
    assert stage_forces.installed()
    np.testing.assert_allclose(scene.data.xfrc_applied[scene.body_id], _disturbance_wrench(scene), atol=1e-15)
    mujoco.mj_forward(scene.model, scene.data)  # runs mjcb_control, as every RK4 stage does
    R = ref.rotation_matrix(EULER)
    dof = scene.qvel_adr[:, None] + np.arange(6)
    # free joint: world force at the COM, then the torque in the body frame
    expected = np.hstack([THRUST[:, None] * R[:, :, 2], TORQUE])
    np.testing.assert_allclose(scene.data.qfrc_applied[dof], expected, atol=1e-14)


def test_the_callback_ignores_data_it_did_not_prepare():
    scene, _ = _scene("wrench")
    other = mujoco.MjModel.from_xml_string(
        '<mujoco><size nuserdata="60"/><worldbody><body><freejoint/><geom size=".1"/></body></worldbody></mujoco>'
    )
    data = mujoco.MjData(other)
    data.userdata[:] = 3.0  # plausible numbers, but no quavmj header
    mujoco.mj_forward(other, data)
    np.testing.assert_array_equal(data.qfrc_applied, 0.0)


def test_another_mjcb_control_is_not_replaced_silently(monkeypatch):
    monkeypatch.setattr(stage_forces, "_installed", None)
    previous = mujoco.get_mjcb_control()

    def theirs(m, d):
        pass

    mujoco.set_mjcb_control(theirs)
    try:
        with pytest.raises(RuntimeError, match="wrench actuation needs MuJoCo's mjcb_control"):
            stage_forces.install()
    finally:
        mujoco.set_mjcb_control(previous)


def test_both_modes_give_the_same_accelerations():
    qacc = []
    for actuation in ("actuators", "wrench"):
        scene, state = _scene(actuation)
        apply(scene, state, THRUST, TORQUE, D1, D2)
        mujoco.mj_forward(scene.model, scene.data)
        qacc.append(scene.data.qacc.copy())
    np.testing.assert_allclose(qacc[0], qacc[1], rtol=0, atol=1e-12)


@pytest.mark.parametrize("actuation", ["actuators", "wrench"])
def test_saturation_is_clipped_and_flagged(actuation):
    scene, state = _scene(actuation, thrust_max=[48.0, 30.0, 48.0], torque_max=[[5, 5, 5], [1, 1, 1], [5, 5, 2]])
    thrust = np.array([60.0, 30.0, -1.0])
    torque = np.array([[0.0, 0.0, 0.0], [0.5, -1.5, 0.0], [0.0, 0.0, 2.5]])
    clipped = np.zeros(3, dtype=bool)
    assert apply(scene, state, thrust, torque, np.zeros((3, 3)), np.zeros((3, 3)), clipped) == 3
    np.testing.assert_array_equal(clipped, [True, True, True])
    applied_F = np.array([48.0, 30.0, 0.0])
    applied_tau = np.array([[0.0, 0.0, 0.0], [0.5, -1.0, 0.0], [0.0, 0.0, 2.0]])
    mujoco.mj_forward(scene.model, scene.data)
    if actuation == "actuators":
        force = scene.data.actuator_force.reshape(3, 4)
        np.testing.assert_array_equal(force[:, 0], applied_F)
        np.testing.assert_array_equal(force[:, 1:], applied_tau)
        np.testing.assert_array_equal(scene.data.ctrl.reshape(3, 4)[:, 0], applied_F)
    else:
        R = ref.rotation_matrix(EULER)
        force = scene.data.qfrc_applied[scene.qvel_adr[:, None] + np.arange(3)]
        np.testing.assert_allclose(force, applied_F[:, None] * R[:, :, 2], atol=1e-14)
        torque = scene.data.qfrc_applied[scene.qvel_adr[:, None] + np.arange(3, 6)]
        np.testing.assert_allclose(torque, applied_tau, atol=1e-14)
    # In range again: flags drop.
    assert apply(scene, state, np.full(3, 10.0), np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)), clipped) == 0
    assert not clipped.any()


def test_non_finite_command_is_clipped_and_flagged_not_passed_on():
    scene, state = _scene()
    clipped = np.zeros(3, dtype=bool)
    thrust = np.array([np.nan, 10.0, 10.0])
    torque = np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0], [0.0, 0.0, 0.0]])
    assert apply(scene, state, thrust, torque, np.zeros((3, 3)), np.zeros((3, 3)), clipped) == 2
    np.testing.assert_array_equal(clipped, [True, True, False])
    assert np.isfinite(scene.data.ctrl).all()


def test_compiled_kernel_writes_the_hand_computed_commands_and_the_reference_wrench():
    """Independent values, not the kernel's own py_func: agent 0 in range, agent 1 below every
    limit (thrust < 0, torques < −limit), agent 2 above them; the limits of this scene are 48 N
    and 100 N m. The applied commands are clip(cmd) by hand, the disturbance rows the reference
    model's wrench (m D₁, R(Σ) J D₂), the wrench table the layout of quavmj.physics.wrench_callback.
    Tolerance: the reference wrench and the kernel differ by rounding only (measured 6.9e-18 on
    entries of 1e-2 to 2 here; bound 1e-15)."""
    thrust = np.array([13.72, -1.0, 60.0])
    torque = np.array([[0.1, -0.2, 0.05], [-150.0, -101.0, -100.5], [150.0, 101.0, 100.5]])
    F = np.array([13.72, 0.0, 48.0])
    tau = np.array([[0.1, -0.2, 0.05], [-100.0, -100.0, -100.0], [100.0, 100.0, 100.0]])
    for actuation in ("actuators", "wrench"):
        scene, state = _scene(actuation)
        d = scene.data
        d.xfrc_applied[:] = 7.0
        clipped = np.zeros(3, dtype=bool)
        n = apply_kernel(d.ctrl, d.xfrc_applied, d.userdata, scene.body_id, scene.qvel_adr, scene.ctrl_adr, state.R,
                         scene.mass, scene.inertia, thrust, torque, scene.thrust_max, scene.torque_max,
                         D1, D2, scene.wrench_mode, clipped)
        assert n == 2, actuation
        np.testing.assert_array_equal(clipped, [False, True, True])
        np.testing.assert_allclose(d.xfrc_applied[scene.body_id], _disturbance_wrench(scene), rtol=0, atol=1e-15)
        if actuation == "actuators":
            np.testing.assert_array_equal(d.ctrl.reshape(3, 4), np.hstack([F[:, None], tau]))
        else:
            head, row = stage_forces.HEADER, stage_forces.ROW
            np.testing.assert_array_equal(d.userdata[:4], [stage_forces.MAGIC, 3, scene.model.nbody, 18])
            rows = d.userdata[head: head + 3 * row].reshape(3, row)
            np.testing.assert_array_equal(rows[:, :6], np.column_stack([scene.body_id, scene.qvel_adr, F, tau]))


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("thrust", np.zeros(2), r"thrust: expected shape \(3,\), got \(2,\)"),
        ("torque", np.zeros((3, 2)), r"torque: expected shape \(3, 3\)"),
        ("D1", np.zeros((2, 3)), r"D1: expected shape \(3, 3\)"),
        ("D2", np.zeros(3), r"D2: expected shape \(3, 3\)"),
        ("D1", np.array([[0, 0, 0], [0, np.nan, 0], [0, 0, 0]]), r"D1\[1\]: disturbance must be finite"),
        ("clipped", np.zeros(3), r"clipped: expected a bool array"),
    ],
)
def test_bad_shapes_raise_before_writing(field, value, message):
    scene, state = _scene()
    kwargs = dict(thrust=THRUST, torque=TORQUE, D1=D1, D2=D2, clipped=np.zeros(3, dtype=bool))
    kwargs[field] = value
    with pytest.raises(ValueError, match=message):
        apply(scene, state, **kwargs)
    np.testing.assert_array_equal(scene.data.ctrl, 0.0)


def test_the_wrench_callback_passes_its_self_test_on_this_build():
    """The probed mjData field offsets are verified by flying the callback against the motors."""
    from quavmj.physics import wrench_callback

    ok, why = wrench_callback.self_test()
    assert ok, why


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_a_failed_self_test_falls_back_to_the_actuators_with_a_warning(monkeypatch):
    import quavmj
    from quavmj.physics import wrench_callback

    monkeypatch.setattr(wrench_callback, "self_test", lambda: (False, "offsets not found"))
    with pytest.warns(RuntimeWarning, match=r"physics.actuation: the wrench path failed its self-test.*offsets not found"):
        res = quavmj.run("paper", overrides={"duration": 0.05, "physics.actuation": "wrench"})
    assert res.ok and res.summary["actuation"] == "actuators"
