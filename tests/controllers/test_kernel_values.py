"""More behaviours against independent expectations (issue 39: a fresh set of planted bugs caught).

scipy's ``Rotation`` for the state read-out and the mocap's attitude noise; finite differences for
the leader's analytic derivatives; hand graphs for the connectivity check; a ramp through the mocap's
latency ring and rate hold; the gyro's bias walk; the action map's affine form. Quick: kernels only.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from quavmj.config.scenario import load_scenario
from quavmj.network.connectivity import leader_reaches_all
from quavmj.physics.leader import evaluate_all
from quavmj.physics.sensors import gyro_sample, turn_quaternion
from quavmj.physics.state import read_state_kernel
from quavmj.simulation.prepared import prepare
from quavmj.simulation.stages import sensing as sensing_stage

H = 1e-3


# --------------------------------------------------------------------------------------------
# The state read-out and the attitude noise, against scipy


def _wxyz(r: Rotation) -> np.ndarray:
    x, y, z, w = r.as_quat()
    return np.array([w, x, y, z])


def test_the_state_read_out_is_scipys_rotation_and_zyx_angles():
    rng = np.random.default_rng(4)
    rots = Rotation.from_euler("ZYX", np.c_[rng.uniform(-3, 3, 5), rng.uniform(-1.4, 1.4, 5), rng.uniform(-3, 3, 5)])
    n = len(rots)
    qpos, qvel = np.zeros(7 * n + 3), rng.normal(size=6 * n + 2)  # + padding: the addresses are honoured
    qadr, vadr = 3 + 7 * np.arange(n), 2 + 6 * np.arange(n)
    for i in range(n):
        qpos[qadr[i]:qadr[i] + 3] = [i, -2.0 * i, 0.5]
        qpos[qadr[i] + 3:qadr[i] + 7] = 2.0 * _wxyz(rots[i])  # not normalised: the read-out normalises
    out = [np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 4)), np.zeros((n, 3, 3)), np.zeros((n, 3)), np.zeros((n, 3))]
    pos, vel, quat, R, euler, omega = out
    read_state_kernel(qpos, qvel, qadr, vadr, pos, vel, quat, R, euler, omega)
    for i in range(n):
        assert np.allclose(R[i], rots[i].as_matrix(), atol=1e-12), f"agent {i}: R {R[i].round(4).tolist()}"
        zyx = rots[i].as_euler("ZYX")  # (yaw, pitch, roll)
        assert np.allclose(euler[i], zyx[::-1], atol=1e-12), f"agent {i}: (phi, theta, psi) {euler[i]}, scipy {zyx[::-1]}"
        assert np.allclose(quat[i], _wxyz(rots[i]), atol=1e-12)
        assert pos[i].tolist() == [i, -2.0 * i, 0.5]
        assert np.array_equal(vel[i], qvel[vadr[i]:vadr[i] + 3]) and np.array_equal(omega[i], qvel[vadr[i] + 3:vadr[i] + 6])


@settings(max_examples=30, deadline=None)
@given(q=st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda v: sum(x * x for x in v) > 0.1),
       r=st.tuples(*[st.floats(-0.5, 0.5)] * 3))
def test_turning_a_quaternion_by_a_body_rotation_vector_is_scipys_composition(q, r):
    q = np.asarray(q) / np.linalg.norm(q)
    got = np.array(turn_quaternion(*q, *r))
    want = _wxyz(Rotation.from_quat([q[1], q[2], q[3], q[0]]) * Rotation.from_rotvec(r))  # body frame: on the right
    assert np.allclose(got, want, atol=1e-12) or np.allclose(got, -want, atol=1e-12), f"{got} vs {want}"


# --------------------------------------------------------------------------------------------
# The leader's analytic derivatives against finite differences

LEADERS = {
    "paper": {},
    "hover": {"leader": {"kind": "hover", "position": [1.0, -2.0, 3.0]}},
    "line": {"leader": {"kind": "line", "start": [0.0, 0.0, 1.0], "velocity": [0.3, -0.2, 0.1]}},
    "circle": {"leader": {"kind": "circle", "radius": 2.0, "omega": 0.7, "center": [0.5, 0.0, 1.5], "climb": 0.1}},
    "parametric": {"leader": {"kind": "parametric", "const": [1.0, 0.0, 2.0], "rate": [0.1, 0.0, -0.05],
                              "terms": [{"amp": [0.5, 0.2, 0.0], "freq": 1.3, "phase": [0.0, 1.0, 0.0]},
                                        {"amp": [0.0, 0.3, 0.4], "freq": 0.4, "phase": [0.2, 0.0, 2.0]}]}},
}


@pytest.mark.parametrize("name", LEADERS)
def test_the_leaders_velocity_and_acceleration_are_its_positions_derivatives(name):
    sc = load_scenario({"duration": 5.0, **LEADERS[name]})
    dt = 1e-4
    t = np.arange(0.0, 5.0, 0.37)
    p_minus, _, _ = evaluate_all(sc.leader, t - dt)
    _, v, a = evaluate_all(sc.leader, t)
    p_plus, v_plus, _ = evaluate_all(sc.leader, t + dt)
    _, v_minus, _ = evaluate_all(sc.leader, t - dt)
    fd_v = (p_plus - p_minus) / (2 * dt)
    fd_a = (v_plus - v_minus) / (2 * dt)
    assert np.allclose(v, fd_v, rtol=1e-5, atol=1e-6), f"{name}: v {v[1].tolist()}, dp/dt {fd_v[1].tolist()}"
    assert np.allclose(a, fd_a, rtol=1e-5, atol=1e-6), f"{name}: a {a[1].tolist()}, dv/dt {fd_a[1].tolist()}"


def test_the_paper_leader_starts_where_the_scenario_reference_says():
    p, _, _ = evaluate_all(load_scenario("paper").leader, np.array([0.0]))
    assert np.allclose(p[0], [0.0, 0.5, 0.0], atol=1e-15), f"y0(0) = {p[0].tolist()}"


# --------------------------------------------------------------------------------------------
# Connectivity (Assumption 3) on hand graphs


def _reaches(n, edges, pin, live=None):
    """edges: (receiver, sender) pairs."""
    edges = sorted(edges)
    indptr = np.zeros(n + 1, np.int64)
    for i, _ in edges:
        indptr[i + 1] += 1
    indptr = np.cumsum(indptr)
    indices = np.array([j for _, j in edges], np.int64)
    live = np.ones(len(edges)) if live is None else np.asarray(live, float)
    return leader_reaches_all(indptr, indices, live, np.asarray(pin, float), np.zeros(n, np.bool_))


def test_the_leader_reaches_every_agent_only_over_live_edges_from_a_pinned_one():
    paper = [(1, 0), (2, 0), (3, 1), (3, 2)]
    assert _reaches(4, paper, [1, 0, 0, 0])
    assert not _reaches(4, paper, [0, 0, 0, 0]), "nobody pinned"
    assert _reaches(4, paper, [1, 0, 0, 0], live=[1, 1, 0, 1]), "3 still hears 2"
    assert not _reaches(4, paper, [1, 0, 0, 0], live=[0, 1, 1, 1]), "1 hears nobody"
    assert not _reaches(3, [(1, 0), (0, 1)], [0, 0, 1]), "a cycle not reached from the pinned agent 2"
    chain = [(i, i - 1) for i in range(1, 6)]
    assert _reaches(6, list(reversed(chain)), [1, 0, 0, 0, 0, 0]), "depth 5, edges in any order"
    assert not _reaches(6, chain, [0, 0, 0, 0, 0, 1]), "direction matters: 5 pinned does not reach 0"


# --------------------------------------------------------------------------------------------
# Mocap latency and rate; the gyro's bias walk


def test_the_mocap_sample_is_the_state_of_d_steps_ago_held_at_its_rate():
    d, every = 7, 4  # 7 ms, 250 Hz
    run = prepare(load_scenario("paper", {"duration": 0.05, "sensors.enabled": True, "sensors.mocap.latency": d * H,
                                          "sensors.mocap.rate": 250.0}), None, None)
    st_ = next(s for s in run.states if isinstance(s, sensing_stage.SensorState))
    w = run.w
    pos0 = w.pos.copy()
    obs = [np.zeros_like(a) for a in (w.obs_pos, w.obs_vel, w.obs_quat, w.obs_R, w.obs_euler, w.obs_omega)]
    for a, b in zip(obs, (w.pos, w.vel, w.quat, w.R, w.euler, w.omega)):
        a[...] = b
    for k in range(40):
        pos = pos0 + 0.01 * k  # a ramp: each step's state differs
        vel = w.vel + k
        sensing_stage._sensors_kernel(k, w.log_every, pos, vel, w.quat, w.R, w.euler, w.omega, *obs, st_)
        source = ((k - d) // every) * every if k >= d else None
        want = pos0 if source is None else pos0 + 0.01 * source
        assert np.array_equal(obs[0], want), f"step {k}: mocap pos {obs[0][0].tolist()}, state of step {source}: {want[0].tolist()}"
        if source is not None:
            assert np.array_equal(obs[1], w.vel + source), f"step {k}: velocity of step {source}"


def test_the_gyro_bias_walks_by_its_stated_step_and_starts_at_bias_init():
    walk, init, n, samples = 0.01, 0.2, 3, 4000
    omega, bias, out = np.zeros((n, 3)), np.full((n, 3), init), np.zeros((n, 3))
    keys = np.arange(1, n + 1, dtype=np.uint64) * np.uint64(0x9E3779B97F4A7C15)
    counters = np.zeros(n, np.int64)
    trace = np.empty((samples, n, 3))
    for s in range(samples):
        gyro_sample(omega, bias, 0.0, walk, keys, counters, out)
        trace[s] = out
    steps = np.diff(np.concatenate([np.full((1, n, 3), init), trace]), axis=0)
    ratio = steps.reshape(samples, -1).std(axis=0) / walk
    assert np.all(np.abs(ratio - 1) < 0.06), f"bias step std / walk = {ratio.round(3)}"
    assert np.all(np.abs(steps.mean(axis=0)) < 4 * walk / math.sqrt(samples))  # a walk, not a drift
    assert np.array_equal(trace[-1], bias), "the measurement is omega + bias with no white noise"


def test_the_gyro_with_bias_init_and_no_noise_is_offset_exactly():
    run = prepare(load_scenario("paper", {"duration": 0.05, "sensors.enabled": True, "sensors.imu.bias_init": 0.03}),
                  None, None)
    st_ = next(s for s in run.states if isinstance(s, sensing_stage.SensorState))
    assert np.array_equal(st_.bias, np.full((4, 3), 0.03))


# --------------------------------------------------------------------------------------------
# The environments' action map


def test_the_action_map_is_the_affine_map_onto_the_airframes_ranges():
    pytest.importorskip("gymnasium", reason="quavmj.envs needs the rl extra: pip install -e '.[rl]'")
    from quavmj.envs.spaces import ActionMap

    thrust_max, torque_max = np.array([40.0, 48.0]), np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    m = ActionMap.for_airframe("wrench", "normalised", thrust_max, torque_max, None)
    a = np.array([[-1.0, -1.0, 0.0, 1.0], [1.0, 0.5, -0.5, 0.0]])
    want = np.array([[0.0, -1.0, 0.0, 3.0], [48.0, 2.0, -2.5, 0.0]])
    assert np.allclose(m.physical(a), want, rtol=0, atol=1e-12), f"{m.physical(a).tolist()} != {want.tolist()}"
    assert np.allclose(m.normalise(want), a, rtol=0, atol=1e-12)
    r = ActionMap.for_airframe("rotors", "normalised", thrust_max, torque_max, 8.0)
    assert np.allclose(r.physical(np.array([[-1.0, 0.0, 0.5, 1.0]] * 2)), [[0.0, 4.0, 6.0, 8.0]] * 2)
    p = ActionMap.for_airframe("wrench", "physical", thrust_max, torque_max, None)
    assert np.array_equal(p.low, [[0, -1, -2, -3], [0, -4, -5, -6]]) and np.array_equal(p.high, [[40, 1, 2, 3], [48, 4, 5, 6]])
