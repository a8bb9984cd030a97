"""Scene composition, options, initial state, reset and input validation."""

from __future__ import annotations

from importlib.resources import files

import mujoco
import numpy as np
import pytest

from quavmj.physics import reference_model as ref
from quavmj.physics.scene import build_scene, euler_to_quat
from quavmj.physics.scene_config import SceneConfig
from quavmj.physics.state import PlantState, read_state


def test_quad_part_carries_exactly_the_paper_inertial_and_collides_with_nothing():
    scene = build_scene(SceneConfig(n_agents=2))
    m = scene.model
    np.testing.assert_array_equal(scene.mass, [1.4, 1.4])
    np.testing.assert_array_equal(scene.inertia, [[0.0211, 0.0219, 0.0366]] * 2)
    np.testing.assert_array_equal(m.body_ipos[scene.body_id], 0.0)  # COM at the body origin
    np.testing.assert_array_equal(m.body_iquat[scene.body_id], [[1, 0, 0, 0]] * 2)
    assert m.body_mass.sum() == pytest.approx(2.8, abs=0)  # geoms and frames are massless
    assert (m.geom_contype == 0).all() and (m.geom_conaffinity == 0).all()
    assert [m.body(int(b)).name for b in scene.body_id] == ["quad_0/", "quad_1/"]
    assert m.nbody == 3  # world + one body per quad: core is flattened into the attachment frame
    site = m.site("quad_0/com")
    assert site.bodyid[0] == scene.body_id[0]
    np.testing.assert_array_equal(site.pos, 0.0)


def test_actuators_on_the_com_site_with_documented_ranges():
    config = SceneConfig(n_agents=2, thrust_max=[48.0, 30.0], torque_max=[[5, 5, 5], [1, 2, 3]])
    scene = build_scene(config)
    m = scene.model
    assert m.nu == 8
    for i in range(2):
        a = scene.ctrl_adr[i]
        names = [m.actuator(int(a + k)).name for k in range(4)]
        assert names == [f"quad_{i}/thrust", f"quad_{i}/tau_x", f"quad_{i}/tau_y", f"quad_{i}/tau_z"]
        np.testing.assert_array_equal(m.actuator_gear[a : a + 4], np.eye(6)[2:6])
        assert (m.actuator_trntype[a : a + 4] == mujoco.mjtTrn.mjTRN_SITE).all()
        np.testing.assert_array_equal(m.actuator_ctrlrange[a], [0.0, config.thrust_max[i]])
        np.testing.assert_array_equal(m.actuator_ctrlrange[a + 1 : a + 4, 1], config.torque_max[i])
        np.testing.assert_array_equal(m.actuator_ctrlrange[a + 1 : a + 4, 0], -config.torque_max[i])
    # The XML's ranges are the config defaults.
    xml = (files("quavmj.assets") / "quadrotor.xml").read_text()
    assert 'ctrlrange="0 48"' in xml and xml.count('ctrlrange="-100 100"') == 3
    np.testing.assert_array_equal(SceneConfig().thrust_max, 48.0)
    np.testing.assert_array_equal(SceneConfig().torque_max, 100.0)


def test_wrench_mode_has_no_actuators():
    scene = build_scene(SceneConfig(n_agents=3, actuation="wrench"))
    assert scene.model.nu == 0 and scene.wrench_mode
    np.testing.assert_array_equal(scene.ctrl_adr, -1)


@pytest.mark.parametrize("integrator", ["RK4", "Euler", "implicit", "implicitfast"])
def test_options(integrator):
    scene = build_scene(SceneConfig(n_agents=1, integrator=integrator, timestep=0.002, gravity=9.81))
    opt = scene.model.opt
    assert opt.integrator == getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    assert opt.timestep == scene.h == 0.002
    np.testing.assert_array_equal(opt.gravity, [0, 0, -9.81])
    assert opt.density == 0 and opt.viscosity == 0  # no drag unless asked for


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_fluid_switch_turns_on_air_and_slows_a_falling_quad():
    finals = []
    for fluid in (False, True):
        scene = build_scene(SceneConfig(n_agents=1, fluid=fluid))
        assert (scene.model.opt.density, scene.model.opt.viscosity) == ((1.225, 1.8e-5) if fluid else (0, 0))
        mujoco.mj_step(scene.model, scene.data, 1000)
        finals.append(scene.data.qvel[2])
    assert finals[0] == pytest.approx(-9.8, rel=1e-9)
    assert finals[0] < finals[1] < 0


def test_default_scenario_start_and_per_agent_overrides():
    config = SceneConfig(mass=[1.0, 1.4, 1.8, 2.2], inertia=[[0.01, 0.02, 0.025]] * 4)
    scene = build_scene(config)
    np.testing.assert_array_equal(config.init_pos, [[1, -1, 0], [-1, 1, 0], [2, -2, 0], [-2, 2, 0]])
    np.testing.assert_array_equal(scene.model.body_mass[scene.body_id], [1.0, 1.4, 1.8, 2.2])
    np.testing.assert_array_equal(scene.model.body_inertia[scene.body_id], config.inertia)
    np.testing.assert_array_equal(scene.mass, config.mass)


def test_initial_state_round_trips_and_reset_restores_it():
    rng = np.random.default_rng(3)
    config = SceneConfig(
        n_agents=5,
        init_pos=rng.normal(size=(5, 3)),
        init_euler=rng.uniform([-3, -1.5, -3], [3, 1.5, 3], (5, 3)),
        init_vel=rng.normal(size=(5, 3)),
        init_omega=rng.normal(size=(5, 3)),
    )
    scene = build_scene(config)
    state = PlantState.empty(5)
    read_state(scene, state)
    np.testing.assert_allclose(state.pos, config.init_pos, atol=1e-15)
    np.testing.assert_allclose(state.euler, config.init_euler, atol=1e-12)
    np.testing.assert_allclose(state.R, ref.rotation_matrix(config.init_euler), atol=1e-14)
    np.testing.assert_allclose(state.vel, config.init_vel, atol=1e-15)
    np.testing.assert_allclose(state.omega, config.init_omega, atol=1e-15)

    scene.data.xfrc_applied[scene.body_id] = 1.0
    scene.data.ctrl[:] = 3.0
    mujoco.mj_step(scene.model, scene.data, 50)
    scene.reset()
    assert scene.data.time == 0
    np.testing.assert_array_equal(scene.data.xfrc_applied, 0.0)
    np.testing.assert_array_equal(scene.data.ctrl, 0.0)
    read_state(scene, state)
    np.testing.assert_allclose(state.euler, config.init_euler, atol=1e-12)
    np.testing.assert_allclose(state.omega, config.init_omega, atol=1e-15)
    np.testing.assert_allclose(scene.data.xpos[scene.body_id], config.init_pos, atol=1e-14)  # forwarded


def test_euler_to_quat_is_the_zyx_rotation():
    e = np.array([[0.3, -0.2, 0.7], [-2.5, 1.2, 3.0]])
    q = euler_to_quat(e)
    for qi, Ri in zip(q, ref.rotation_matrix(e)):
        M = np.empty(9)
        mujoco.mju_quat2Mat(M, qi)
        np.testing.assert_allclose(M.reshape(3, 3), Ri, atol=1e-15)


def test_assets_load_through_importlib_resources():
    quad = mujoco.MjModel.from_xml_string((files("quavmj.assets") / "quadrotor.xml").read_text())
    assert quad.body("core").mass[0] == 1.4 and quad.nu == 4
    arena = mujoco.MjModel.from_xml_string((files("quavmj.assets") / "arena.xml").read_text())
    assert arena.ncam >= 1 and arena.nlight >= 1
    assert arena.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and arena.opt.timestep == 0.001
    assert arena.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT  # contact-free flight


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(n_agents=0), r"n_agents: must be an integer >= 1, got 0"),
        (dict(n_agents=-2), r"n_agents"),
        (dict(n_agents=2.5), r"n_agents"),
        (dict(n_agents=3, init_pos=np.zeros((4, 3))), r"init_pos: expected shape \(3, 3\).*got \(4, 3\)"),
        (dict(n_agents=2, init_euler=np.zeros(3)), r"init_euler: expected shape \(2, 3\)"),
        (dict(n_agents=2, mass=[1.4]), r"mass: expected shape \(2,\)"),
        (dict(n_agents=2, inertia=[[0.02, 0.02, 0.03]]), r"inertia: expected shape \(2, 3\)"),
        (dict(n_agents=3, mass=[1.4, 1.4, -1.0]), r"mass\[2\]: must be > 0 and finite, got -1.0"),
        (dict(n_agents=2, mass=[0.0, 1.4]), r"mass\[0\]: must be > 0"),
        (dict(n_agents=2, mass=[np.inf, 1.4]), r"mass\[0\]"),
        (dict(n_agents=2, inertia=[[0.02, 0.02, 0.03], [0.02, 0.0, 0.03]]), r"inertia\[1, 1\]: must be > 0"),
        (dict(n_agents=2, inertia=[[0.02, 0.02, 0.03], [0.01, 0.01, 0.05]]), r"inertia\[1\].*triangle"),
        (dict(n_agents=2, init_pos=[[0, 0, 0], [0, np.nan, 0]]), r"init_pos\[1, 1\]: initial state must be finite"),
        (dict(n_agents=1, init_vel=[[np.inf, 0, 0]]), r"init_vel\[0, 0\]"),
        (dict(n_agents=1, init_omega=[[0, 0, np.nan]]), r"init_omega\[0, 2\]"),
        (dict(n_agents=1, init_euler=[[0, np.nan, 0]]), r"init_euler\[0, 1\]"),
        (dict(n_agents=1, thrust_max=[0.0]), r"thrust_max\[0\]: must be > 0"),
        (dict(n_agents=1, torque_max=[[1, -1, 1]]), r"torque_max\[0, 1\]"),
        (dict(integrator="rk4"), r"integrator: unknown 'rk4', expected one of"),
        (dict(integrator="RK45"), r"integrator: unknown"),
        (dict(actuation="site"), r"actuation: unknown 'site'"),
        (dict(timestep=0.0), r"timestep: must be > 0"),
        (dict(timestep=float("nan")), r"timestep: must be a finite number"),
        (dict(n_agents=1, mass=["heavy"]), r"mass: cannot be read as a float array"),
        (dict(timestep="fast"), r"timestep: must be a finite number, got 'fast'"),
        (dict(gravity=np.inf), r"gravity: must be a finite number"),
        (dict(n_agents=2, mass=1.4), r"mass: expected shape \(2,\)"),
    ],
)
def test_bad_config_raises_a_clear_value_error(kwargs, message):
    with pytest.raises(ValueError, match=message):
        build_scene(SceneConfig(**kwargs))


def _model_bytes(model) -> dict:
    """Every array of an MjModel (mujoco's own field list), as bytes."""
    out = {}
    for name in dir(model):
        value = getattr(model, name, None)
        if isinstance(value, np.ndarray):
            out[name] = value.tobytes()
    return out


def test_a_scene_built_again_is_a_copy_of_the_first_composition_field_by_field(monkeypatch):
    """``build_scene`` composes a configuration once per process and copies its compiled model
    after: the copy must be what a new composition gives, and be the caller's own."""
    from quavmj.physics import scene as scene_module

    cfg = SceneConfig(n_agents=3, actuation="wrench", collision=(0.1, 0.05))
    monkeypatch.setattr(scene_module, "_COMPILED", {})  # this test's own cache, emptied again below
    first = build_scene(cfg)
    calls = []
    again = build_scene(cfg, progress=lambda i, n: calls.append((i, n)))
    assert calls == []  # from the cache: nothing to wait for
    assert again.model is not first.model and again.data is not first.data
    assert first.mjcf_model is not None and again.mjcf_model is None  # the cache keeps models, not trees
    scene_module._COMPILED.clear()
    fresh = build_scene(cfg)
    a, b = _model_bytes(again.model), _model_bytes(fresh.model)
    assert a.keys() == b.keys() and len(a) > 100
    assert [k for k in a if a[k] != b[k]] == []
    again.model.opt.timestep = 0.5  # the caller's own model: the next build is untouched
    assert build_scene(cfg).model.opt.timestep == cfg.timestep
    # a configuration that differs in one agent's mass is composed anew
    other = build_scene(SceneConfig(n_agents=3, actuation="wrench", collision=(0.1, 0.05),
                                    mass=[1.4, 1.4, 1.5]))
    assert other.model.body_mass[other.body_id].tolist() == [1.4, 1.4, 1.5]
