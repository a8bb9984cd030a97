"""The SE(3) geometric tracking baseline (controllers/baselines/se3/controller.py) in closed loop with the
reference model of eq. (1) (quavmj.physics.reference_model, RK4, h = 1 ms), MuJoCo-free.

The harness below builds a protocol-v2 ``Observation`` every step (R from the Euler angles, a
quaternion from R, leader functions with analytic derivatives), calls ``step`` every control
period and clips thrust and torque to the airframe's limits as the plant does.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from quavmj.controllers.baselines.se3.controller import SIGNAL_LAYOUT, SE3Controller, SE3Params, se3_step
from quavmj.controllers.interface import Airframe, Formation, Observation
from quavmj.physics.reference_model import rk4_step, rotation_matrix

pytestmark = pytest.mark.compile_group("baselines-then-network-loop", 1)

H = 1e-3
G = 9.8
E3 = np.array([0.0, 0.0, 1.0])


# ---- harness ---------------------------------------------------------------------------------

def quat_from_R(R: np.ndarray) -> np.ndarray:
    """(w, x, y, z) of each body→world rotation ``(N,3,3)`` (Shepperd's branch choice)."""
    q = np.empty((R.shape[0], 4))
    for i, M in enumerate(R):
        tr = M[0, 0] + M[1, 1] + M[2, 2]
        if tr > 0:
            s = 2.0 * math.sqrt(1.0 + tr)
            q[i] = [0.25 * s, (M[2, 1] - M[1, 2]) / s, (M[0, 2] - M[2, 0]) / s, (M[1, 0] - M[0, 1]) / s]
        elif M[0, 0] > M[1, 1] and M[0, 0] > M[2, 2]:
            s = 2.0 * math.sqrt(1.0 + M[0, 0] - M[1, 1] - M[2, 2])
            q[i] = [(M[2, 1] - M[1, 2]) / s, 0.25 * s, (M[0, 1] + M[1, 0]) / s, (M[0, 2] + M[2, 0]) / s]
        elif M[1, 1] > M[2, 2]:
            s = 2.0 * math.sqrt(1.0 + M[1, 1] - M[0, 0] - M[2, 2])
            q[i] = [(M[0, 2] - M[2, 0]) / s, (M[0, 1] + M[1, 0]) / s, 0.25 * s, (M[1, 2] + M[2, 1]) / s]
        else:
            s = 2.0 * math.sqrt(1.0 + M[2, 2] - M[0, 0] - M[1, 1])
            q[i] = [(M[1, 0] - M[0, 1]) / s, (M[0, 2] + M[2, 0]) / s, (M[1, 2] + M[2, 1]) / s, 0.25 * s]
    return q


def observe(x: np.ndarray, t: float, leader) -> Observation:
    p, v, a = leader(t)
    R = rotation_matrix(x[:, 6:9])
    return Observation(x[:, 0:3].copy(), x[:, 3:6].copy(), x[:, 6:9].copy(), x[:, 9:12].copy(),
                       p, v, quat_from_R(R), R, a)


def simulate(ctrl: SE3Controller, leader, x0: np.ndarray, af: Airframe, T: float) -> dict:
    """Closed loop for T seconds; per step: tracking error ‖p − y₀ − χ‖, tilt ∠(R e₃, e₃), yaw."""
    n, x = x0.shape[0], x0.copy()
    steps = int(round(T / H))
    every = 1 if ctrl.period is None else int(round(ctrl.period / H))
    F, tau = np.zeros(n), np.zeros((n, 3))
    err, tilt, yaw = np.empty((steps + 1, n)), np.empty((steps + 1, n)), np.empty((steps + 1, n))
    sent, finite = np.zeros((n, 2)), True
    off = np.asarray(ctrl.formation.offsets, float)
    ctrl.reset(0.0, observe(x, 0.0, leader), af, H)
    for k in range(steps + 1):
        t = k * H
        o = observe(x, t, leader)
        err[k] = np.linalg.norm(o.pos - o.leader_pos - off, axis=1)
        tilt[k] = np.arccos(np.clip(o.R[:, 2, 2], -1.0, 1.0))
        yaw[k] = o.euler[:, 2]
        if k == steps:
            break
        if k % every == 0:
            ctrl.step(k, t, o, F, tau)
            sent += ctrl.transmitted
            finite &= bool(np.all(np.isfinite(F)) and np.all(np.isfinite(tau)) and np.all(np.isfinite(ctrl.signals)))
        x = rk4_step(x, H, np.clip(F, 0.0, af.thrust_max), np.clip(tau, -af.torque_max, af.torque_max),
                     mass=af.mass, inertia=af.inertia, g=af.gravity)
    return {"t": np.arange(steps + 1) * H, "err": err, "tilt": tilt, "yaw": yaw, "sent": sent,
            "finite": finite, "x": x}


def paper_airframe(n: int) -> Airframe:
    """The paper's 1.4 kg quadrotor: J = diag(0.0211, 0.0219, 0.0366), thrust 0–48 N, |τ| ≤ 100 N m."""
    return Airframe(np.full(n, 1.4), np.tile([0.0211, 0.0219, 0.0366], (n, 1)), np.full(n, 48.0),
                    np.full((n, 3), 100.0), G)


def crazyflie_airframe(n: int) -> Airframe:
    """Crazyflie-like: 27 g, J = diag(1.4e-5, 1.4e-5, 2.17e-5); ~2.2 mg of thrust, mN m torques."""
    return Airframe(np.full(n, 0.027), np.tile([1.4e-5, 1.4e-5, 2.17e-5], (n, 1)), np.full(n, 0.6),
                    np.tile([1e-2, 1e-2, 3e-3], (n, 1)), G)


def single(offset=(0.0, 0.0, 0.0)) -> Formation:
    return Formation(np.array([offset], float), np.zeros((1, 1)), np.ones(1))


def start(p, euler=(0.0, 0.0, 0.0)) -> np.ndarray:
    x = np.zeros((1, 12))
    x[0, 0:3], x[0, 6:9] = p, euler
    return x


def hover_leader(t):
    return np.array([0.0, 0.0, 1.0]), np.zeros(3), np.zeros(3)


def line_leader(t):
    """1 m/s along x at 1 m height."""
    return np.array([t, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), np.zeros(3)


def circle_leader(t, r=1.0, w=0.5):
    """Radius 1 m at 0.5 rad/s (0.5 m/s, 0.25 m/s² centripetal)."""
    c, s = math.cos(w * t), math.sin(w * t)
    return (np.array([r * c, r * s, 1.0]), np.array([-r * w * s, r * w * c, 0.0]),
            np.array([-r * w * w * c, -r * w * w * s, 0.0]))


_RUNS: dict = {}


def cached(name: str, make):
    if name not in _RUNS:
        _RUNS[name] = make()
    return _RUNS[name]


def hover_run(trigger="time"):
    """1.4 kg, start 0.1 m off in x (and 0.5 rad off in yaw: ψ_d = 0.5), no disturbance, 3 s."""
    return cached(f"hover-{trigger}", lambda: simulate(
        SE3Controller(SE3Params(psi_d=0.5, trigger=trigger), single()), hover_leader,
        start([0.1, 0.0, 1.0]), paper_airframe(1), 3.0))


# ---- closed-loop tracking ------------------------------------------------------------------

def test_hover_holds_position_to_1mm_after_2s():
    r = hover_run()
    assert r["finite"]
    late = r["err"][r["t"] >= 2.0]
    assert late.max() < 1e-3, late.max()  # measured 0.64 mm at 2 s, falling
    assert r["err"][0, 0] == pytest.approx(0.1)
    assert abs(r["yaw"][-1, 0] - 0.5) < 1e-3  # ψ → ψ_d = 0.5
    assert r["sent"].tolist() == [[3000.0, 3000.0]]  # time-driven: every call transmits


def test_tracks_a_1_m_per_s_line_to_1cm_in_steady_state():
    r = simulate(SE3Controller(SE3Params(), single()), line_leader, start([0.0, 0.0, 1.0]),
                 paper_airframe(1), 6.0)
    assert r["finite"]
    assert r["err"].max() > 0.05  # the start at rest lags a moving reference: a real transient
    steady = r["err"][r["t"] >= 4.0]
    assert steady.max() < 1e-2, steady.max()  # measured 4e-6 m from 4 s on


def test_follows_a_1m_circle_at_half_rad_per_s():
    r = simulate(SE3Controller(SE3Params(), single()), circle_leader, start([1.0, 0.0, 1.0]),
                 paper_airframe(1), 7.0)
    assert r["finite"]
    late = r["err"][r["t"] >= 5.0]
    # measured 0.77 mm after 5 s: the lag of the neglected Ω_d (module docstring)
    assert late.max() < 2e-2, late.max()
    assert late.max() < 2e-3, late.max()


def test_recovers_from_a_60_degree_initial_roll():
    r = simulate(SE3Controller(SE3Params(), single()), hover_leader, start([0.0, 0.0, 1.0], (math.pi / 3, 0, 0)),
                 paper_airframe(1), 3.0)
    assert r["finite"]
    t, err, tilt = r["t"], r["err"][:, 0], r["tilt"][:, 0]
    assert tilt[0] == pytest.approx(math.pi / 3)
    peak = err.max()
    assert peak > 0.02  # the roll throws the vehicle sideways before it recovers
    k1, k2, k3 = (int(np.searchsorted(t, s)) for s in (1.0, 2.0, 3.0))
    assert err[k3] < err[k2] < err[k1] < peak  # error shrinking
    assert err[k3] < 1e-3, err[k3]  # measured 0.1 mm at 3 s
    assert tilt[t >= 1.0].max() < math.radians(1.0)  # attitude converged (measured 0.3° at 1 s)


def test_fixed_trigger_sends_fewer_commands_and_still_hovers_to_5mm():
    fixed, timed = hover_run("fixed"), hover_run("time")
    assert fixed["finite"]
    late = fixed["err"][fixed["t"] >= 2.0]
    assert late.max() < 5e-3, late.max()  # measured 2.1 mm (the dead band of the held A/m)
    # measured 41 position and 192 attitude commands in 3000 calls
    assert np.all(fixed["sent"] < 0.2 * timed["sent"]), (fixed["sent"], timed["sent"])
    assert np.all(fixed["sent"] >= 1)  # the first call always transmits


def test_a_crazyflie_hovers_with_the_same_default_gains():
    ctrl = SE3Controller(SE3Params(), single())
    r = simulate(ctrl, hover_leader, start([0.1, 0.0, 1.0]), crazyflie_airframe(1), 3.0)
    assert r["finite"]
    late = r["err"][r["t"] >= 2.0]
    assert late.max() < 1e-3, late.max()
    rec = ctrl.kernel_args[0]
    # the gains were scaled to the 27 g airframe: k_x = m ω_x², k_R = J ω_R²
    assert rec.kx[0, 0] == pytest.approx(0.027 * 16.0) and rec.kR[0, 0] == pytest.approx(1.4e-5 * 400.0)


def test_hover_with_a_control_period_of_10ms():
    ctrl = SE3Controller(SE3Params(period=0.01), single())
    r = simulate(ctrl, hover_leader, start([0.1, 0.0, 1.0]), paper_airframe(1), 3.0)
    assert r["sent"].tolist() == [[300.0, 300.0]]
    assert r["err"][r["t"] >= 2.0].max() < 1e-3


# ---- formation and consensus ---------------------------------------------------------------

def four_agents() -> Formation:
    off = np.array([[1.0, -1.0, 0.0], [-1.0, 1.0, 0.0], [2.0, -2.0, 0.0], [-2.0, 2.0, 0.0]])
    a = np.zeros((4, 4))
    a[1, 0] = a[2, 0] = a[3, 1] = a[3, 2] = 1.0
    return Formation(off, a, np.array([1.0, 0.0, 0.0, 0.0]))


def random_obs(n: int, seed: int, leader_acc=(0.1, -0.2, 0.3)) -> Observation:
    rng = np.random.default_rng(seed)
    euler = rng.uniform(-0.4, 0.4, (n, 3))
    R = rotation_matrix(euler)
    return Observation(rng.normal(0, 1, (n, 3)), rng.normal(0, 1, (n, 3)), euler, rng.normal(0, 1, (n, 3)),
                       rng.normal(0, 1, 3), rng.normal(0, 1, 3), quat_from_R(R), R, np.array(leader_acc, float))


def test_consensus_errors_follow_their_definition():
    f = four_agents()
    w = 0.3
    ctrl = SE3Controller(SE3Params(consensus=w), f)
    obs = random_obs(4, 1)
    ctrl.reset(0.0, obs, paper_airframe(4), H)
    F, tau = np.zeros(4), np.zeros((4, 3))
    ctrl.step(0, 0.0, obs, F, tau)
    q = obs.pos - f.offsets
    ex = (1 - w) * (q - obs.leader_pos) + w * np.einsum("ij,ijc->ic", f.adjacency, q[:, None, :] - q[None, :, :])
    ev = (1 - w) * (obs.vel - obs.leader_vel) + w * np.einsum(
        "ij,ijc->ic", f.adjacency, obs.vel[:, None, :] - obs.vel[None, :, :])
    s = ctrl.signals
    np.testing.assert_allclose(s[:, SIGNAL_LAYOUT["e_x"]], ex, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s[:, SIGNAL_LAYOUT["e_v"]], ev, rtol=0, atol=1e-12)
    m, kx, kv = 1.4, 1.4 * 16.0, 2.0 * 1.4 * 4.0
    A = -kx * ex - kv * ev + m * G * E3 + m * obs.leader_acc
    np.testing.assert_allclose(s[:, SIGNAL_LAYOUT["force_des"]], A, rtol=1e-12, atol=1e-12)
    Re3 = obs.R[:, :, 2]
    np.testing.assert_allclose(F, np.sum(A * Re3, axis=1), rtol=1e-12, atol=1e-12)  # F = A·(R e₃)
    np.testing.assert_allclose(s[:, SIGNAL_LAYOUT["thrust_cmd"]][:, 0], F)
    tilt = np.arccos(A[:, 2] / np.linalg.norm(A, axis=1))
    np.testing.assert_allclose(s[:, SIGNAL_LAYOUT["tilt_des"]][:, 0], tilt, atol=1e-12)


def test_attitude_error_and_moment_follow_lee():
    """e_R = ½ vee(R_dᵀR − RᵀR_d), M = −k_R e_R − k_Ω Ω + Ω × JΩ, with R_d built from A and ψ_d."""
    f = four_agents()
    ctrl = SE3Controller(SE3Params(psi_d=0.5), f)
    obs = random_obs(4, 2)
    af = paper_airframe(4)
    ctrl.reset(0.0, obs, af, H)
    F, tau = np.zeros(4), np.zeros((4, 3))
    ctrl.step(0, 0.0, obs, F, tau)
    s = ctrl.signals
    A = s[:, SIGNAL_LAYOUT["force_des"]]
    J = af.inertia
    for i in range(4):
        b3 = A[i] / np.linalg.norm(A[i])
        b2 = np.cross(b3, [math.cos(0.5), math.sin(0.5), 0.0])
        b2 /= np.linalg.norm(b2)
        Rd = np.column_stack([np.cross(b2, b3), b2, b3])
        S = Rd.T @ obs.R[i] - obs.R[i].T @ Rd
        eR = 0.5 * np.array([S[2, 1], S[0, 2], S[1, 0]])
        W = obs.omega[i]
        M = -J[i] * 400.0 * eR - 2.0 * J[i] * 20.0 * W + np.cross(W, J[i] * W)
        np.testing.assert_allclose(s[i, SIGNAL_LAYOUT["e_R"]], eR, atol=1e-12)
        np.testing.assert_allclose(s[i, SIGNAL_LAYOUT["e_Omega"]], W, atol=0)
        np.testing.assert_allclose(tau[i], M, rtol=1e-12, atol=1e-12)


def test_formation_with_consensus_hovers_on_its_offsets():
    f = four_agents()
    x0 = np.zeros((4, 12))
    x0[:, 0:3] = f.offsets + [0.0, 0.0, 1.0] + np.random.default_rng(0).normal(0, 0.1, (4, 3))
    r = simulate(SE3Controller(SE3Params(consensus=0.5, psi_d=0.5), f), hover_leader, x0, paper_airframe(4), 3.0)
    assert r["finite"]
    assert r["err"][0].max() > 0.05
    assert r["err"][-1].max() < 2e-3, r["err"][-1]


# ---- kernel == step; guards ----------------------------------------------------------------

@pytest.mark.parametrize("params", [SE3Params(), SE3Params(trigger="fixed", consensus=0.4, psi_d=(0.1, 0.2, 0.3, 0.4))])
def test_kernel_and_step_give_identical_outputs(params):
    f, af = four_agents(), paper_airframe(4)
    a, b = SE3Controller(params, f), SE3Controller(params, f)
    obs0 = random_obs(4, 10)
    a.reset(0.0, obs0, af, H)
    b.reset(0.0, obs0, af, H)
    Fa, Ta, Fb, Tb = np.zeros(4), np.zeros((4, 3)), np.zeros(4), np.zeros((4, 3))
    for k in range(20):
        obs = random_obs(4, 100 + k)
        obs = obs._replace(pos=obs0.pos + 1e-3 * obs.pos, vel=obs0.vel + 1e-3 * obs.vel)
        a.step(k, k * H, obs, Fa, Ta)
        b.kernel(k, k * H, obs.pos, obs.vel, obs.quat, obs.R, obs.euler, obs.omega, obs.leader_pos,
                 obs.leader_vel, obs.leader_acc, Fb, Tb, b.signals, b.transmitted, *b.kernel_args)
        assert np.array_equal(Fa, Fb) and np.array_equal(Ta, Tb)
        assert np.array_equal(a.signals, b.signals) and np.array_equal(a.transmitted, b.transmitted)
        assert np.all(np.isfinite(Fa)) and np.all(np.isfinite(Ta))
    assert b.kernel is se3_step
    assert np.array_equal(a.counts()["p"], b.counts()["p"])


def test_step_without_R_quat_or_leader_acc_uses_euler_and_zero_feedforward():
    f, af = four_agents(), paper_airframe(4)
    full = random_obs(4, 3, leader_acc=(0.0, 0.0, 0.0))
    bare = Observation(full.pos, full.vel, full.euler, full.omega, full.leader_pos, full.leader_vel)
    a, b = SE3Controller(None, f), SE3Controller(None, f)
    a.reset(0.0, full, af, H)
    b.reset(0.0, bare, af, H)
    Fa, Ta, Fb, Tb = np.zeros(4), np.zeros((4, 3)), np.zeros(4), np.zeros((4, 3))
    a.step(0, 0.0, full, Fa, Ta)
    b.step(0, 0.0, bare, Fb, Tb)
    np.testing.assert_allclose(Fb, Fa, rtol=1e-14)
    np.testing.assert_allclose(Tb, Ta, rtol=1e-12, atol=1e-14)


def test_zero_desired_force_and_a_horizontal_demand_give_finite_commands():
    ctrl = SE3Controller(SE3Params(), single())
    x = start([0.0, 0.0, 1.0])
    ctrl.reset(0.0, observe(x, 0.0, hover_leader), paper_airframe(1), H)
    F, tau = np.zeros(1), np.zeros((1, 3))
    for acc in ([0.0, 0.0, -G], [5.0, 0.0, -G], [0.0, 3.0, -G]):
        # A = 0 (free-fall reference), then A ∥ b₁c = e₁ (ψ_d = 0), then A ∥ e₂
        o = observe(x, 0.0, lambda t: (np.array([0.0, 0.0, 1.0]), np.zeros(3), np.array(acc)))
        ctrl.step(1, 0.0, o, F, tau)
        assert np.all(np.isfinite(F)) and np.all(np.isfinite(tau)) and np.all(np.isfinite(ctrl.signals)), acc
    assert ctrl.signals[0, SIGNAL_LAYOUT["tilt_des"]][0] == pytest.approx(math.pi / 2)



def test_a_nan_in_the_observation_gives_zero_commands_for_that_agent_only():
    f, af = four_agents(), paper_airframe(4)
    ctrl = SE3Controller(SE3Params(), f)
    obs = random_obs(4, 5)
    ctrl.reset(0.0, obs, af, H)
    F, tau = np.zeros(4), np.zeros((4, 3))
    ctrl.step(0, 0.0, obs, F, tau)
    F0, tau0 = F.copy(), tau.copy()
    pos = obs.pos.copy()
    pos[1, 0] = np.nan
    ctrl.step(1, H, obs._replace(pos=pos), F, tau)
    assert F[1] == 0.0 and np.all(tau[1] == 0.0)
    keep = [0, 2, 3]
    assert np.array_equal(F[keep], F0[keep]) and np.array_equal(tau[keep], tau0[keep])
    ctrl.step(2, 2 * H, obs, F, tau)  # finite again: the agent's loops retransmit at once
    assert np.array_equal(F, F0) and np.array_equal(tau, tau0)


# ---- validation ----------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, message", [
    ({"omega_x": -1}, "se3.omega_x: must be > 0, got -1"),
    ({"zeta_x": 0.0}, "se3.zeta_x: must be > 0, got 0.0"),
    ({"omega_R": float("nan")}, "se3.omega_R: must be finite, got nan"),
    ({"zeta_R": (1.0, -2.0, 1.0)}, "se3.zeta_R[1]: must be > 0, got -2.0"),
    ({"omega_x": (1.0, 2.0)}, "se3.omega_x: must be a scalar or a sequence of 3 values, got (1.0, 2.0)"),
    ({"omega_R": "fast"}, "se3.omega_R: must be a real number, got 'fast'"),
    ({"psi_d": float("inf")}, "se3.psi_d: must be finite, got inf"),
    ({"consensus": 1.5}, "se3.consensus: must be <= 1, got 1.5"),
    ({"consensus": -0.1}, "se3.consensus: must be >= 0, got -0.1"),
    ({"period": 0.0}, "se3.period: must be > 0, got 0.0"),
    ({"trigger": "aetm"}, "se3.trigger: must be one of ['fixed', 'time'], got 'aetm'"),
    ({"threshold": -0.1}, "se3.threshold: must be > 0, got -0.1"),
    ({"threshold": (0.1, 0.0)}, "se3.threshold[1]: must be > 0, got 0.0"),
    ({"omega_x": True}, "se3.omega_x: must be a real number, got True"),
])
def test_bad_parameters_raise_one_line_errors_naming_the_field(kwargs, message):
    with pytest.raises(ValueError) as exc:
        SE3Params(**kwargs)
    assert str(exc.value) == message
    assert "\n" not in str(exc.value)


def _one_line(exc) -> str:
    s = str(exc.value)
    assert "\n" not in s
    return s


def test_bad_construction_and_reset_inputs_raise_one_line_errors():
    with pytest.raises(ValueError, match=r"^se3\.formation: required") as e:
        SE3Controller(SE3Params())
    _one_line(e)
    f = four_agents()
    with pytest.raises(ValueError, match=r"^se3\.psi_d: 2 values for N=4") as e:
        SE3Controller(SE3Params(psi_d=(0.1, 0.2)), f)
    _one_line(e)
    with pytest.raises(ValueError, match=r"^se3\.formation\.adjacency: shape \(3, 3\)") as e:
        SE3Controller(None, f._replace(adjacency=np.zeros((3, 3))))
    _one_line(e)
    with pytest.raises(ValueError, match=r"^se3\.consensus: 1 leaves agent 0") as e:
        SE3Controller(SE3Params(consensus=1.0), f)
    _one_line(e)
    ctrl, af, obs = SE3Controller(SE3Params(period=0.0025), f), paper_airframe(4), random_obs(4, 0)
    with pytest.raises(ValueError, match=r"^se3\.period: must be a multiple of the physics step h = 0\.001 s, got 0\.0025") as e:
        ctrl.reset(0.0, obs, af, H)
    _one_line(e)
    ctrl = SE3Controller(None, f)
    with pytest.raises(RuntimeError, match="before reset"):
        ctrl.step(0, 0.0, obs, np.zeros(4), np.zeros((4, 3)))
    bad_pos = obs.pos.copy()
    bad_pos[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"^se3\.observation\.pos: agent 2: non-finite") as e:
        ctrl.reset(0.0, obs._replace(pos=bad_pos), af, H)
    _one_line(e)
    R = obs.R.copy()
    R[1] *= 2.0
    with pytest.raises(ValueError, match=r"^se3\.observation\.R: agent 1: not a rotation") as e:
        ctrl.reset(0.0, obs._replace(R=R), af, H)
    _one_line(e)
    with pytest.raises(ValueError, match=r"^se3\.airframe\.mass: agent 3: must be finite and > 0") as e:
        ctrl.reset(0.0, obs, af._replace(mass=np.array([1.4, 1.4, 1.4, -1.0])), H)
    _one_line(e)
    with pytest.raises(ValueError, match=r"^se3\.airframe\.inertia: shape \(4,\)") as e:
        ctrl.reset(0.0, obs, af._replace(inertia=np.ones(4)), H)
    _one_line(e)
    # F cannot be computed: a free-falling reference with zero errors leaves A = 0 at t0.
    one = SE3Controller(None, single())
    x = start([0.0, 0.0, 1.0])
    o = observe(x, 0.0, lambda t: (np.array([0.0, 0.0, 1.0]), np.zeros(3), np.array([0.0, 0.0, -G])))
    with pytest.raises(ValueError, match=r"^se3\.reset: agent 0: desired force A/m = 0 m/s²") as e:
        one.reset(0.0, o, paper_airframe(1), H)
    _one_line(e)
