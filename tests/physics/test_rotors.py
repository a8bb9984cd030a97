"""Rotor airframes: the mixer, the lag, the presets, and the rotor airframe in closed loop.

Physics-vs-physics: the rotor stage's wrench is compared with MuJoCo applying each rotor's force at
its own site (site motors with the rotor's yaw gear, as mujoco_menagerie's skydio_x2 does).
"""

from __future__ import annotations

import math

import mujoco
import numba
import numpy as np
import pytest
from conftest import HoverPD

import quavmj
from quavmj.config.schema import ConfigError
from quavmj.physics import rotors as R
from quavmj.physics.airframes import PRESETS, load_airframe

PAPER = load_airframe("paper")


@numba.njit(cache=True)
def _mix_one(F, tx, ty, tz, Ainv, f_max, f, work):
    return R.mix(F, tx, ty, tz, Ainv, f_max, f, 0, work)


@numba.njit(cache=True)
def _lag_one(cmd, f, coef, applied):
    R.lag_step(cmd, f, coef, applied, 0)


def _mix(af, u):
    f, work = np.zeros((1, 4)), np.zeros((3, 4))
    sat = _mix_one(*u, np.linalg.inv(af.A)[None], af.f_max, f, work)
    return f[0], sat


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_mixer_inverts_the_geometry_exactly(preset):
    af = load_airframe(preset)
    rng = np.random.default_rng(1)
    for _ in range(200):
        f_true = rng.uniform(0.05, 0.95, 4) * af.f_max
        u = af.A @ f_true
        f, sat = _mix(af, u)
        assert not sat
        np.testing.assert_allclose(f, f_true, rtol=0, atol=1e-12 * af.f_max)


def test_hover_needs_mg_over_four_per_rotor():
    weight = PAPER.mass * 9.8
    f, sat = _mix(PAPER, (weight, 0.0, 0.0, 0.0))
    assert not sat
    np.testing.assert_allclose(f, weight / 4, rtol=1e-15)


def test_saturation_keeps_roll_and_pitch_when_only_yaw_is_infeasible():
    weight = PAPER.mass * 9.8
    u = (weight, 0.4, -0.3, 5.0)  # 5 N m of yaw: far beyond the rotors' 0.48 N m
    f, sat = _mix(PAPER, u)
    assert sat
    F, tx, ty, tz = PAPER.A @ f
    assert F == pytest.approx(weight, abs=1e-12) and tx == pytest.approx(0.4, abs=1e-12)
    assert ty == pytest.approx(-0.3, abs=1e-12)
    assert 0 < tz < 5.0 and ((f <= 1e-12) | (f >= PAPER.f_max - 1e-12)).any()  # yaw as far as a rotor allows


def test_saturation_keeps_the_thrust_and_the_direction_of_roll_and_pitch():
    weight = PAPER.mass * 9.8
    f, sat = _mix(PAPER, (weight, 30.0, 40.0, 0.0))  # the paper controller's start-up torques
    F, tx, ty, tz = PAPER.A @ f
    assert sat and F == pytest.approx(weight, abs=1e-12)
    assert tx / ty == pytest.approx(30.0 / 40.0, rel=1e-12) and 0 < tx < 30.0
    assert np.all((f >= -1e-12) & (f <= PAPER.f_max + 1e-12))


def test_non_finite_command_is_zero_and_saturated():
    f, sat = _mix(PAPER, (math.nan, 0.0, 0.0, 0.0))
    assert sat and np.all(f == 0.0)


def test_each_rotor_yaws_the_body_by_its_spin():
    for preset in PRESETS:
        af = load_airframe(preset)
        for r in range(4):
            f = np.zeros(4)
            f[r] = 1.0
            tau_z = (af.A @ f)[3]
            assert np.sign(tau_z) == af.spin[r] and abs(tau_z) == pytest.approx(af.k_tau)


@pytest.mark.parametrize("tau", [0.02, 0.072, 0.15])
def test_a_step_in_rotor_command_reaches_63_percent_at_tau(tau):
    h = 0.001
    decay, mean = R.lag_coefficients(tau, h)
    coef = np.array([[decay, mean, decay, mean]])
    f, applied, cmd = np.zeros((1, 4)), np.zeros((1, 4)), np.ones((1, 4))
    k63 = None
    for k in range(1, 2000):
        _lag_one(cmd, f, coef, applied)
        if k63 is None and f[0, 0] >= 1 - math.exp(-1):
            k63 = k
    assert abs(k63 - round(tau / h)) <= 1  # steps: 63.2 % at t = tau, within one step


def test_asymmetric_lag_uses_the_spin_down_constant_going_down():
    h, up, down = 0.001, 0.02, 0.1
    coef = np.array([[*R.lag_coefficients(up, h), *R.lag_coefficients(down, h)]])
    f, applied = np.ones((1, 4)), np.zeros((1, 4))
    _lag_one(np.zeros((1, 4)), f, coef, applied)
    assert f[0, 0] == pytest.approx(math.exp(-h / down), rel=1e-15)
    # the applied thrust is the exact mean over the step
    assert applied[0, 0] == pytest.approx(down / h * (1 - math.exp(-h / down)), rel=1e-12)
    # and going up, the spin-up constant
    f[:] = 0.0
    _lag_one(np.ones((1, 4)), f, coef, applied)
    assert f[0, 0] == pytest.approx(1 - math.exp(-h / up), rel=1e-12)


@pytest.mark.parametrize("actuation", ["actuators", "wrench"])
@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_rotors_without_lag_reproduce_the_ideal_airframe(actuation):
    """tau_m = 0, nothing saturated, no aerodynamics: the rotors' forces at their positions sum to
    the ideal wrench, so the trajectories agree to 1e-9 m over 1 s (the paper disturbance acts)."""
    sc = quavmj.load_scenario("hover", {"duration": 1.0, "physics.actuation": actuation})
    ideal = quavmj.run(sc, controller=HoverPD(4, sc.agents.offsets))
    rotors = quavmj.run(sc, overrides={"airframe.model": "rotors", "airframe.tau_m": 0.0},
                        controller=HoverPD(4, sc.agents.offsets))
    assert rotors.status == "ok" and rotors.summary["agents"][0]["saturated_steps"] == 0
    assert np.abs(rotors.series["pos"] - ideal.series["pos"]).max() <= 1e-9
    assert np.abs(rotors.series["quat"] - ideal.series["quat"]).max() <= 1e-9
    # with the preset's 20 ms lag the trajectory differs (the test could fail the other way)
    lagged = quavmj.run(sc, overrides={"airframe.model": "rotors"}, controller=HoverPD(4, sc.agents.offsets))
    assert np.abs(lagged.series["pos"] - ideal.series["pos"]).max() > 1e-4


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_rotor_forces_act_at_the_rotor_positions():
    """MuJoCo applies each logged rotor thrust at its own site (motor gear 0 0 1 0 0 spin*k_tau):
    the body flies the same trajectory as quavmj's rotor stage to 1e-9 m."""
    sc = quavmj.load_scenario("hover", {"duration": 1.0, "disturbance": [], "airframe.model": "rotors",
                                        "agents.n": 1, "agents.offsets": [[0.0, 0.0, 0.0]],
                                        "agents.init_pos": [[0.3, -0.2, 1.1]], "agents.init_euler": [[0.1, -0.05, 0.2]],
                                        "graph.kind": "chain", "output.log_every": 1})
    run = quavmj.run(sc, controller=HoverPD(1, sc.agents.offsets))
    assert run.status == "ok"
    sites = "".join(f'<site name="r{i}" pos="{p[0]} {p[1]} {p[2]}"/>' for i, p in enumerate(PAPER.positions))
    motors = "".join(f'<motor site="r{i}" gear="0 0 1 0 0 {s * PAPER.k_tau}"/>' for i, s in enumerate(PAPER.spin))
    q0 = run.series["quat"][0, 0]
    xml = (f'<mujoco><option timestep="0.001" integrator="RK4" gravity="0 0 -9.8"/><worldbody>'
           f'<body pos="0.3 -0.2 1.1" quat="{q0[0]} {q0[1]} {q0[2]} {q0[3]}"><freejoint/>'
           f'<inertial pos="0 0 0" mass="1.4" diaginertia="0.0211 0.0219 0.0366"/>{sites}</body></worldbody>'
           f'<actuator>{motors}</actuator></mujoco>')
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    thrusts = run.series["rotor_thrust"][:, 0]
    gap = 0.0
    for k in range(thrusts.shape[0]):
        gap = max(gap, float(np.abs(data.qpos[:3] - run.series["pos"][k, 0]).max()))
        data.ctrl[:] = thrusts[k]
        mujoco.mj_step(model, data)
    assert gap <= 1e-9


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_rotor_series_and_summary():
    sc = quavmj.load_scenario("paper", {"duration": 0.5, "airframe.model": "rotors"})
    run = quavmj.run(sc)
    T = run.series["t"].shape[0]
    assert run.series["rotor_cmd"].shape == (T, 4, 4) and run.series["rotor_thrust"].shape == (T, 4, 4)
    assert np.all(run.series["rotor_cmd"] >= 0) and np.all(run.series["rotor_cmd"] <= PAPER.f_max)
    # the paper controller's start-up torques exceed the rotors': saturation is seen and counted per rotor
    agent = run.summary["agents"][0]
    assert agent["saturated_steps"] > 0 and len(agent["rotor_saturated_steps"]) == 4
    assert max(agent["rotor_saturated_steps"]) > 0
    assert run.summary["airframe"]["preset"] == "paper"
    # the achieved wrench is the rotors' (A f), and differs from the command where it saturated
    A = PAPER.A
    wrench = np.einsum("rc,tnc->tnr", A, run.series["rotor_thrust"])
    np.testing.assert_allclose(run.series["thrust_achieved"], wrench[..., 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(run.series["torque_achieved"], wrench[..., 1:], rtol=0, atol=1e-12)
    assert np.abs(run.series["torque_achieved"] - run.series["torque"]).max() > 1.0


@pytest.mark.slow  # > 7 s here on a cold cache (a pipeline variant of its own to compile)
@pytest.mark.parametrize("preset", ["paper", "x2"])
def test_the_large_presets_hover_under_the_se3_baseline(preset):
    sc = quavmj.load_scenario("hover", {
        "duration": 6.0, "airframe.model": "rotors", "airframe.preset": preset, "disturbance": [],
        "controller": {"kind": "se3"},
        "agents.init_pos": [[1.2, -1.0, 0.9], [-1.0, 1.2, 1.0], [2.0, -2.2, 1.0], [-2.0, 2.0, 1.2]]})
    run = quavmj.run(sc)
    err = np.linalg.norm(run.series["pos"] - run.series["ref_pos"], axis=2)
    assert run.status == "ok", run.message
    assert err[-1].max() < 5e-3, err[-1]
    af = load_airframe(preset)
    np.testing.assert_allclose(run.series["rotor_thrust"][-1].sum(axis=1), af.mass * 9.8, rtol=1e-3)


@pytest.mark.slow  # > 7 s here on a cold cache (a pipeline variant of its own to compile)
def test_a_crazyflie_hovers_under_the_se3_baseline():
    """cf2 preset (27 g) with the 72 ms rotor lag the preset had before issue 34 (set here as
    airframe.tau_m), 0.2 m off its reference: the SE(3) baseline at its default gains (accelerations,
    scaled by the airframe's m and J at reset) brings it to within 5 mm in 6 s. At the preset's
    identified 145 ms (drone-models cf2x_L250) the same start diverges at 0.37 s (measured
    2026-12-25): SE(3)'s default gains do not fly the identified lag. (The PID baseline at its
    default gains does not survive 72 ms from this start: docs/airframes.md.)"""
    for kind in ("se3",):
        sc = quavmj.load_scenario("hover", {
            "duration": 6.0, "airframe.model": "rotors", "airframe.preset": "cf2", "disturbance": [],
            "airframe.tau_m": 0.072,
            "controller": {"kind": kind},
            "agents.init_pos": [[1.2, -1.0, 0.9], [-1.0, 1.2, 1.0], [2.0, -2.2, 1.0], [-2.0, 2.0, 1.2]]})
        run = quavmj.run(sc)
        err = np.linalg.norm(run.series["pos"] - run.series["ref_pos"], axis=2)
        assert run.status == "ok", run.message
        assert err[0].max() > 0.15 and err[-1].max() < 5e-3, (kind, err[-1])
        f = run.series["rotor_thrust"][-1]
        np.testing.assert_allclose(f.sum(axis=1), 0.027 * 9.8, rtol=1e-3)  # the weight, carried
        np.testing.assert_allclose(f, 0.027 * 9.8 / 4, rtol=1e-2)  # shared (the last of the yaw still settling)


@pytest.mark.slow  # > 7 s here on a cold cache (a pipeline variant of its own to compile)
def test_a_controller_can_command_the_rotors():
    class RotorHover(HoverPD):
        commands = "rotors"

        def step(self, k, t, obs, thrust, torque):  # thrust is (N, 4): rotor thrusts
            e = obs.pos - (obs.leader_pos + self.offsets)
            thrust[:] = (self.m * (9.8 - 4.0 * e[:, 2] - 3.0 * obs.vel[:, 2]) / 4)[:, None]

    sc = quavmj.load_scenario("hover", {"duration": 0.5, "disturbance": [], "airframe.model": "rotors"})
    run = quavmj.run(sc, controller=RotorHover(4, sc.agents.offsets))
    assert run.status == "ok" and run.summary["airframe"]["commands"] == "rotors"
    np.testing.assert_allclose(run.series["rotor_cmd"][-1], 1.4 * 9.8 / 4, rtol=1e-6)
    np.testing.assert_allclose(run.series["thrust"][-1], 1.4 * 9.8, rtol=1e-6)  # logged as the commanded wrench
    with pytest.raises(ConfigError, match="controller.commands: 'rotors' needs airframe.model"):
        quavmj.run(quavmj.load_scenario("hover", {"duration": 0.1}), controller=RotorHover(4, sc.agents.offsets))


@pytest.mark.parametrize(("edit", "message"), [
    (lambda t: t.replace("k_f = 1.2e-5          # N / (rad/s)^2   (f = k_f ω²)\n", ""), "preset.rotors.k_f: missing"),
    (lambda t: t.replace("k_tau = 0.0201", "k_tau = 0.0"), "preset.rotors.k_tau: must be > 0, got 0.0"),
    (lambda t: t.replace("f_max = 12.0", "f_max = -1.0"), "preset.rotors.f_max: must be > 0, got -1.0"),
    (lambda t: t.replace("tau_up = 0.02", "tau_up = -0.02"), "preset.rotors.tau_up: must be >= 0, got -0.02"),
    # all four rotors on the x axis: no roll torque at all
    (lambda t: t.replace("[[0.159, 0.159, 0.0], [0.159, -0.159, 0.0], [-0.159, -0.159, 0.0], [-0.159, 0.159, 0.0]]",
                         "[[0.3, 0.0, 0.0], [0.1, 0.0, 0.0], [-0.1, 0.0, 0.0], [-0.3, 0.0, 0.0]]"),
     "preset.rotors.positions: the rotors' allocation matrix is singular"),
    # mujoco_menagerie's skydio_x2 yaw signs on an X: diagonal rotors opposite, yaw row = roll row
    (lambda t: t.replace("spin = [1, -1, 1, -1]", "spin = [1, 1, -1, -1]"),
     "preset.rotors.positions: the rotors' allocation matrix is singular"),
    (lambda t: t.replace("f_max = 12.0", "f_max = 3.0"),
     "airframe.preset: agent 0: 4 x f_max = 12 N cannot lift 1.4 kg (weight 13.72 N): thrust-to-weight < 1"),
    (lambda t: t + "\nlift = 3\n", "preset.collision.lift: unknown key"),  # appended to the last table
])
def test_a_bad_parameter_file_is_one_line_naming_the_key(edit, message, tmp_path, capsys):
    """quavmj run with a user's preset file: exit 2, one line naming the key, nothing written."""
    from importlib.resources import files

    from quavmj.cli import main

    text = (files("quavmj.assets") / "airframes" / "paper.toml").read_text()
    bad = edit(text)
    assert bad != text
    (tmp_path / "mine.toml").write_text(bad)
    out = tmp_path / "out"
    code = main(["run", "--out", str(out), "--quiet", "--set", "airframe.model='rotors'",
                 "--set", f"airframe.preset='{tmp_path / 'mine.toml'}'"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0], err
    assert not out.exists()
