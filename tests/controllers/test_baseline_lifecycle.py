"""The lifecycle the PID and SE(3) baselines share (controllers/baselines/lifecycle.py, triggers.py):
a second ``reset`` returns either to a fresh controller's behaviour, both check their step,
period and airframe alike, and both build the same trigger records from trigger/threshold."""

from __future__ import annotations

import numpy as np
import pytest

from quavmj.controllers.baselines.pid.controller import PIDController, PIDParams
from quavmj.controllers.baselines.se3.controller import SE3Controller, SE3Params
from quavmj.controllers.baselines.triggers import TRIGGER_SIGNALS, TRIGGERS
from quavmj.controllers.interface import Airframe, Formation, Observation

N, H = 3, 1e-3
KINDS = {"pid": (PIDController, PIDParams), "se3": (SE3Controller, SE3Params)}


def formation() -> Formation:
    offsets = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    adjacency = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    return Formation(offsets, adjacency, np.ones(N))


def airframe() -> Airframe:
    return Airframe(np.full(N, 1.4), np.tile([0.0211, 0.0219, 0.0366], (N, 1)), np.full(N, 40.0),
                    np.full((N, 3), 2.0), 9.8)


def observations(seed: int, k: int) -> list[Observation]:
    """``k`` observations near hover, drawn from ``seed`` (R, quat and ÿ₀ left to the controller)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(k):
        pos = formation().offsets + rng.normal(0.0, 0.2, (N, 3)) + [0.0, 0.0, 1.0]
        out.append(Observation(pos, rng.normal(0.0, 0.3, (N, 3)), rng.normal(0.0, 0.1, (N, 3)),
                               rng.normal(0.0, 0.5, (N, 3)), np.array([0.0, 0.0, 1.0]), rng.normal(0.0, 0.2, 3)))
    return out


def play(ctrl, obs: list[Observation]) -> list[np.ndarray]:
    """Every call's thrust, torque, signals and transmissions, then the counts."""
    out = []
    for k, o in enumerate(obs):
        thrust, torque = np.zeros(N), np.zeros((N, 3))
        ctrl.step(k, k * H, o, thrust, torque)
        out += [thrust, torque, ctrl.signals.copy(), ctrl.transmitted.copy()]
    c = ctrl.counts()
    return out + [c["p"], c["att"]]


@pytest.mark.parametrize("kind", sorted(KINDS))
@pytest.mark.parametrize("threshold", [(0.5, 20.0), 1e9])
def test_a_second_reset_behaves_as_a_fresh_controller(kind, threshold):
    """Run with a fixed trigger and a 2 ms period (held commands, counts, PID integrators and Ω of
    the last call all non-zero), reset: the next calls equal a fresh controller's bit for bit. With
    a threshold no error reaches, only the first call after each reset transmits."""
    cls, params = KINDS[kind]
    extra = {"kd_rate": 0.02} if kind == "pid" else {}  # the PID's rate derivative reads Ω of the last call
    p = params(trigger="fixed", threshold=threshold, period=2 * H, **extra)
    run = observations(1, 25)
    fresh = cls(p, formation())
    fresh.reset(0.0, run[0], airframe(), H)
    expected = play(fresh, run)
    used = cls(p, formation())
    used.reset(0.0, run[0], airframe(), H)
    before = play(used, observations(2, 40))
    assert before[-2].min() >= 1
    if threshold == 1e9:
        for counts in expected[-2:]:
            np.testing.assert_array_equal(counts, np.ones(N))
    used.reset(0.0, run[0], airframe(), H)
    assert not used.signals.any() and not used.transmitted.any() and not any(c.any() for c in used.counts().values())
    got = play(used, run)
    for a, b in zip(got, expected):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("kind", sorted(KINDS))
@pytest.mark.parametrize("call, message", [
    (lambda c, o, af: c.reset(0.0, o, af, float("nan")), "{k}.h: physics step must be a finite number > 0, got nan"),
    (lambda c, o, af: c.reset(True, o, af, H), "{k}.t: must be a finite number, got True"),
    (lambda c, o, af: c.reset(0.0, o, af._replace(inertia=np.ones(N)), H),
     "{k}.airframe.inertia: shape (3,), expected (3, 3)"),
    (lambda c, o, af: c.reset(0.0, o, af._replace(mass=np.array([1.4, 0.0, 1.4])), H),
     "{k}.airframe.mass: agent 1: must be finite and > 0, got 0.0"),
    (lambda c, o, af: c.reset(0.0, o._replace(vel=np.full((N, 3), np.inf)), af, H),
     "{k}.observation.vel: agent 0: non-finite value inf"),
    (lambda c, o, af: c.reset(0.0, o._replace(leader_pos=np.zeros(2)), af, H),
     "{k}.observation.leader_pos: shape (2,), expected (3,)"),
])
def test_both_baselines_check_reset_alike(kind, call, message):
    cls, params = KINDS[kind]
    ctrl = cls(params(), formation())
    with pytest.raises(ValueError) as info:
        call(ctrl, observations(0, 1)[0], airframe())
    assert str(info.value) == message.format(k=kind)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_both_baselines_check_the_period_alike(kind):
    cls, params = KINDS[kind]
    ctrl = cls(params(period=0.0025), formation())
    with pytest.raises(ValueError) as info:
        ctrl.reset(0.0, observations(0, 1)[0], airframe(), H)
    assert str(info.value) == f"{kind}.period: must be a multiple of the physics step h = 0.001 s, got 0.0025"


@pytest.mark.parametrize("kind", sorted(KINDS))
@pytest.mark.parametrize("trigger, threshold, expected", [
    ("fixed", (0.3, 4.0), (0.3, 4.0)), ("fixed", 0.7, (0.7, 0.7)), ("time", 0.2, (0.2, 0.2))])
def test_trigger_and_threshold_give_both_loops_records(kind, trigger, threshold, expected):
    """The records the kernel reads: the mode of ``trigger`` and the loop's threshold for every agent,
    and the signal layout ends in the shared trigger columns."""
    cls, params = KINDS[kind]
    ctrl = cls(params(trigger=trigger, threshold=threshold), formation())
    ctrl.reset(0.0, observations(0, 1)[0], airframe(), H)
    rec = ctrl.kernel_args[0]
    for loop, thr in zip((rec.trigger_p, rec.trigger_att), expected):
        assert loop.mode == TRIGGERS[trigger]
        np.testing.assert_array_equal(loop.threshold, np.full(N, thr))
    names = [name for name, _ in TRIGGER_SIGNALS]
    assert list(ctrl.signal_layout)[-len(names):] == names
    assert ctrl.signal_layout[names[-1]].stop == ctrl.signals.shape[1]
