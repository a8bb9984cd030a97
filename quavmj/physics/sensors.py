"""Measurement models of one sample of every agent: motion capture and a gyroscope (issue 16).

* :func:`mocap_sample`: position, velocity and attitude with white noise; the attitude is turned
  by a body-frame rotation vector ``δ ~ N(0, σ_att² I)`` [rad], ``q_meas = q ⊗ exp(δ/2)``, and R
  and the ZYX Euler angles are recomputed from ``q_meas`` by the same read-out as the true state
  (``quavmj.physics.state.read_state_kernel``), so the three stay consistent;
* :func:`gyro_sample`: ``ω_meas = ω + b + σ_d n`` with ``b ← b + σ_w n'`` per sample, the
  discrete form of a gyro's noise density σ_g [rad/s/√Hz] and bias random walk σ_b
  [rad/s²/√Hz] at sample rate f: σ_d = σ_g √f, σ_w = σ_b / √f (Kalibr, "IMU Noise Model";
  IEEE Std 952-1997, Allan variance).

With every σ zero a sample is the exact copy of its source (no arithmetic on it): an ideal
sensor changes no bit of a run. Each agent draws from its own stream (``keys[i]``).
"""

from __future__ import annotations

import math

import numba

from quavmj.physics.random_streams import next_normal
from quavmj.physics.state import read_state_kernel

__all__ = ["mocap_sample", "gyro_sample", "turn_quaternion"]


@numba.njit(cache=True, inline="always")
def turn_quaternion(w, x, y, z, rx, ry, rz):
    """``q ⊗ exp(r/2)``: q turned by the body-frame rotation vector r [rad]; (w, x, y, z)."""
    a = math.sqrt(rx * rx + ry * ry + rz * rz)
    if a < 1e-300:
        return w, x, y, z
    s = math.sin(0.5 * a) / a
    cw, cx, cy, cz = math.cos(0.5 * a), rx * s, ry * s, rz * s
    return (w * cw - x * cx - y * cy - z * cz,
            w * cx + x * cw + y * cz - z * cy,
            w * cy - x * cz + y * cw + z * cx,
            w * cz + x * cy - y * cx + z * cw)


@numba.njit(cache=True)
def mocap_sample(pos, vel, quat, R, euler, sigma_pos, sigma_vel, sigma_att, keys, counters,
                 out_pos, out_vel, out_quat, out_R, out_euler, qbuf, vbuf, qadr, vadr, scratch):
    """One mocap sample of every agent from the (delayed) true state into ``out_*``.

    ``qbuf (7N,)``, ``vbuf (6N,)``, ``qadr = 7i``, ``vadr = 6i`` and ``scratch (N,3)`` are the
    preallocated free-joint arrays the attitude read-out runs on when ``sigma_att > 0``."""
    n = pos.shape[0]
    for i in range(n):
        for c in range(3):
            out_pos[i, c] = pos[i, c] + sigma_pos * next_normal(keys, counters, i) if sigma_pos > 0 else pos[i, c]
            out_vel[i, c] = vel[i, c] + sigma_vel * next_normal(keys, counters, i) if sigma_vel > 0 else vel[i, c]
    if sigma_att > 0:
        for i in range(n):
            rx = sigma_att * next_normal(keys, counters, i)
            ry = sigma_att * next_normal(keys, counters, i)
            rz = sigma_att * next_normal(keys, counters, i)
            w, x, y, z = turn_quaternion(quat[i, 0], quat[i, 1], quat[i, 2], quat[i, 3], rx, ry, rz)
            a, b = qadr[i], vadr[i]
            for c in range(3):
                qbuf[a + c] = out_pos[i, c]
                vbuf[b + c] = out_vel[i, c]
            qbuf[a + 3], qbuf[a + 4], qbuf[a + 5], qbuf[a + 6] = w, x, y, z
        read_state_kernel(qbuf, vbuf, qadr, vadr, out_pos, out_vel, out_quat, out_R, out_euler, scratch)
    else:
        out_quat[:] = quat
        out_R[:] = R
        out_euler[:] = euler


@numba.njit(cache=True)
def gyro_sample(omega, bias, noise_std, walk_std, keys, counters, out_omega):
    """One gyro sample of every agent: the bias walks first, then ``ω + b + noise``."""
    for i in range(omega.shape[0]):
        for c in range(3):
            if walk_std > 0:
                bias[i, c] += walk_std * next_normal(keys, counters, i)
            x = omega[i, c] + bias[i, c] if bias[i, c] != 0.0 else omega[i, c]
            out_omega[i, c] = x + noise_std * next_normal(keys, counters, i) if noise_std > 0 else x
