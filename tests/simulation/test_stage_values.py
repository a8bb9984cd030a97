"""The stages' kernels on a prepared run, without flying it (issue 39): quick value checks of what
the slow-marked run-level tests of tests/physics/test_sensing.py and tests/network/test_network.py see.

``prepared.prepare`` builds a run's scene, controller and stage states (no loop compiled); each test
then steps one stage's kernel by hand on states it chooses (a ramp, a known rate) and compares
with what the scenario says: the gyro's noise from its density and rate, a delayed neighbour
packet with the sender's state of d steps ago, the rotor lag's constants from ``airframe.tau_m``,
and the scenario seed reaching every random stream (Dryden wind, sensors, links) and nothing else.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from quavmj.config.scenario import load_scenario, scenario_table
from quavmj.physics.sensors import gyro_sample, mocap_sample
from quavmj.simulation.compose import build_disturbance, build_graph
from quavmj.simulation.prepared import prepare
from quavmj.simulation.stages import neighbour as neighbour_stage
from quavmj.simulation.stages import rotor as rotor_stage
from quavmj.simulation.stages import sensing as sensing_stage

H = 1e-3


def _state(run, cls):
    found = [s for s in run.states if isinstance(s, cls)]
    assert len(found) == 1, f"{cls.__name__}: {len(found)} in the prepared run's states"
    return found[0]


def _prepared(**overrides):
    return prepare(load_scenario("paper", {"duration": 0.05, **overrides}), None, None)


# --------------------------------------------------------------------------------------------
# Sensors: the discrete noise of a stated density and rate


@pytest.mark.parametrize("rate", [1000.0, 250.0])
def test_gyro_noise_per_sample_is_the_density_times_root_rate(rate):
    nd, bw = 0.003, 0.0004
    run = _prepared(**{"sensors.enabled": True, "sensors.imu.noise_density": nd, "sensors.imu.bias_walk": bw,
                       "sensors.imu.rate": rate})
    st = _state(run, sensing_stage.SensorState)
    assert st.sigma[3] == pytest.approx(nd * math.sqrt(rate), rel=1e-12), (
        f"white-noise sigma per sample {st.sigma[3]}, density {nd} x sqrt({rate} Hz) = {nd * math.sqrt(rate)}")
    assert st.sigma[4] == pytest.approx(bw / math.sqrt(rate), rel=1e-12), (
        f"bias step sigma {st.sigma[4]}, walk {bw} / sqrt({rate} Hz) = {bw / math.sqrt(rate)}")
    assert st.timing[2] == round(1000.0 / rate)
    # and the kernel draws that sigma: 4 agents x 3 axes x 3000 samples
    n, samples = 4, 3000
    omega, bias, out = np.full((n, 3), 0.2), np.zeros((n, 3)), np.zeros((n, 3))
    keys, counters = st.keys[n:].copy(), np.zeros(n, np.int64)
    err = np.empty((samples, n, 3))
    for s in range(samples):
        gyro_sample(omega, bias, st.sigma[3], 0.0, keys, counters, out)
        err[s] = out - omega
    std = err.reshape(-1, 3 * n).std(axis=0)
    sigma = nd * math.sqrt(rate)
    assert np.all(np.abs(std / sigma - 1) < 0.08), f"sample std / (density sqrt(rate)) = {(std / sigma).round(3)}"


def test_mocap_noise_has_the_stated_sigma_per_axis():
    run = _prepared(**{"sensors.enabled": True, "sensors.mocap.sigma_pos": 0.002, "sensors.mocap.sigma_vel": 0.01})
    st = _state(run, sensing_stage.SensorState)
    w, n = run.w, 4
    assert st.sigma[:3].tolist() == [0.002, 0.01, 0.0]
    keys, counters = st.keys[:n].copy(), np.zeros(n, np.int64)
    outs = [np.zeros_like(a) for a in (w.pos, w.vel, w.quat, w.R, w.euler)]
    samples = 2000
    ep, ev = np.empty((samples, n, 3)), np.empty((samples, n, 3))
    for s in range(samples):
        mocap_sample(w.pos, w.vel, w.quat, w.R, w.euler, st.sigma[0], st.sigma[1], st.sigma[2], keys, counters, *outs,
                     st.qbuf, st.vbuf, st.qadr, st.vadr, st.scratch)
        ep[s], ev[s] = outs[0] - w.pos, outs[1] - w.vel
        assert np.array_equal(outs[2], w.quat)  # sigma_att = 0: the attitude is the exact copy
    for name, e, sigma in (("pos", ep, 0.002), ("vel", ev, 0.01)):
        ratio = e.reshape(samples, -1).std(axis=0) / sigma
        assert np.all(np.abs(ratio - 1) < 0.1), f"{name}: sample std / sigma = {ratio.round(3)}"


# --------------------------------------------------------------------------------------------
# Network: a delayed packet carries the sender's state of when it was sent


def _ramp(k: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Each agent's broadcast state at step k: agent j at (10 j + 0.001 k, -j, 0.5 k), vel (k, j, 1)."""
    j = np.arange(n, dtype=float)[:, None]
    pos = np.hstack([10 * j + 0.001 * k, -j, np.full_like(j, 0.5 * k)])
    vel = np.hstack([np.full_like(j, float(k)), j, np.ones_like(j)])
    return pos, vel


@pytest.mark.parametrize("latency_steps, every", [(3, 1), (5, 4)])
def test_a_delayed_neighbour_packet_is_the_senders_state_when_it_was_sent(latency_steps, every):
    run = _prepared(**{"network.enabled": True, "network.neighbours.latency": latency_steps * H,
                       "network.neighbour_rate": 1000.0 / every})
    st = _state(run, neighbour_stage.NeighbourState)
    n, e = 4, len(st.indices)
    true_pos = run.w.pos.copy()
    for k in range(30):
        pos, vel = _ramp(k, n)
        neighbour_stage._neighbours_kernel(k, H, run.w.log_every, true_pos, pos, vel, st)  # its log rows
        if k < latency_steps:
            continue
        sent = ((k - latency_steps) // every) * every  # the newest broadcast that has arrived
        want_pos, want_vel = _ramp(sent, n)
        for edge in range(e):
            j = int(st.indices[edge])
            assert np.array_equal(st.nb_pos[edge], want_pos[j]) and np.array_equal(st.nb_vel[edge], want_vel[j]), (
                f"step {k}, edge {edge} (from {j}): holds pos {st.nb_pos[edge].tolist()}, the sender's state at "
                f"step {sent} is {want_pos[j].tolist()}")
            assert st.nb_age[edge] == pytest.approx((k - sent) * H, abs=1e-15), f"step {k}: age {st.nb_age[edge]}"


# --------------------------------------------------------------------------------------------
# Rotors: airframe.tau_m sets both time constants


@pytest.mark.parametrize("tau", [0.0, 0.04])
def test_tau_m_sets_the_spin_up_and_the_spin_down_constant(tau):
    sc = load_scenario("paper", {"airframe.model": "rotors", "airframe.tau_m": tau, "duration": 0.05})
    rot = sc.airframe.rotors()
    assert (rot.tau_up, rot.tau_down) == (tau, tau), f"tau_m = {tau}: tau_up {rot.tau_up}, tau_down {rot.tau_down}"
    run = prepare(sc, None, None)
    coef = _state(run, rotor_stage.RotorState).coef
    decay = math.exp(-H / tau) if tau > 0 else 0.0
    assert np.allclose(coef[:, 0], decay, rtol=1e-14) and np.allclose(coef[:, 2], decay, rtol=1e-14), (
        f"lag decay per step up {coef[0, 0]}, down {coef[0, 2]}; exp(-h/tau_m) = {decay}")


def test_an_asymmetric_preset_keeps_its_two_constants_in_the_stage(tmp_path):
    from importlib.resources import files

    text = (files("quavmj.assets") / "airframes" / "paper.toml").read_text().replace("tau_down = 0.02 ", "tau_down = 0.05 ")
    assert "tau_down = 0.05" in text
    (tmp_path / "slow_down.toml").write_text(text)
    sc = load_scenario("paper", {"airframe.model": "rotors", "airframe.preset": str(tmp_path / "slow_down.toml"),
                                 "duration": 0.05})
    rot = sc.airframe.rotors()
    assert (rot.tau_up, rot.tau_down) == (0.02, 0.05)
    coef = _state(prepare(sc, None, None), rotor_stage.RotorState).coef
    assert coef[0, 0] == pytest.approx(math.exp(-H / 0.02)) and coef[0, 2] == pytest.approx(math.exp(-H / 0.05)), (
        f"decay up {coef[0, 0]} (exp(-h/0.02) = {math.exp(-H / 0.02)}), down {coef[0, 2]} "
        f"(exp(-h/0.05) = {math.exp(-H / 0.05)})")


# --------------------------------------------------------------------------------------------
# The scenario seed: every random stream follows it, nothing else does

GUSTY = {"disturbance": [{"kind": "dryden"}], "airframe.drag_lin": [0.3, 0.3, 0.3],
         "airframe.drag_quad": [0.0, 0.0, 0.0]}
NOISY = {"sensors.enabled": True, "sensors.mocap.sigma_pos": 0.001, "network.enabled": True,
         "network.command_link": "radio", "network.neighbours.loss.kind": "bernoulli", "network.neighbours.loss.p": 0.1}


def test_the_scenario_seed_reaches_the_dryden_wind():
    t = np.linspace(0.0, 2.0, 37)
    a = build_disturbance(load_scenario("paper", {**GUSTY, "seed": 0})).wind_velocity(t)
    b = build_disturbance(load_scenario("paper", {**GUSTY, "seed": 0})).wind_velocity(t)
    c = build_disturbance(load_scenario("paper", {**GUSTY, "seed": 5})).wind_velocity(t)
    assert np.array_equal(a, b)
    assert np.abs(a - c).max() > 0.05, f"seeds 0 and 5 give gusts within {np.abs(a - c).max()} m/s"


def _streams(seed: int) -> dict[str, np.ndarray]:
    run = prepare(load_scenario("paper", {"duration": 0.05, "seed": seed, **GUSTY, **NOISY}), None, None)
    sens = _state(run, sensing_stage.SensorState)
    nb = _state(run, neighbour_stage.NeighbourState)
    out = {"wind": run.disturbance.wind_velocity(np.linspace(0, 1, 11)), "sensor keys": sens.keys,
           "neighbour link keys": nb.links.keys}
    cmd = [s for s in run.states if hasattr(s, "links") and s is not nb]
    assert len(cmd) == 1, "the command link's state"
    out["command link keys"] = cmd[0].links.keys
    return out


def test_changing_the_seed_changes_every_random_stream_and_nothing_else():
    a, b = _streams(0), _streams(1)
    same = [name for name in a if np.array_equal(a[name], b[name])]
    assert not same, f"the seed does not reach: {same}"
    assert all(np.array_equal(x, y) for x, y in zip(_streams(0).values(), a.values())), "same seed, other streams"
    # nothing else: the scenario differs only in its seed; the graph and a non-random disturbance are the same
    ta = scenario_table(load_scenario("paper", {"seed": 0}))
    tb = scenario_table(load_scenario("paper", {"seed": 1}))
    assert {k for k in ta if ta[k] != tb[k]} == {"seed"}
    t = np.linspace(0, 3, 31)
    for x, y in zip(build_disturbance(load_scenario("paper", {"seed": 0})).time_series(t),
                    build_disturbance(load_scenario("paper", {"seed": 1})).time_series(t)):
        assert np.array_equal(x, y), "the paper's sinusoids follow the seed"
    assert build_graph(load_scenario("paper", {"seed": 0})).arrays()[0].tolist() == \
        build_graph(load_scenario("paper", {"seed": 1})).arrays()[0].tolist()


# --------------------------------------------------------------------------------------------
# The aerodynamics stage: the kernels' forces assembled into D1 (world, per mass) and D2 (body, per inertia)


def _rot(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def test_the_aerodynamics_stage_adds_each_effect_in_its_frame():
    from quavmj.physics.aerodynamics import downwash, ground_effect
    from quavmj.simulation.stages import aero as aero_stage

    run = _prepared(**{"airframe.model": "rotors", "aerodynamics.rotor_drag": True,
                       "aerodynamics.ground_effect": True, "aerodynamics.downwash": True})
    st = _state(run, aero_stage.AeroState)
    rot = run.sc.airframe.rotors()
    P, (k_f, k_d, k_z, radius) = st.positions, st.coef
    rng = np.random.default_rng(12)
    n = 4
    R = np.stack([_rot(rng.normal(size=3), rng.uniform(0.05, 0.4)) for _ in range(n)])
    pos = np.array([[0.0, 0.0, 0.15], [0.1, 0.05, 0.9], [3.0, 0.0, 0.3], [-2.0, 1.0, 1.5]])  # 1 above 0, near ground
    vel, omega = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    f = rng.uniform(1.0, 0.9 * rot.f_max, size=(n, 4))
    wind = np.zeros((1, n, 3))
    wind[0] = rng.normal(size=(n, 3))
    m, J = run.w.mass.copy(), run.w.inertia.copy()
    D1, D2 = np.zeros((n, 3)), np.zeros((n, 3))
    aero_stage._aerodynamics_kernel(5, f, wind, np.array([5]), R, m, J, pos, vel, omega, D1, D2, st)
    want1, want2 = np.zeros((n, 3)), np.zeros((n, 3))
    for i in range(n):
        v_hub = R[i].T @ (vel[i] - wind[0, i]) + np.cross(omega[i], P)
        F = -np.sqrt(f[i] / k_f)[:, None] * np.array([k_d, k_d, k_z]) * v_hub  # (4,3) body
        z = pos[i, 2] + (R[i] @ P.T)[2] - st.ground_z  # each rotor's height
        extra = np.array([ground_effect(z[r], f[i, r], radius) for r in range(4)])
        F[:, 2] += extra
        want1[i] = R[i] @ F.sum(axis=0) / m[i]
        want2[i] = np.cross(P, F).sum(axis=0) / J[i]
        for q in range(n):
            dz = pos[q, 2] - pos[i, 2]
            if q != i and dz > 0:
                want1[i, 2] -= downwash(dz, np.hypot(*(pos[q, :2] - pos[i, :2])), f[q].sum(), radius, radius) / m[i]
    assert np.allclose(D1, want1, rtol=1e-10, atol=1e-12), f"D1 {D1.round(5).tolist()}, expected {want1.round(5).tolist()}"
    assert np.allclose(D2, want2, rtol=1e-10, atol=1e-12), f"D2 {D2.round(5).tolist()}, expected {want2.round(5).tolist()}"
    # the case exercises every term: agent 0 is in agent 1's wake, near the ground, drag on all
    assert downwash(0.75, np.hypot(0.1, 0.05), f[1].sum(), radius, radius) > 0.01
    assert ground_effect(0.15, f[0, 0], radius) > 1e-4 * f[0, 0]


# --------------------------------------------------------------------------------------------
# The command link: the actuator holds the command of the last packet that arrived


@pytest.mark.parametrize("latency_steps", [0, 4])
def test_the_actuator_holds_the_last_delivered_command_of_each_loop(latency_steps):
    from quavmj.simulation.stages import command as command_stage

    run = _prepared(**{"network.enabled": True, "network.command_link": "radio",
                       "network.commands.latency": latency_steps * H})
    st = _state(run, command_stage.CommandState)
    w, n = run.w, 4
    assert run.controller.loop_outputs == {"p": ("thrust",), "att": ("torque",)}
    assert st.carries.tolist() == [[True, False], [False, True]]  # loop p carries the thrust, att the torque
    hover = w.mass * run.sc.physics.gravity
    assert np.allclose(w.rx_thrust, hover) and not w.rx_torque.any(), "before the first packet: hover, no torque"
    rx_thrust, rx_torque = w.rx_thrust.copy(), w.rx_torque.copy()
    sent_p = {i: [] for i in range(n)}
    for k in range(40):
        thrust = 10.0 + 0.1 * k + np.arange(n)  # a ramp: each step's command differs
        torque = np.outer(np.arange(1, n + 1), [k, -k, 2 * k]) * 1e-3
        transmitted = np.zeros((n, 2))
        transmitted[:, 1] = 1.0  # att every step
        for i in range(n):
            if (k + i) % 3 == 0:  # p every third step, staggered by agent
                transmitted[i, 0] = 1.0
                sent_p[i].append(k)
        command_stage._command_link_kernel(k, 1, w.log_every, thrust, torque, transmitted, rx_thrust, rx_torque, st)
        for i in range(n):
            arrived = [s for s in sent_p[i] if s + latency_steps <= k]
            want_thrust = hover[i] if not arrived else 10.0 + 0.1 * arrived[-1] + i
            assert rx_thrust[i] == pytest.approx(want_thrust, abs=1e-12), (
                f"step {k}, agent {i}: actuator thrust {rx_thrust[i]}, the command sent at step "
                f"{arrived[-1] if arrived else None} is {want_thrust}")
            s = k - latency_steps
            want_torque = np.zeros(3) if s < 0 else (i + 1) * np.array([s, -s, 2 * s]) * 1e-3
            assert np.allclose(rx_torque[i], want_torque, rtol=0, atol=1e-15), (
                f"step {k}, agent {i}: torque {rx_torque[i].tolist()}, sent at step {s}: {want_torque.tolist()}")
