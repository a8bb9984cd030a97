"""MuJoCo scene vs the eq. (1) reference model (controllers/README.md §14).

Open-loop replays of random-but-bounded zero-order-hold thrust/torque sequences with the paper's
disturbances, through the real per-step path (read_state -> apply -> mj_step).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from quavmj.physics import reference_model as ref
from quavmj.physics.actuation import apply
from quavmj.physics.disturbances import PaperSinusoids
from quavmj.physics.scene import build_scene
from quavmj.physics.scene_config import SceneConfig
from quavmj.physics.state import PlantState, read_state

N = 4
T = 1.0


def _inputs(h: float, seed: int = 0, hold_s: float = 0.02):
    """Initial state and ZOH commands: thrust 0.8-1.2 m g, torques +-0.05 N m, held for 20 ms."""
    rng = np.random.default_rng(seed)
    init = dict(
        init_euler=rng.uniform(-0.3, 0.3, (N, 3)),
        init_omega=rng.uniform(-1.0, 1.0, (N, 3)),
        init_vel=rng.uniform(-1.0, 1.0, (N, 3)),
    )
    steps = int(round(T / h))
    hold = max(1, int(round(hold_s / h)))
    segments = -(-steps // hold)
    thrust = np.repeat(rng.uniform(0.8, 1.2, (segments, N)) * 1.4 * 9.8, hold, axis=0)[:steps]
    torque = np.repeat(rng.uniform(-0.05, 0.05, (segments, N, 3)), hold, axis=0)[:steps]
    D1, D2 = PaperSinusoids.paper().time_series(np.arange(steps) * h)
    return init, thrust, torque, D1, D2


def _replay(config: SceneConfig, thrust, torque, D1, D2):
    scene = build_scene(config)
    state = PlantState.empty(config.n_agents)
    clipped = np.zeros(config.n_agents, dtype=bool)
    steps = thrust.shape[0]
    pos = np.empty((steps + 1, config.n_agents, 3))
    R = np.empty((steps + 1, config.n_agents, 3, 3))
    euler = np.empty_like(pos)
    omega = np.empty_like(pos)
    read_state(scene, state)
    for k in range(steps + 1):
        pos[k], R[k], euler[k], omega[k] = state.pos, state.R, state.euler, state.omega
        if k == steps:
            break
        assert apply(scene, state, thrust[k], torque[k], D1[k], D2[k], clipped) == 0
        mujoco.mj_step(scene.model, scene.data)
        read_state(scene, state)
    return pos, R, euler, omega


def _rotation_gap(Ra, Rb):
    """Angle [rad] of ``Ra^T Rb``, from its skew part (accurate for small angles)."""
    M = np.einsum("...ji,...jk->...ik", Ra, Rb)
    vee = np.stack([M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]], -1)
    return np.arcsin(np.minimum(1.0, 0.5 * np.linalg.norm(vee, axis=-1)))


def _model(config: SceneConfig, h, thrust, torque, D1, D2):
    x0 = np.concatenate([config.init_pos, config.init_vel, config.init_euler, config.init_omega], axis=1)
    return ref.simulate(x0, h, thrust, torque, D1, D2, mass=config.mass, inertia=config.inertia, g=config.gravity)


def _gaps(integrator: str, h: float):
    init, thrust, torque, D1, D2 = _inputs(h)
    config = SceneConfig(n_agents=N, integrator=integrator, timestep=h, **init)
    pos, R, euler, omega = _replay(config, thrust, torque, D1, D2)
    X = _model(config, h, thrust, torque, D1, D2)
    dp = np.abs(pos - X[..., 0:3]).max(axis=(0, 2))  # per agent
    datt = _rotation_gap(R, ref.rotation_matrix(X[..., 6:9])).max(axis=0)
    # Euler angles as numbers too (wrapped difference: the read-out is in (-pi, pi]).
    deul = np.abs(np.angle(np.exp(1j * (euler - X[..., 6:9])))).max(axis=(0, 2))
    dw = np.abs(omega - X[..., 9:12]).max(axis=(0, 2))
    return dp, datt, deul, dw


def test_rk4_matches_reference_model_for_every_agent():
    dp, datt, deul, dw = _gaps("RK4", 1e-3)
    # Required: <= 1e-6 m and <= 1e-6 rad over 1 s (a correct setup reaches ~1e-9 or better).
    assert (dp <= 1e-6).all(), dp
    assert (datt <= 1e-6).all(), datt
    assert (deul <= 1e-6).all(), deul
    assert (dw <= 1e-5).all(), dw


@pytest.mark.parametrize("integrator", ["Euler", "implicitfast"])
def test_first_order_integrators_differ_from_model_by_order_h(integrator):
    dp1, datt1, _, _ = _gaps(integrator, 1e-3)
    dp2, datt2, _, _ = _gaps(integrator, 5e-4)
    # A switched integrator must be caught: its gap is orders of magnitude above the RK4 tolerance ...
    assert dp1.max() > 1e-4 and datt1.max() > 1e-4
    # ... and it is first order: halving h halves it.
    assert 1.7 < dp1.max() / dp2.max() < 2.3
    assert 1.7 < datt1.max() / datt2.max() < 2.3


def _paths(integrator: str, h: float):
    init, thrust, torque, D1, D2 = _inputs(h)
    out = []
    for actuation in ("actuators", "wrench"):
        config = SceneConfig(n_agents=N, integrator=integrator, timestep=h, actuation=actuation, **init)
        out.append(_replay(config, thrust, torque, D1, D2))
    (pa, Ra, _, wa), (pw, Rw, _, ww) = out
    return np.abs(pa - pw).max(), _rotation_gap(Ra, Rw).max(), np.abs(wa - ww).max()


@pytest.mark.parametrize("integrator", ["RK4", "Euler", "implicitfast"])
def test_wrench_path_equals_actuator_path(integrator):
    """The scalable path (no actuators; the stage-force callback writes qfrc_applied
    at every integrator stage) and the MJCF site motors give the same trajectory to 1e-9 m over 1 s,
    random held commands plus the paper's disturbances, four agents."""
    dp, datt, dw = _paths(integrator, 1e-3)
    assert dp <= 1e-9 and datt <= 1e-9 and dw <= 1e-9, (dp, datt, dw)


def _eq1_as_arrays(x, F, tau, f_w, t_w, m, J, g):
    """Eq. (1) z-up as numpy array expressions over all agents (the module's form before it was
    compiled agent by agent), with ``np.cross`` and ``einsum``."""
    R, H = ref.rotation_matrix(x[:, 6:9]), ref.euler_rate_matrix(x[:, 6:9])
    w = x[:, 9:12]
    accel = R[:, :, 2] * (F / m)[:, None] - np.array([0.0, 0.0, g]) + f_w / m[:, None]
    tau_body = tau + np.einsum("nji,nj->ni", R, t_w)
    return np.concatenate([x[:, 3:6], accel, np.einsum("nij,nj->ni", H, w),
                           (tau_body - np.cross(w, J * w)) / J], axis=1)


def test_the_compiled_model_is_eq_1_agent_by_agent():
    """The model's per-agent arithmetic is eq. (1) written as array expressions, to rounding, for
    every input at once (each term of v', Sigma' and Omega' is exercised), and its gyroscopic term
    is ``np.cross``'s bit for bit."""
    rng = np.random.default_rng(3)
    for n in (1, 4, 64):
        x = rng.normal(size=(n, 12))
        x[:, 7] = rng.uniform(-1.4, 1.4, n)  # theta away from the Euler singularity
        F, tau = rng.uniform(0.0, 40.0, n), rng.normal(size=(n, 3))
        f_w, t_w = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
        m, J = rng.uniform(0.02, 2.0, n), rng.uniform(1e-5, 0.05, (n, 3))
        got = ref.dynamics(x, F, tau, f_w, t_w, mass=m, inertia=J, g=9.81)
        np.testing.assert_allclose(got, _eq1_as_arrays(x, F, tau, f_w, t_w, m, J, 9.81), rtol=1e-12, atol=1e-12)
    x = rng.normal(size=(N, 12))
    J = np.array([0.0211, 0.0219, 0.0366])
    xdot = ref.dynamics(x, np.full(N, 13.7), np.zeros((N, 3)), mass=1.4, inertia=J)
    np.testing.assert_array_equal(xdot[:, 9:12], -np.cross(x[:, 9:12], J * x[:, 9:12]) / J)
