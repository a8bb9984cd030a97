"""The cascaded PID baseline (controllers/baselines/pid/controller.py) in closed loop on the eq.-(1) reference
model: RK4 of ``quavmj.physics.reference_model.rk4_step``, h = 1 ms, MuJoCo-free.

The harness below builds a protocol-v2 ``Observation`` at every controller call (quat and R
from the Euler angles), holds the commands between calls (zero-order hold, like the runner) and
applies disturbances through ``rk4_step``'s world-force argument.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from quavmj.controllers.baselines.pid.controller import SIGNAL_LAYOUT, PIDController, PIDParams, pid_step
from quavmj.controllers.interface import Airframe, Formation, Observation
from quavmj.physics import reference_model as model

pytestmark = pytest.mark.compile_group("baselines-then-network-loop", 0)

H = 1e-3
PAPER = dict(mass=1.4, inertia=(0.0211, 0.0219, 0.0366), thrust_max=48.0, torque_max=100.0)
# Crazyflie 2.x: 27 g, J from the Bitcraze system identification; ≈ 2.2 × weight of thrust and
# the torques four 0.15 N rotors give on a 46 mm arm (yaw through the drag torque).
CRAZYFLIE = dict(mass=0.027, inertia=(1.4e-5, 1.4e-5, 2.17e-5), thrust_max=0.6,
                 torque_max=(0.01, 0.01, 0.003))
G = 9.8


# ---- harness -------------------------------------------------------------------------------

def airframe(n: int, mass, inertia, thrust_max, torque_max, g: float = G) -> Airframe:
    return Airframe(mass=np.full(n, float(mass)), inertia=np.tile(np.asarray(inertia, float), (n, 1)),
                    thrust_max=np.full(n, float(thrust_max)),
                    torque_max=np.tile(np.broadcast_to(np.asarray(torque_max, float), (3,)), (n, 1)),
                    gravity=g)


def formation(offsets, adjacency=None) -> Formation:
    offsets = np.asarray(offsets, float)
    n = offsets.shape[0]
    adj = np.zeros((n, n)) if adjacency is None else np.asarray(adjacency, float)
    return Formation(offsets=offsets, adjacency=adj, pinning=np.ones(n))


def quat_from_euler(e: np.ndarray) -> np.ndarray:
    """Body → world (w, x, y, z) of ZYX Euler angles (controllers/README.md §1)."""
    cf, sf = np.cos(e[:, 0] / 2), np.sin(e[:, 0] / 2)
    ct, st = np.cos(e[:, 1] / 2), np.sin(e[:, 1] / 2)
    cp, sp = np.cos(e[:, 2] / 2), np.sin(e[:, 2] / 2)
    return np.stack([cf * ct * cp + sf * st * sp, sf * ct * cp - cf * st * sp,
                     cf * st * cp + sf * ct * sp, cf * ct * sp - sf * st * cp], axis=1)


def observe(x: np.ndarray, lead: tuple[np.ndarray, np.ndarray, np.ndarray]) -> Observation:
    """The v2 observation of the state x (N, 12): yaw wrapped to (−π, π], R and quat from Σ."""
    euler = x[:, 6:9].copy()
    euler[:, 2] = np.pi - np.mod(np.pi - euler[:, 2], 2 * np.pi)
    return Observation(pos=x[:, 0:3].copy(), vel=x[:, 3:6].copy(), euler=euler, omega=x[:, 9:12].copy(),
                       leader_pos=lead[0], leader_vel=lead[1], quat=quat_from_euler(euler),
                       R=model.rotation_matrix(euler), leader_acc=lead[2])


def hover_leader(t: float):
    return np.array([0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3)


def line_leader(t: float, v=(1.0, 0.0, 0.0)):
    v = np.asarray(v, float)
    return np.array([0.0, 0.0, 1.0]) + v * t, v.copy(), np.zeros(3)


def circle_leader(t: float, r: float = 1.0, w: float = 0.5):
    c, s = math.cos(w * t), math.sin(w * t)
    return (np.array([r * c, r * s, 1.0]), np.array([-r * w * s, r * w * c, 0.0]),
            np.array([-r * w * w * c, -r * w * w * s, 0.0]))


def fly(ctrl: PIDController, af: Airframe, x0: np.ndarray, leader, duration: float, *,
        steps_per_call: int = 1, accel=None, use_kernel: bool = False) -> dict[str, np.ndarray]:
    """Closed loop for ``duration`` s. ``accel``: a world acceleration disturbance (N,3), constant
    or a function of t, applied as the force m·accel. Returns t, pos, ref (per step, after the
    step), the signals of every call, the transmissions and the commands."""
    n = ctrl.n
    steps = int(round(duration / H))
    x = np.array(x0, float)
    mass, inertia = af.mass, af.inertia
    thrust, torque = np.zeros(n), np.zeros((n, 3))
    offsets = np.asarray(ctrl.formation.offsets, float)
    out = {k: np.empty((steps, n, 3)) for k in ("pos", "ref", "euler")}
    sig, cmd = [], []
    sent = np.zeros((n, 2))
    for k in range(steps):
        t = k * H
        lead = leader(t)
        if k % steps_per_call == 0:
            obs = observe(x, lead)
            if k == 0:
                ctrl.reset(t, obs, af, H)
            if use_kernel:
                ctrl.kernel(k, t, obs.pos, obs.vel, obs.quat, obs.R, obs.euler, obs.omega, obs.leader_pos,
                            obs.leader_vel, obs.leader_acc, thrust, torque, ctrl.signals, ctrl.transmitted,
                            *ctrl.kernel_args)
            else:
                ctrl.step(k, t, obs, thrust, torque)
            sent += ctrl.transmitted
            sig.append(ctrl.signals.copy())
            cmd.append(np.concatenate([thrust[:, None], torque], axis=1))
        a = None if accel is None else (accel(t) if callable(accel) else np.broadcast_to(accel, (n, 3)))
        force = None if a is None else mass[:, None] * a
        x = model.rk4_step(x, H, thrust, torque, force, None, mass=mass, inertia=inertia, g=af.gravity)
        nxt = leader(t + H)
        out["pos"][k], out["ref"][k], out["euler"][k] = x[:, 0:3], nxt[0] + offsets, x[:, 6:9]
    out["t"] = (np.arange(steps) + 1) * H
    out["err"] = np.linalg.norm(out["pos"] - out["ref"], axis=2)  # (steps, N)
    out["signals"], out["cmd"], out["sent"] = np.array(sig), np.array(cmd), sent
    return out


def start(n: int, lead, offsets, delta=(0.0, 0.0, 0.0)) -> np.ndarray:
    """State (N, 12) at rest on the reference, displaced by ``delta`` [m]."""
    x = np.zeros((n, 12))
    x[:, 0:3] = lead[0] + np.asarray(offsets, float) + np.asarray(delta, float)
    x[:, 3:6] = lead[1]
    return x


def after(run, t0: float) -> np.ndarray:
    """Position errors [m] of every step after t0 s, (steps, N)."""
    return run["err"][run["t"] > t0]


def make(params: PIDParams | None = None, n: int = 1, offsets=None, adjacency=None) -> PIDController:
    off = np.zeros((n, 3)) if offsets is None else np.asarray(offsets, float)
    return PIDController(params, formation(off, adjacency))


def overshoot(run, axis: int, direction: float) -> float:
    """Largest excursion [m] past the reference along ``direction`` (±1) on ``axis``."""
    return float(np.max(direction * (run["pos"][:, 0, axis] - run["ref"][:, 0, axis])))


@pytest.fixture(scope="module")
def hover_run():
    """The paper airframe, default gains, time-driven, started 0.1 m off in x, y and z."""
    return fly(make(), airframe(1, **PAPER), start(1, hover_leader(0.0), np.zeros((1, 3)), (0.1, -0.1, 0.1)),
               hover_leader, 3.0)


# ---- closed loop ---------------------------------------------------------------------------

def test_hover_from_an_offset_settles_below_1_mm(hover_run):
    """Measured: max ‖e‖ = 0.75 mm after 2 s, 6 µm at 3 s; ‖e(0)‖ = 0.17 m."""
    e = after(hover_run, 2.0)
    assert e.max() < 1e-3, e.max()
    assert hover_run["err"][:200].max() > 0.1  # it did start off


def test_tracks_a_1_m_per_s_line_from_rest():
    """Start at rest on the line (1 m/s velocity error). Measured: 1.4 mm after 2 s, 17 µm after 3 s."""
    off = np.zeros((1, 3))
    x = start(1, line_leader(0.0), off)
    x[:, 3:6] = 0.0
    run = fly(make(), airframe(1, **PAPER), x, line_leader, 4.0)
    assert run["err"][:100].max() > 0.01  # the initial velocity error opened a gap
    e = after(run, 3.0)
    assert e.max() < 1e-2, e.max()
    assert e.max() < 1e-4, e.max()  # the stated, measured bound


def test_follows_a_circle():
    """Radius 1 m at 0.5 rad/s (0.5 m/s, 0.25 m/s² centripetal), started at rest on the circle.
    Without jerk feed-forward the tilt lags the rotating demand: steady error ≈ 20 µm
    (measured 2.03e-5 m over 3–5 s). Bound: 0.1 mm."""
    off = np.zeros((1, 3))
    x = start(1, circle_leader(0.0), off)
    x[:, 3:6] = 0.0
    run = fly(make(), airframe(1, **PAPER), x, circle_leader, 5.0)
    e = after(run, 3.0)
    assert e.max() < 1e-4, e.max()
    assert e.min() > 1e-6  # a real, non-zero steady lag: the bound measures something


def test_the_integrator_removes_a_constant_acceleration_disturbance():
    """1 m/s² world-frame acceleration along (0.6, 0, 0.8) from t = 0 (force m·D₁ through
    rk4_step). With k_i: measured 1.4e-8 m after 5 s (peak 10.9 mm). With k_i = 0 the PD keeps
    ‖e‖ = 1/k_p = 13.3 mm: the integrator is what removes it."""
    d = np.array([[0.6, 0.0, 0.8]])
    off = np.zeros((1, 3))
    x0 = start(1, hover_leader(0.0), off)
    with_i = fly(make(), airframe(1, **PAPER), x0, hover_leader, 5.5, accel=d)
    assert after(with_i, 5.0).max() < 1e-3, after(with_i, 5.0).max()
    assert with_i["err"].max() > 5e-3  # the disturbance did push it
    i_term = with_i["signals"][-1, 0, SIGNAL_LAYOUT["int_p"]] * PIDParams().ki
    np.testing.assert_allclose(i_term, -d[0], atol=1e-3)  # k_i I_p = −D₁
    without = fly(make(PIDParams(ki=0.0)), airframe(1, **PAPER), x0, hover_leader, 2.5, accel=d)
    e = after(without, 2.0)
    assert e.min() > 1e-2, e.min()
    np.testing.assert_allclose(e[-1], 1.0 / 75.0, rtol=1e-3)


def test_anti_windup_bounds_the_overshoot_after_saturation():
    """A 3 m step in x from rest: the correction-velocity limit and the tilt cone saturate the
    outer loop for ≈ 1.8 s. Conditional integration (default) freezes the x integral meanwhile,
    so the integrator adds almost nothing to the overshoot of the PD part alone (k_i = 0):
    measured 0.130 m against 0.115 m. With the clamp only (conditional off) 0.24 m; with neither
    measure (conditional off, clamp lifted) the integral winds up over the saturated phase and
    the overshoot exceeds 1 m (measured 6.3 m at 2 s, diverging)."""
    off = np.zeros((1, 3))
    x0 = start(1, hover_leader(0.0), off, (-3.0, 0.0, 0.0))
    run = fly(make(), airframe(1, **PAPER), x0, hover_leader, 3.0)
    frozen = run["signals"][:, 0, SIGNAL_LAYOUT["sat_p"].start]
    assert frozen[:1500].mean() > 0.9  # the x integrator was frozen during the saturated phase
    assert frozen[-500:].max() == 0.0  # and integrates again near the reference
    pd = fly(make(PIDParams(ki=0.0)), airframe(1, **PAPER), x0, hover_leader, 3.0)
    assert overshoot(run, 0, 1.0) < overshoot(pd, 0, 1.0) + 0.03, (overshoot(run, 0, 1.0), overshoot(pd, 0, 1.0))
    assert overshoot(run, 0, 1.0) < 0.2, overshoot(run, 0, 1.0)
    assert after(run, 2.8).max() < 0.01
    wound = fly(make(PIDParams(conditional=False, int_p_limit=1e6)), airframe(1, **PAPER), x0, hover_leader, 2.0)
    assert overshoot(wound, 0, 1.0) > 1.0, overshoot(wound, 0, 1.0)


def test_fixed_trigger_sends_fewer_commands_and_still_hovers(hover_run):
    """Thresholds 0.05 m/s² (a_d) and 2 rad/s² (α_d). Measured over 3 s (3000 calls): 295 position
    and 516 attitude transmissions, max ‖e‖ = 0.94 mm after 2 s."""
    ctrl = make(PIDParams(trigger="fixed", threshold=(0.05, 2.0)))
    run = fly(ctrl, airframe(1, **PAPER), start(1, hover_leader(0.0), np.zeros((1, 3)), (0.1, -0.1, 0.1)),
              hover_leader, 3.0)
    full = hover_run["sent"][0]
    assert full.tolist() == [3000.0, 3000.0]  # time-driven: every call, both loops
    sent = run["sent"][0]
    assert np.all(sent < 0.5 * full), sent
    assert ctrl.counts()["p"][0] == sent[0] and ctrl.counts()["att"][0] == sent[1]
    e = after(run, 2.0)
    assert e.max() < 5e-3, e.max()


def test_a_10_ms_period_holds_hover():
    """period = 10 ms: the harness calls the controller every 10th physics step and holds its
    outputs in between; the integrators run over 10 ms. Measured: 0.4 mm after 2 s."""
    ctrl = make(PIDParams(period=0.01))
    assert ctrl.period == 0.01
    run = fly(ctrl, airframe(1, **PAPER), start(1, hover_leader(0.0), np.zeros((1, 3)), (0.1, 0.0, 0.0)),
              hover_leader, 3.0, steps_per_call=10)
    assert len(run["signals"]) == 300
    assert after(run, 2.0).max() < 1e-3, after(run, 2.0).max()
    # the commands are held: 10 identical steps per call
    assert run["cmd"].shape == (300, 1, 4)


def test_the_integrators_use_the_controller_period():
    """One call with a constant error: I_p advances by T e_p, T = period (not h)."""
    for period, calls in ((None, 1e-3), (0.01, 0.01)):
        ctrl = make(PIDParams(period=period))
        x = start(1, hover_leader(0.0), np.zeros((1, 3)), (0.01, 0.0, 0.0))
        obs = observe(x, hover_leader(0.0))
        ctrl.reset(0.0, obs, airframe(1, **PAPER), H)
        F, tau = np.zeros(1), np.zeros((1, 3))
        ctrl.step(0, 0.0, obs, F, tau)
        ctrl.step(1, calls, obs, F, tau)
        np.testing.assert_allclose(ctrl.signals[0, SIGNAL_LAYOUT["int_p"]], [-0.01 * calls, 0, 0], rtol=1e-12)


def test_a_crazyflie_hovers_with_the_default_gains():
    """m = 27 g, J = diag(1.4e-5, 1.4e-5, 2.17e-5), 0.6 N, torques ≤ 0.01 N m: default PIDParams.
    Measured: 0.44 mm after 2 s (the normalised gains give the 1.4 kg response)."""
    run = fly(make(), airframe(1, **CRAZYFLIE), start(1, hover_leader(0.0), np.zeros((1, 3)), (0.1, 0.0, 0.0)),
              hover_leader, 2.5)
    assert after(run, 2.0).max() < 1e-3, after(run, 2.0).max()
    assert run["cmd"][:, 0, 0].max() <= 0.6 and np.abs(run["cmd"][:, 0, 1:]).max() <= 0.01
    assert abs(run["cmd"][-1, 0, 0] - 0.027 * G) < 1e-4  # hover thrust m g


# ---- formation -----------------------------------------------------------------------------

def test_consensus_error_is_the_documented_mix():
    """e_p,i = (1 − w)(y₀ + χ_i − p_i) − w Σ_j a_ij[(p_i − χ_i) − (p_j − χ_j)], same for e_v."""
    rng = np.random.default_rng(3)
    off = rng.normal(size=(4, 3))
    adj = np.array([[0, 0, 0, 0], [1, 0, 0, 0], [1, 0, 0, 0], [0, 2, 0.5, 0]], float)
    w = 0.3
    ctrl = make(PIDParams(consensus=w), n=4, offsets=off, adjacency=adj)
    x = np.zeros((4, 12))
    x[:, 0:6] = rng.normal(size=(4, 6))
    lead = (np.array([0.1, 0.2, 1.0]), np.array([0.3, -0.1, 0.0]), np.zeros(3))
    obs = observe(x, lead)
    ctrl.reset(0.0, obs, airframe(4, **PAPER), H)
    ctrl.step(0, 0.0, obs, np.zeros(4), np.zeros((4, 3)))
    q, v = x[:, 0:3] - off, x[:, 3:6]
    want_p = (1 - w) * (lead[0] - q) - w * np.einsum("ij,ijc->ic", adj, q[:, None, :] - q[None, :, :])
    want_v = (1 - w) * (lead[1] - v) - w * np.einsum("ij,ijc->ic", adj, v[:, None, :] - v[None, :, :])
    np.testing.assert_allclose(ctrl.signals[:, SIGNAL_LAYOUT["e_p"]], want_p, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(ctrl.signals[:, SIGNAL_LAYOUT["e_v"]], want_v, rtol=1e-12, atol=1e-14)


def test_a_formation_with_consensus_converges():
    """Three agents, chain leader → 0 → 1 → 2, w = 0.5, each started 0.1 m off in its own
    direction. Measured: max ‖e‖ = 60 µm after 3 s."""
    off = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    adj = np.zeros((3, 3))
    adj[1, 0] = adj[2, 1] = 1.0
    x0 = start(3, hover_leader(0.0), off)
    x0[:, 0:3] += [[0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, -0.1]]
    run = fly(make(PIDParams(consensus=0.5), n=3, offsets=off, adjacency=adj), airframe(3, **PAPER), x0,
              hover_leader, 3.5)
    assert after(run, 3.0).max() < 1e-3, after(run, 3.0).max(axis=0)


# ---- kernel, guards, parameters --------------------------------------------------------------

def test_kernel_and_step_give_identical_outputs():
    """Three agents, consensus, fixed trigger, a disturbance: the trajectories, commands, signals
    and transmissions through ``kernel(*, *kernel_args)`` equal those through ``step`` bit for bit."""
    off = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    adj = np.zeros((3, 3))
    adj[1, 0] = adj[2, 0] = adj[2, 1] = 1.0
    p = PIDParams(consensus=0.4, trigger="fixed", psi_d=(0.0, 0.3, -0.2))
    x0 = start(3, circle_leader(0.0), off, (0.05, -0.05, 0.02))
    runs = [fly(make(p, n=3, offsets=off, adjacency=adj), airframe(3, **PAPER), x0, circle_leader, 0.4,
                accel=lambda t: np.array([[0.5 * np.sin(3 * t), 0.2, 0.0]] * 3), use_kernel=use)
            for use in (False, True)]
    for key in ("pos", "signals", "cmd", "sent"):
        assert np.array_equal(runs[0][key], runs[1][key]), key


def test_kernel_has_the_v2_signature_and_is_cached():
    import inspect

    ctrl = make()
    assert ctrl.kernel is pid_step and ctrl.loops == ("p", "att")
    names = list(inspect.signature(pid_step.py_func).parameters)
    assert names[:15] == ["k", "t", "pos", "vel", "quat", "R", "euler", "omega", "leader_pos", "leader_vel",
                          "leader_acc", "thrust", "torque", "signals", "transmitted"]
    assert pid_step._cache.__class__.__name__ != "NullCache"  # cache=True
    assert ctrl.kernel_args == ()  # built by reset
    obs = observe(start(1, hover_leader(0.0), np.zeros((1, 3))), hover_leader(0.0))
    ctrl.reset(0.0, obs, airframe(1, **PAPER), H)
    assert [type(a).__name__ for a in ctrl.kernel_args] == ["PIDGains", "PIDState"]
    assert ctrl.signals.shape == (1, max(s.stop for s in ctrl.signal_layout.values()))
    for name, width in (("e_p", 3), ("e_v", 3), ("int_p", 3), ("acc_des", 3), ("euler_des", 3),
                        ("rate_des", 3), ("thrust_cmd", 1)):
        sl = ctrl.signal_layout[name]
        assert sl.stop - sl.start == width, name


def test_no_nan_out_even_for_bad_or_extreme_inputs():
    """A non-finite observation for one agent: that agent gets F = 0, τ = 0 and finite signals,
    the others are unaffected, and the next finite call recovers. An upside-down agent gets
    F = 0 (the projection on its thrust axis is negative), finite torques."""
    ctrl = make(n=2, offsets=[[0, 0, 0], [1, 0, 0]])
    af = airframe(2, **PAPER)
    x = start(2, hover_leader(0.0), ctrl.formation.offsets, (0.01, 0.0, 0.0))
    good = observe(x, hover_leader(0.0))
    ctrl.reset(0.0, good, af, H)
    F, tau = np.zeros(2), np.zeros((2, 3))
    ctrl.step(0, 0.0, good, F, tau)
    F_ref = F.copy()
    bad = good._replace(pos=good.pos.copy())
    bad.pos[0, 0] = np.nan
    ctrl.step(1, H, bad, F, tau)
    assert F[0] == 0.0 and np.all(tau[0] == 0.0)
    assert np.all(np.isfinite(ctrl.signals)) and np.all(np.isfinite(ctrl.transmitted))
    assert F[1] > 0 and np.isfinite(F[1])
    ctrl.step(2, 2 * H, good, F, tau)
    assert np.all(np.isfinite(F)) and np.all(np.isfinite(tau)) and abs(F[0] - F_ref[0]) < 0.1
    flipped = x.copy()
    flipped[:, 6] = np.pi  # roll π: upside down
    obs = observe(flipped, hover_leader(0.0))
    ctrl.step(3, 3 * H, obs, F, tau)
    assert np.all(F == 0.0) and np.all(np.isfinite(tau)) and np.all(np.isfinite(ctrl.signals))
    huge = observe(x * 1e6, (np.full(3, 1e6), np.full(3, -1e6), np.full(3, 1e6)))
    ctrl.step(4, 4 * H, huge, F, tau)
    assert np.all(np.isfinite(F)) and np.all(np.isfinite(tau)) and np.all(np.isfinite(ctrl.signals))
    assert np.all(F <= 48.0) and np.all(np.abs(tau) <= 100.0)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"kp": -1}, "pid.kp: must be ≥ 0, got -1"),
    ({"ki": float("nan")}, "pid.ki: must be finite, got nan"),
    ({"kd": "fast"}, "pid.kd: must be a number or a sequence of numbers, got 'fast'"),
    ({"kp": (1.0, 2.0)}, "pid.kp: must be a scalar, (3,) per axis or (N, 3), got (1.0, 2.0)"),
    ({"kp": np.ones((2, 2))}, "pid.kp: must be a scalar, (3,) per axis or (N, 3), got [[1.0, 1.0], [1.0, 1.0]]"),
    ({"vel_max": 0.0}, "pid.vel_max: must be > 0, got 0"),
    ({"vel_max": float("nan")}, "pid.vel_max: must be finite, got nan"),
    ({"int_p_limit": -0.5}, "pid.int_p_limit: must be ≥ 0, got -0.5"),
    ({"k_att": (10.0, 0.0, 5.0)}, "pid.k_att: must be > 0, got 0"),
    ({"rate_max": -1}, "pid.rate_max: must be > 0, got -1"),
    ({"kp_rate": float("inf")}, "pid.kp_rate: must be finite, got inf"),
    ({"ki_rate": -2}, "pid.ki_rate: must be ≥ 0, got -2"),
    ({"kd_rate": -0.1}, "pid.kd_rate: must be ≥ 0, got -0.1"),
    ({"int_rate_limit": -1}, "pid.int_rate_limit: must be ≥ 0, got -1"),
    ({"psi_d": [[0.1]]}, "pid.psi_d: must be a scalar or (N,) per agent, got [[0.1]]"),
    ({"tilt_max": 0.0}, "pid.tilt_max: must be > 0, got 0"),
    ({"tilt_max": 1.6}, "pid.tilt_max: must be < π/2, got 1.6"),
    ({"acc_z_min": 0}, "pid.acc_z_min: must be > 0, got 0"),
    ({"consensus": 1.5}, "pid.consensus: must be ≤ 1, got 1.5"),
    ({"consensus": -0.1}, "pid.consensus: must be ≥ 0, got -0.1"),
    ({"conditional": "yes"}, "pid.conditional: must be True or False, got 'yes'"),
    ({"period": 0.0}, "pid.period: must be > 0, got 0"),
    ({"period": "10ms"}, "pid.period: must be a real number, got '10ms'"),
    ({"trigger": "aetm"}, "pid.trigger: must be one of ['fixed', 'time'], got 'aetm'"),
    ({"threshold": -1.0}, "pid.threshold: must be > 0, got -1"),
    ({"threshold": (0.1,)}, "pid.threshold: must be a scalar or a pair (position, attitude), got (0.1,)"),
    ({"threshold": (0.1, 0.0)}, "pid.threshold[1]: must be > 0, got 0"),
])
def test_bad_parameters_raise_one_line_errors_naming_the_field(kwargs, message):
    with pytest.raises(ValueError) as info:
        PIDParams(**kwargs)
    assert str(info.value) == message
    assert "\n" not in str(info.value)


def test_valid_parameter_forms_are_accepted():
    """Scalars, per-axis (3,), per-agent (N,), (N,3) and vel_max = inf (limit off)."""
    p = PIDParams(kp=(60.0, 60.0, 80.0), kd=np.full((2, 3), 14.0), vel_max=float("inf"), psi_d=(0.0, 0.5),
                  tilt_max=0.3, threshold=0.1, period=0.002)
    assert p.thresholds() == (0.1, 0.1)
    ctrl = make(p, n=2)
    obs = observe(start(2, hover_leader(0.0), np.zeros((2, 3))), hover_leader(0.0))
    ctrl.reset(0.0, obs, airframe(2, **PAPER), H)
    gains = ctrl.kernel_args[0]
    assert gains.dt == 0.002 and gains.kp[1].tolist() == [60.0, 60.0, 80.0] and np.isinf(gains.vel_max).all()
    np.testing.assert_allclose(gains.ip_max, 4.0 / 125.0)
    np.testing.assert_allclose(gains.psi_d, [0.0, 0.5])


def test_bad_formation_airframe_and_reset_arguments_raise_one_line_errors():
    x = start(2, hover_leader(0.0), np.zeros((2, 3)))
    obs = observe(x, hover_leader(0.0))
    af = airframe(2, **PAPER)
    cases = [
        (lambda: PIDController(PIDParams(), None), "pid.formation: required"),
        (lambda: PIDController(PIDParams(), formation(np.zeros(3))), "pid.formation.offsets: shape (3,)"),
        (lambda: PIDController(PIDParams(), Formation(np.zeros((2, 3)), np.zeros((3, 3)), np.ones(2))),
         "pid.formation.adjacency: shape (3, 3), expected (2, 2)"),
        (lambda: PIDController(PIDParams(), formation(np.zeros((2, 3)), [[0, -1], [0, 0]])),
         "pid.formation.adjacency: a[0,1] must be finite and ≥ 0, got -1.0"),
        (lambda: make(PIDParams(consensus=1.0), n=2, adjacency=[[0, 0], [1, 0]]),
         "pid.consensus: 1 leaves agent 0 (no in-neighbours) without a position reference"),
        (lambda: make(PIDParams(kp=np.ones((3, 3))), n=2), "pid.kp: shape (3, 3) for N=2 agents"),
        (lambda: make(PIDParams(psi_d=(0.0, 0.1, 0.2)), n=2), "pid.psi_d: 3 values for N=2 agents"),
        (lambda: make(n=2).reset(0.0, obs, af, 0.0), "pid.h: physics step must be a finite number > 0"),
        (lambda: make(PIDParams(period=0.0015), n=2).reset(0.0, obs, af, H),
         "pid.period: must be a multiple of the physics step h = 0.001 s, got 0.0015"),
        (lambda: make(PIDParams(period=0.04), n=2).reset(0.0, obs, af, H),
         "pid.kp_rate: kp_rate·T must be < 2 (the rate loop is unstable at T = 0.04 s), got 60"),
        (lambda: make(n=2).reset(0.0, obs, af._replace(mass=np.array([1.4, -1.0])), H),
         "pid.airframe.mass: agent 1: must be finite and > 0, got -1.0"),
        (lambda: make(n=2).reset(0.0, obs, af._replace(inertia=np.ones(3)), H),
         "pid.airframe.inertia: shape (3,), expected (2, 3)"),
        (lambda: make(n=2).reset(0.0, obs, af._replace(thrust_max=np.array([48.0, 10.0])), H),
         "pid.airframe.thrust_max: agent 1: must exceed m g = 13.72 N to hover, got 10.0"),
        (lambda: make(n=2).reset(0.0, obs, af._replace(gravity=-9.8), H),
         "pid.airframe.gravity: must be a finite number > 0, got -9.8"),
        (lambda: make(n=2).reset(0.0, obs._replace(pos=np.zeros((3, 3))), af, H),
         "pid.observation.pos: shape (3, 3), expected (2, 3)"),
        (lambda: make(n=2).reset(0.0, obs._replace(omega=np.full((2, 3), np.nan)), af, H),
         "pid.observation.omega: agent 0: non-finite value nan"),
        (lambda: make(n=2).step(0, 0.0, obs, np.zeros(2), np.zeros((2, 3))),
         "PIDController.step called before reset"),
    ]
    for call, start_of_message in cases:
        with pytest.raises((ValueError, RuntimeError)) as info:
            call()
        assert str(info.value).startswith(start_of_message), str(info.value)
        assert "\n" not in str(info.value)


def test_an_observation_without_quat_R_or_leader_acc_is_accepted():
    """A hand-built v2 observation (quat = R = leader_acc = None): R comes from the Euler angles,
    ÿ₀ = 0; the commands equal those given R explicitly."""
    x = start(1, hover_leader(0.0), np.zeros((1, 3)), (0.05, 0.0, 0.0))
    x[:, 6:9] = [0.1, -0.2, 0.4]
    full = observe(x, hover_leader(0.0))
    bare = Observation(full.pos, full.vel, full.euler, full.omega, full.leader_pos, full.leader_vel)
    out = []
    for obs in (full, bare):
        ctrl = make()
        ctrl.reset(0.0, obs, airframe(1, **PAPER), H)
        F, tau = np.zeros(1), np.zeros((1, 3))
        ctrl.step(0, 0.0, obs, F, tau)
        out.append((F.copy(), tau.copy()))
    np.testing.assert_allclose(out[0][0], out[1][0], rtol=1e-12)
    np.testing.assert_allclose(out[0][1], out[1][1], rtol=1e-12, atol=1e-12)


def test_one_call_computes_the_documented_laws():
    """First call (integrals 0, no rate derivative) on a random state, checked against a numpy
    transcription of the module docstring: a_d, F = m a_d·(R e₃), Σ_d of (52), Ω_d = H⁻¹ k_att e_Σ,
    α_d = k_p,Ω e_Ω and τ = J α_d + Ω × JΩ (the gyroscopic term is included)."""
    rng = np.random.default_rng(7)
    n = 3
    off = rng.normal(size=(n, 3))
    p = PIDParams(psi_d=(2.9, 3.05, -3.0), rate_max=100.0, vel_max=float("inf"))
    ctrl = make(p, n=n, offsets=off)
    af = airframe(n, **PAPER)
    x = np.zeros((n, 12))
    x[:, 0:3] = off + rng.normal(scale=0.01, size=(n, 3))
    x[:, 3:6] = rng.normal(scale=0.05, size=(n, 3))
    x[:, 6:9] = rng.normal(scale=0.1, size=(n, 3)) + [0.0, 0.0, 3.1]
    x[:, 9:12] = rng.normal(scale=2.0, size=(n, 3))
    lead = (np.array([0.0, 0.0, 0.0]), np.array([0.05, 0.0, -0.05]), np.array([0.2, -0.1, 0.3]))
    obs = observe(x, lead)
    ctrl.reset(0.0, obs, af, H)
    F, tau = np.zeros(n), np.zeros((n, 3))
    ctrl.step(0, 0.0, obs, F, tau)
    sig = ctrl.signals
    e = lead[0] + off - obs.pos
    ev = lead[1] - obs.vel
    a = lead[2] + 75.0 * e + 15.0 * ev + [0.0, 0.0, G]
    assert np.all(np.hypot(a[:, 0], a[:, 1]) < a[:, 2] * np.tan(0.9 * np.pi / 6))  # inside the cone
    np.testing.assert_allclose(sig[:, SIGNAL_LAYOUT["acc_des"]], a, rtol=1e-12)
    np.testing.assert_allclose(F, 1.4 * np.einsum("ni,ni->n", a, obs.R[:, :, 2]), rtol=1e-12)
    psi = np.array([2.9, 3.05, -3.0])
    c, s = np.cos(psi), np.sin(psi)
    theta_d = np.arctan((a[:, 0] * c + a[:, 1] * s) / a[:, 2])
    phi_d = np.arctan((a[:, 0] * s - a[:, 1] * c) * np.cos(theta_d) / a[:, 2])
    sd = np.stack([phi_d, theta_d, psi], axis=1)
    np.testing.assert_allclose(sig[:, SIGNAL_LAYOUT["euler_des"]], sd, rtol=1e-12)
    # (F/m) R(Σ_d) e₃ = a_d exactly (no guard active)
    np.testing.assert_allclose(model.rotation_matrix(sd)[:, :, 2] * (np.linalg.norm(a, axis=1))[:, None], a,
                               rtol=1e-12)
    es = sd - obs.euler
    es[:, 2] = np.pi - np.mod(np.pi - es[:, 2], 2 * np.pi)
    # agent 2: ψ_d = −3.0, ψ ≈ 3.1: ψ_d − ψ ≈ −6.1 wraps to ≈ 0.2, the short way round
    assert abs(sd[2, 2] - obs.euler[2, 2]) > 5.0 and abs(es[2, 2]) < 0.5
    np.testing.assert_allclose(sig[:, SIGNAL_LAYOUT["e_att"]], es, rtol=1e-12, atol=1e-15)
    Hinv = np.linalg.inv(model.euler_rate_matrix(obs.euler))
    rd = np.einsum("nij,nj->ni", Hinv, 25.0 * es)
    np.testing.assert_allclose(sig[:, SIGNAL_LAYOUT["rate_des"]], rd, rtol=1e-10, atol=1e-12)
    alpha = 60.0 * (rd - obs.omega)
    J = af.inertia
    want = J * alpha + np.cross(obs.omega, J * obs.omega)
    np.testing.assert_allclose(tau, want, rtol=1e-10, atol=1e-12)
    assert np.abs(np.cross(obs.omega, J * obs.omega)).max() > 1e-3  # the gyro term matters here


def test_read_only_inputs_need_no_second_compiled_kernel():
    """The gains record holds writable copies of the airframe's arrays and of per-agent gains,
    whatever the caller's (the runner's airframe is read-only, a test's is not): numba compiles
    ``pid_step`` once for both."""
    import numba

    x0 = np.zeros((2, 12))
    x0[:, 2] = 1.0
    frozen = airframe(2, 0.03, (1.4e-5, 1.4e-5, 2.2e-5), 0.6, (0.01, 0.01, 0.003))
    k_att = np.full((2, 3), 8.0)
    for a in (*frozen[:4], k_att):
        a.setflags(write=False)
    types = []
    for af, params in ((airframe(2, 0.03, (1.4e-5, 1.4e-5, 2.2e-5), 0.6, (0.01, 0.01, 0.003)), PIDParams()),
                       (frozen, PIDParams(k_att=k_att))):
        ctrl = make(params, n=2)
        ctrl.reset(0.0, observe(x0, hover_leader(0.0)), af, H)
        types.append(numba.typeof(ctrl.kernel_args))
    assert types[0] == types[1]
