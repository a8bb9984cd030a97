"""Closed-loop runs on MuJoCo: files, reproducibility, both loops, divergence, the paper's bands."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import HoverPD
from conftest import NoKernel as _NoKernel

import quavmj
from quavmj.physics.disturbances import CustomDisturbance

SHORT = {"duration": 0.3, "output.log_every": 1}  # every step logged: these tests read per-step arrays

NPZ_KEYS = {
    "t": 1, "pos": 3, "vel": 3, "euler": 3, "omega": 3, "leader": 2, "ref_pos": 3, "thrust": 2, "torque": 3,
    "dist_true_p": 3, "dist_est_p": 3, "dist_true_att": 3, "dist_est_att": 3, "trigger_p": 2, "trigger_att": 2,
    **{f"{side}_{g}": 3 for side in ("lo", "hi") for g in ("p1", "p2", "att1", "att2")},
}


def test_short_run_writes_what_conventions_list_and_repeats_exactly(tmp_path):
    res = quavmj.run("paper", overrides=SHORT, out_dir=tmp_path / "a")
    assert res.status == "ok", res.message
    files = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert files == ["scenario.toml", "summary.json", "timeseries.npz"]
    with np.load(tmp_path / "a" / "timeseries.npz") as npz:
        series = dict(npz)
    T = 300
    for key, ndim in NPZ_KEYS.items():
        assert series[key].ndim == ndim, key
        assert series[key].shape[0] == T, key
        if ndim >= 2 and key != "leader":
            assert series[key].shape[1] == 4, key
    assert series["trigger_p"].dtype == bool and series["trigger_p"][0].all()  # k = 0 always transmits
    np.testing.assert_allclose(series["t"], np.arange(T) * 1e-3)
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    for key in ("sim_s", "wall_s", "real_time_factor", "seed", "quavmj_version", "status"):
        assert key in summary
    for agent in summary["agents"]:
        assert set(agent["min_margin"]) == {"p1", "p2", "att1", "att2"}
        assert agent["triggers_p"] >= 1 and agent["steps"] == T

    quavmj.run(tmp_path / "a" / "scenario.toml", out_dir=tmp_path / "b")
    with np.load(tmp_path / "b" / "timeseries.npz") as npz:
        for key, value in series.items():
            np.testing.assert_array_equal(npz[key], value, err_msg=key)


def test_compiled_and_python_loops_agree():
    """The loop drivers under test: the generated numba loop against the Python loop that hosts the
    controller's ``step`` between compiled segments. The stages are shared by design (one declared
    pipeline); the drivers are not, and they perform the same floating-point operations in the
    same order, so the runs are equal to the bit (measured; a driver that skips, repeats or reorders
    a stage, or hands a stage another step's data, breaks that). Physics and the controller
    themselves are checked against independent values elsewhere (test_physics_vs_model, the
    reference runs, the kernels' hand-computed cases)."""
    from quavmj.config.scenario import load_scenario
    from quavmj.simulation.compose import build_controller

    sc = load_scenario("paper", SHORT)
    fast = quavmj.run(sc)
    slow = quavmj.run(sc, controller=_NoKernel(build_controller(sc)))
    assert (fast.summary["loop"], slow.summary["loop"]) == ("compiled", "python")
    for key in ("pos", "vel", "euler", "omega", "thrust", "torque", "dist_est_p", "dist_est_att"):
        np.testing.assert_array_equal(slow.series[key], fast.series[key], err_msg=key)


def test_a_users_controller_runs_unchanged():
    from quavmj.config.scenario import load_scenario

    sc = load_scenario("hover", {"duration": 4.0, "disturbance": []})
    res = quavmj.run(sc, controller=HoverPD(4, offsets=sc.agents.offsets))
    assert res.status == "ok" and res.summary["loop"] == "python"
    err = np.linalg.norm(res.series["pos"][-1] - res.series["ref_pos"][-1], axis=1)
    assert err.max() < 0.02
    assert res.series["thrust_ratio"].shape == (400, 4)  # every 10th step logged
    assert np.isnan(res.series["dist_est_p"]).all()  # no observer: said so, not faked


def test_per_step_disturbance_takes_the_python_loop_and_acts():
    push = CustomDisturbance(lambda t, s: (np.tile([0.0, 0.0, -2.0], (4, 1)), np.zeros((4, 3))))
    res = quavmj.run("paper", overrides=SHORT, disturbance=push)
    assert res.summary["loop"] == "python"
    np.testing.assert_allclose(res.series["dist_true_p"][:, :, 2], -2.0)


def test_divergence_stops_the_run_and_keeps_what_was_computed(tmp_path):
    # correction #5 (controllers/README.md §13): the printed signs of (44)/(65) blow up within a quarter second.
    res = quavmj.run("paper", overrides={"duration": 2.0, "controller.literal_signs": True}, out_dir=tmp_path / "d")
    assert res.status == "diverged"
    assert "diverged at t = " in res.message and "agent" in res.message
    summary = json.loads((tmp_path / "d" / "summary.json").read_text())
    assert summary["status"] == "diverged" and summary["steps"] < 2000
    with np.load(tmp_path / "d" / "timeseries.npz") as npz:
        assert npz["t"].shape[0] == -(-summary["steps"] // 10)  # every 10th step logged
        assert npz["transmit_att"].shape[0] == summary["steps"]  # and every step's transmissions
        assert np.isfinite(npz["pos"]).all()


def test_strong_disturbances_leave_the_box_and_say_so():
    """Strong D₁ alone: QUAV 4 crosses its velocity bound at 0.509 s and its position box at
    0.966 s, and the run then leaves the plausibility envelope at 2.717 s, which stops it."""
    res = quavmj.run("paper", overrides={"duration": 6.0, "disturbance": [{"kind": "strong"}]})
    assert res.status == "diverged"
    assert res.message == "diverged at t = 2.717 s: agent 3 velocity left the plausibility envelope"
    assert not res.summary["constraints_held"]
    q4 = res.summary["agents"][3]["first_violation_s"]
    assert q4["p2"] == pytest.approx(0.509, abs=1e-9) and q4["p1"] == pytest.approx(0.966, abs=1e-9)
    assert q4["att1"] is None and q4["att2"] is None


@pytest.mark.slow
def test_paper_scenario_meets_the_spec_bands():
    counts = {}
    for trigger in ("time", "fixed", "aetm"):
        res = quavmj.run("paper", overrides={"controller.trigger": trigger})
        assert res.status == "ok", res.message
        assert res.summary["constraints_held"], trigger
        for a in res.summary["agents"]:
            assert a["max_track_err"] < 0.01, (trigger, a)
            assert min(a["min_margin"].values()) > 0
        q2 = res.summary["agents"][1]
        counts[trigger] = (q2["triggers_p"], q2["triggers_att"])
    assert counts["time"] == (40_000, 40_000)
    for loop in (0, 1):
        assert counts["time"][loop] > counts["fixed"][loop] > counts["aetm"][loop], counts


def test_ctrl_c_between_chunks_keeps_the_partial_run(tmp_path):
    calls = []

    def progress(done):
        calls.append(done)
        if len(calls) == 2:
            raise KeyboardInterrupt

    res = quavmj.run("paper", overrides={"duration": 5.0}, out_dir=tmp_path / "i", progress=progress)
    assert res.status == "interrupted" and res.summary["steps"] == 2000
    summary = json.loads((tmp_path / "i" / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    with np.load(tmp_path / "i" / "timeseries.npz") as npz:
        assert npz["t"].shape == (200,) and npz["transmit_p"].shape == (2000, 4)


def _path_gap(integrator: str, h: float) -> tuple[float, float]:
    base = {"duration": 1.0, "physics.integrator": integrator, "physics.timestep": h}
    if integrator == "Euler":
        base.update({"controller.observer_p.disc": "semi", "controller.observer_att.disc": "semi"})
    act = quavmj.run("paper", overrides={**base, "physics.actuation": "actuators"})
    wre = quavmj.run("paper", overrides={**base, "physics.actuation": "wrench"})
    assert (act.summary["actuation"], wre.summary["actuation"]) == ("actuators", "wrench")
    return (float(np.abs(act.series["pos"] - wre.series["pos"]).max()),
            float(np.abs(act.series["euler"] - wre.series["euler"]).max()))


@pytest.mark.parametrize("integrator", ["RK4", "Euler"])
def test_wrench_and_actuator_paths_agree_in_closed_loop(integrator):
    """The paper's first second (tilts near 28 deg, rates near 10 rad/s) flown through the runner
    with the MJCF site actuators and with the scalable wrench path: the same trajectory to 1e-9."""
    dp, da = _path_gap(integrator, 1e-3)
    assert dp < 1e-9 and da < 1e-9, (dp, da)


def test_dropping_visual_geoms_changes_no_trajectory():
    lean = quavmj.run("paper", overrides=SHORT)
    full = quavmj.run("paper", overrides={**SHORT, "physics.visual_geoms": True})
    np.testing.assert_array_equal(lean.series["pos"], full.series["pos"])
    np.testing.assert_array_equal(lean.series["omega"], full.series["omega"])


def test_controller_signals_never_replace_the_runs_arrays():
    from quavmj.config.scenario import load_scenario
    from quavmj.simulation.compose import build_controller

    class Clash(_NoKernel):
        """Names a signal after a state array; its values (zeros) must not overwrite `pos`."""

        def __init__(self, inner):
            super().__init__(inner)
            S = inner.signals.shape[1]
            self.signals = np.zeros((inner.n, S + 3))
            self.signal_layout = {**inner.signal_layout, "pos": slice(S, S + 3)}

        def step(self, k, t, obs, thrust, torque):
            self.inner.step(k, t, obs, thrust, torque)
            self.signals[:, : self.inner.signals.shape[1]] = self.inner.signals

    sc = load_scenario("paper", SHORT)
    res = quavmj.run(sc, controller=Clash(build_controller(sc)))
    assert np.abs(res.series["pos"]).max() > 0.5  # the state, not the zero signal
    assert (res.series["signal_pos"] == 0).all()


def test_wind_pushes_a_quad_at_rest_downwind_through_the_run():
    """The drag the run applies (wind.drag_kernel in the disturbances stage): a quad at rest in a
    5 m/s wind along +x feels D₁ = (c₁·5 + c₂·25)/m along +x at t = 0, and none across it."""
    c1, c2, m = 0.25, 0.03, 1.4
    res = quavmj.run("hover", overrides={
        "duration": 0.01, "disturbance": [{"kind": "constant_wind", "velocity": [5.0, 0.0, 0.0]}],
        "airframe.drag_lin": [c1, c1, c1], "airframe.drag_quad": [c2, c2, c2]})
    d0 = res.series["dist_true_p"][0]
    np.testing.assert_allclose(d0[:, 0], (c1 * 5.0 + c2 * 25.0) / m, rtol=1e-12)
    np.testing.assert_allclose(d0[:, 1:], 0.0, atol=1e-12)


def test_row_0_of_the_log_is_the_initial_state():
    """Row k is the state at t_k, before the step: row 0 holds exactly the scenario's initial
    state (a log written after mj_step would be one step late)."""
    init = {"agents.init_pos": [[1.0, -1.0, 1.5], [-1.0, 1.0, 1.0], [2.0, -2.0, 0.5], [-2.0, 2.0, 1.0]],
            "agents.init_vel": [[0.1, 0.0, 0.0], [0.0, -0.2, 0.0], [0.0, 0.0, 0.3], [0.0, 0.0, 0.0]],
            "agents.init_euler": [[0.05, 0.0, 0.0], [0.0, -0.05, 0.0], [0.0, 0.0, 0.3], [0.0, 0.0, 0.0]]}
    for every in (1, 10):
        res = quavmj.run("paper", overrides={"duration": 0.05, "output.log_every": every, **init})
        s = res.series
        assert s["t"][0] == 0.0
        np.testing.assert_array_equal(s["pos"][0], init["agents.init_pos"])
        np.testing.assert_array_equal(s["vel"][0], init["agents.init_vel"])
        np.testing.assert_allclose(s["euler"][0], init["agents.init_euler"], rtol=0, atol=1e-15)
        np.testing.assert_array_equal(s["omega"][0], np.zeros((4, 3)))
        assert s["trigger_p"][0].all() and s["trigger_att"][0].all()  # the first step always transmits


def test_row_0_of_the_log_holds_the_initial_command():
    """Row 0's thrust and torque are the controller's command at step 0 on the initial state (the
    controller stepped here by hand on a freshly prepared run), not a later step's."""
    from quavmj.config.scenario import load_scenario
    from quavmj.simulation import controller_binding
    from quavmj.simulation.prepared import prepare

    sc = load_scenario("paper", {"duration": 0.05, "output.log_every": 10})
    s = quavmj.run(sc).series
    r = prepare(sc, None, None)  # built and reset on the initial state, as the run's was
    thrust, torque = np.zeros(sc.n), np.zeros((sc.n, 3))
    r.controller.step(0, 0.0, controller_binding.observation(r.w, 0), thrust, torque)
    np.testing.assert_array_equal(s["thrust"][0], thrust)
    np.testing.assert_array_equal(s["torque"][0], torque)
    assert not np.array_equal(s["thrust"][1], thrust)  # the command moves: row 1 (step 10) would differ


def test_a_randomize_table_is_said_to_be_the_environments_own_by_a_run():
    """``quavmj run`` has no episodes to draw ``[randomize]`` for: it warns (one line, naming the table's keys)
    and flies the scenario's own values, bit for bit what the run without the table flies."""
    import warnings

    from quavmj.config.inert import InertKeyWarning

    with pytest.warns(InertKeyWarning, match=r"randomize: the \[randomize\] table \(mass\) is drawn by the environments"):
        with_table = quavmj.run("paper", overrides={"duration": 0.01, "randomize.mass": [0.9, 1.1]})
    with warnings.catch_warnings():
        warnings.simplefilter("error", InertKeyWarning)
        plain = quavmj.run("paper", overrides={"duration": 0.01})
    assert np.array_equal(with_table.series["pos"], plain.series["pos"])
