"""[sensors]: ideal sensors change no bit; mocap noise, latency and rate and the gyro's noise density
and bias walk are what the scenario says (10,000 samples, 5 %); streams are per agent and seeded."""

from __future__ import annotations

import numpy as np
import pytest

import quavmj

STATE = ("pos", "vel", "quat", "euler", "omega", "thrust", "torque", "trigger_p", "trigger_att")


def _run(duration: float, **overrides):
    return quavmj.run("paper", overrides={"duration": duration, "sensors.enabled": True, "output.log_every": 1, **overrides})


@pytest.fixture(scope="module")
def base():
    return quavmj.run("paper", overrides={"duration": 1.0, "output.log_every": 1})


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_ideal_sensors_are_the_exact_state_bit_for_bit(base):
    r = _run(1.0)
    differ = [k for k in base.series if not np.array_equal(base.series[k], r.series[k])]
    assert differ == []
    for name in ("pos", "vel", "euler", "omega"):
        assert np.array_equal(r.series[f"meas_{name}"], r.series[name])


def _rotation_vector_error(q_true, q_meas):
    """Body-frame rotation vector of q_true⁻¹ ⊗ q_meas, small-angle (2 × vector part)."""
    w1, v1 = q_true[..., 0], -q_true[..., 1:]
    w2, v2 = q_meas[..., 0], q_meas[..., 1:]
    vec = w1[..., None] * v2 + w2[..., None] * v1 + np.cross(v1, v2)
    w = w1 * w2 - np.sum(v1 * v2, axis=-1)
    return 2.0 * vec * np.sign(w)[..., None]


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_mocap_noise_standard_deviation_within_5_percent_over_10000_samples():
    sp, sv, sa = 0.002, 0.01, 0.004
    r = _run(10.0, **{"sensors.mocap.sigma_pos": sp, "sensors.mocap.sigma_vel": sv, "sensors.mocap.sigma_att": sa})
    s = r.series
    assert r.ok and s["meas_pos"].shape[0] == 10_000
    for meas, true, sigma in (("meas_pos", "pos", sp), ("meas_vel", "vel", sv)):
        err = s[meas] - s[true]
        std = err.std(axis=0)  # (N,3): 10,000 samples per agent and axis
        assert np.all(np.abs(std / sigma - 1) < 0.05), (meas, std / sigma)
        assert np.all(np.abs(err.mean(axis=0)) < 4 * sigma / np.sqrt(10_000))
    # the attitude: a proper rotation, turned from the true one by σ_att per body axis
    measured_R = _R_from_euler(s["meas_euler"])
    assert np.all(np.abs(np.linalg.det(measured_R) - 1) < 1e-9)
    # rotation vector between true and measured attitude: per axis σ_att
    q_meas = _quat_from_euler(s["meas_euler"])
    rv = _rotation_vector_error(s["quat"], q_meas)
    std = rv.std(axis=0)
    assert np.all(np.abs(std / sa - 1) < 0.05), std / sa


def _R_from_euler(e):
    phi, th, psi = e[..., 0], e[..., 1], e[..., 2]
    c, s = np.cos, np.sin
    R = np.empty(e.shape[:-1] + (3, 3))
    R[..., 0, 0] = c(psi) * c(th)
    R[..., 0, 1] = c(psi) * s(th) * s(phi) - s(psi) * c(phi)
    R[..., 0, 2] = c(psi) * s(th) * c(phi) + s(psi) * s(phi)
    R[..., 1, 0] = s(psi) * c(th)
    R[..., 1, 1] = s(psi) * s(th) * s(phi) + c(psi) * c(phi)
    R[..., 1, 2] = s(psi) * s(th) * c(phi) - c(psi) * s(phi)
    R[..., 2, 0] = -s(th)
    R[..., 2, 1] = c(th) * s(phi)
    R[..., 2, 2] = c(th) * c(phi)
    return R


def _quat_from_euler(e):
    """ZYX (φ, θ, ψ) -> (w, x, y, z)."""
    hp, ht, hs = e[..., 0] / 2, e[..., 1] / 2, e[..., 2] / 2
    cp, sp, ct, st, cs, ss = np.cos(hp), np.sin(hp), np.cos(ht), np.sin(ht), np.cos(hs), np.sin(hs)
    return np.stack([cs * ct * cp + ss * st * sp, cs * ct * sp - ss * st * cp,
                     cs * st * cp + ss * ct * sp, ss * ct * cp - cs * st * sp], axis=-1)


@pytest.mark.slow  # > 7 s here on a cold cache (a pipeline variant of its own to compile)
def test_mocap_latency_is_exact_and_the_rate_holds_samples():
    d, every = 7, 4  # 7 ms latency, 250 Hz
    r = _run(0.5, **{"sensors.mocap.latency": d * 1e-3, "sensors.mocap.rate": 250.0})
    s = r.series
    k = np.arange(s["t"].shape[0])
    source = np.where(k >= d, ((k - d) // every) * every, 0)  # the sample the controller holds at step k
    for name in ("pos", "vel", "euler"):
        assert np.array_equal(s[f"meas_{name}"], s[name][source]), name
    assert not np.array_equal(s["meas_pos"], s["pos"])  # it is a delayed state, not the state
    assert np.array_equal(s["meas_omega"], s["omega"])  # the gyro has no latency


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_gyro_noise_density_and_bias_walk_match_their_parameters():
    nd, bw, rate = 0.002, 0.0005, 500.0
    r = _run(20.0, **{"sensors.imu.noise_density": nd, "sensors.imu.rate": rate})
    s = r.series
    err = (s["meas_omega"] - s["omega"])[::2]  # one row per gyro sample: 10,000 samples
    assert err.shape[0] == 10_000
    sigma = nd * np.sqrt(rate)
    assert np.all(np.abs(err.std(axis=0) / sigma - 1) < 0.05)
    # held between samples: the row after a sample has the same measurement
    assert np.array_equal(s["meas_omega"][1::2], s["meas_omega"][0::2])
    r = _run(20.0, **{"sensors.imu.bias_walk": bw, "sensors.imu.rate": rate})
    bias = (r.series["meas_omega"] - r.series["omega"])[::2]  # no white noise: the bias itself
    steps = np.diff(bias, axis=0)
    assert np.all(np.abs(steps.std(axis=0) / (bw / np.sqrt(rate)) - 1) < 0.05)


@pytest.mark.slow  # > 7 s here on a cold cache (a pipeline variant of its own to compile)
def test_streams_are_per_agent_and_follow_the_seed():
    ov = {"sensors.mocap.sigma_pos": 0.001}
    a, b, c = _run(0.2, **ov), _run(0.2, **ov), _run(0.2, seed=1, **ov)
    na, nb, nc = (x.series["meas_pos"] - x.series["pos"] for x in (a, b, c))
    assert np.array_equal(na, nb)
    assert not np.array_equal(na, nc)
    corr = np.corrcoef(na[:, 0, 0], na[:, 1, 0])[0, 1]  # agents 0 and 1 draw independently
    assert abs(corr) < 4 / np.sqrt(na.shape[0])
