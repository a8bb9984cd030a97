"""Protocol v2 as the runner drives it: observation contents, airframe, period with zero-order
hold, and transmissions counted by the runner for any controller."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import HoverPD

import quavmj
from quavmj.config.schema import ConfigError
from quavmj.physics import reference_model as model

pytestmark = pytest.mark.compile_group("paper-loop-then-python-hosted", 2)


class Probe(HoverPD):
    """HoverPD that records what it is given and reports one loop sending every other call."""

    loops = ("cmd",)

    def __init__(self, n, offsets, period=None):
        super().__init__(n, offsets=offsets, period=period)
        self.transmitted = np.zeros((n, 1))
        self.seen = []

    def reset(self, t, obs, airframe, h):
        super().reset(t, obs, airframe, h)
        self.airframe, self.h = airframe, h

    def step(self, k, t, obs, thrust, torque):
        super().step(k, t, obs, thrust, torque)
        self.seen.append((k, obs.quat.copy(), obs.R.copy(), obs.euler.copy(), obs.leader_acc.copy()))
        self.transmitted[:, 0] = 1.0 if self.calls % 2 == 1 else 0.0


def _run(period=None, duration=0.1, scenario="paper"):
    sc = quavmj.load_scenario(scenario, {"duration": duration, "output.log_every": 1})
    ctrl = Probe(sc.n, sc.agents.offsets, period)
    return ctrl, quavmj.run(sc, controller=ctrl)


def test_reset_receives_the_plants_airframe_and_step():
    ctrl, res = _run()
    assert res.ok, res.message
    np.testing.assert_array_equal(ctrl.airframe.mass, 1.4)
    np.testing.assert_array_equal(ctrl.airframe.inertia, np.tile([0.0211, 0.0219, 0.0366], (4, 1)))
    np.testing.assert_array_equal(ctrl.airframe.thrust_max, 48.0)
    assert ctrl.airframe.gravity == 9.8 and ctrl.h == 1e-3


def test_observation_carries_quaternion_rotation_and_leader_acceleration():
    ctrl, _ = _run()
    k, quat, R, euler, acc = ctrl.seen[50]
    np.testing.assert_allclose(R, model.rotation_matrix(euler), atol=1e-12)
    w, x, y, z = quat.T  # (w, x, y, z) of the same rotation
    np.testing.assert_allclose(R[:, 2, 2], 1 - 2 * (x * x + y * y), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-12)
    t, wl = k * 1e-3, np.pi / 8  # the paper's leader: (0.5 sin wt, 0.5 cos wt, 0.1 t)
    np.testing.assert_allclose(acc, [-0.5 * wl**2 * np.sin(wl * t), -0.5 * wl**2 * np.cos(wl * t), 0.0], atol=1e-12)


def test_a_10_ms_period_holds_the_outputs_for_exactly_ten_steps():
    ctrl, res = _run(period=0.01)
    assert res.ok, res.message
    assert [k for k, *_ in ctrl.seen] == list(range(0, 100, 10))
    thrust = res.series["thrust"]  # (T, N): constant over each block of ten steps, changing between
    blocks = thrust.reshape(10, 10, 4)
    np.testing.assert_array_equal(blocks, np.repeat(blocks[:, :1], 10, axis=1))
    assert np.all(np.abs(np.diff(blocks[:, 0], axis=0)) > 0)


def test_transmissions_are_counted_by_the_runner_for_any_controller():
    ctrl, res = _run(period=0.01)
    flags = res.series["trigger_cmd"]  # (T, N), True only at the control steps that sent
    assert flags.shape == (100, 4)
    assert sorted(set(np.flatnonzero(flags[:, 0]).tolist())) == list(range(0, 100, 20))
    assert [a["triggers_cmd"] for a in res.summary["agents"]] == [5] * 4
    assert res.summary["agents"][0]["triggers_p"] is None  # no loop of that name


@pytest.mark.parametrize(("period", "message"), [
    (0.0025, "controller.period: 0.0025 s is not a multiple of the physics step 0.001 s"),
    (-0.01, "controller.period: must be a number > 0 s, got -0.01"),
])
def test_a_period_the_physics_cannot_hold_is_rejected(period, message):
    sc = quavmj.load_scenario("paper", {"duration": 0.1})
    with pytest.raises(ConfigError) as err:
        quavmj.run(sc, controller=Probe(sc.n, sc.agents.offsets, period))
    assert str(err.value) == message


def test_wrong_transmitted_shape_is_rejected_naming_the_field():
    sc = quavmj.load_scenario("paper", {"duration": 0.1})
    ctrl = Probe(sc.n, sc.agents.offsets)
    ctrl.transmitted = np.zeros((sc.n, 2))
    with pytest.raises(ConfigError, match=r"controller.transmitted: must be a C-contiguous float64 array of shape \(4, 1\)"):
        quavmj.run(sc, controller=ctrl)


class Faulty(HoverPD):
    """Misbehaves at step 30: a NaN thrust for agent 2, an exception, or a wrong output shape."""

    def __init__(self, n, offsets, fault):
        super().__init__(n, offsets=offsets)
        self.fault = fault

    def step(self, k, t, obs, thrust, torque):
        super().step(k, t, obs, thrust, torque)
        if k == 30:
            if self.fault == "nan":
                thrust[2] = np.nan
            elif self.fault == "raise":
                raise RuntimeError("gain table missing\nsecond line")
            else:
                thrust[:] = np.zeros(3)


@pytest.mark.parametrize(("fault", "message"), [
    ("nan", "diverged at t = 0.030 s: controller Faulty commanded a non-finite thrust for agent 2"),
    ("raise", "controller Faulty failed at t = 0.030 s: RuntimeError: gain table missing"),
    ("shape", "controller Faulty failed at t = 0.030 s: ValueError: could not broadcast input array from shape (3,)"),
])
def test_a_misbehaving_controller_stops_the_run_at_that_step_and_keeps_the_rest(tmp_path, fault, message):
    sc = quavmj.load_scenario("paper", {"duration": 0.1, "output.log_every": 1})
    res = quavmj.run(sc, controller=Faulty(sc.n, sc.agents.offsets, fault), out_dir=tmp_path / "r")
    assert res.status == "diverged"
    assert res.message.startswith(message), res.message
    assert res.summary["steps"] == 30 and res.series["t"].shape == (30,)
    assert np.isfinite(res.series["thrust"]).all()  # nothing non-finite reached MuJoCo or the log
    assert (tmp_path / "r" / "summary.json").exists() and (tmp_path / "r" / "timeseries.npz").exists()
