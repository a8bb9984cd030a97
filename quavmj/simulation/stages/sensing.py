"""The ``sensors`` stage: the controller is given measurements, not the state (``[sensors]``).

Every step the true position, velocity and attitude enter a ring of the last ``d + 1`` steps
(d = ``sensors.mocap.latency`` in steps); at each step ``k`` with ``k − d`` a mocap sample
instant (a multiple of ``physics rate / mocap.rate``) the sample of step ``k − d`` is taken
(``quavmj.physics.sensors.mocap_sample``) and given to the controller as ``obs_pos, obs_vel,
obs_quat, obs_R, obs_euler``, held until the next; the gyro gives ``obs_omega`` at its own rate
without latency. Before the first sample arrives the controller holds the exact initial state.
The log keeps ``meas_pos``, ``meas_vel``, ``meas_euler``, ``meas_omega`` beside the true states.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from quavmj.config.tables.sensing import every_of, steps_of
from quavmj.physics.random_streams import stream_keys
from quavmj.physics.sensors import gyro_sample, mocap_sample
from quavmj.simulation.memory import log_zeros

__all__ = ["SensorState", "make", "sensors", "series", "summary"]

TAG_MOCAP, TAG_GYRO = 16_001, 16_002  # stream tags (quavmj.physics.random_streams.stream_keys)

WRITES = ("obs_pos", "obs_vel", "obs_quat", "obs_R", "obs_euler", "obs_omega")


class SensorState(NamedTuple):
    """The sensors' state: timing and noise, the ring of the last d+1 true states the latency reads from,
    the noise streams and the gyro bias."""

    timing: np.ndarray  # (3,) int64: mocap latency d [steps], mocap every, gyro every
    sigma: np.ndarray  # (5,) σ_pos [m], σ_vel [m/s], σ_att [rad], gyro σ_d [rad/s], bias σ_w [rad/s]
    hist_pos: np.ndarray  # (d+1,N,3) the true state of the last d+1 steps
    hist_vel: np.ndarray
    hist_quat: np.ndarray  # (d+1,N,4)
    hist_R: np.ndarray  # (d+1,N,3,3)
    hist_euler: np.ndarray
    keys: np.ndarray  # (2N,) uint64: mocap streams, then gyro streams
    counters: np.ndarray  # (2N,) int64
    bias: np.ndarray  # (N,3) rad/s
    qbuf: np.ndarray  # (7N,) free-joint scratch for the attitude read-out
    vbuf: np.ndarray  # (6N,)
    qadr: np.ndarray  # (N,) int64
    vadr: np.ndarray  # (N,) int64
    scratch: np.ndarray  # (N,3)
    log_pos: np.ndarray  # (T,N,3) what the controller was given
    log_vel: np.ndarray
    log_euler: np.ndarray
    log_omega: np.ndarray


def make(run) -> SensorState:
    """The stage's state from ``[sensors]``, once per run: the ring filled with the initial state (the
    controller holds it until the first sample)."""
    sc, w = run.sc, run.w
    n, h = sc.n, sc.physics.timestep
    mc, imu = sc.sensors.mocap, sc.sensors.imu
    d = steps_of(mc.latency, h)
    f_gyro = 1.0 / (every_of(imu.rate, h) * h)
    rows = w.log_pos.shape[0]

    def ring(a):
        return np.repeat(a[None], d + 1, axis=0)

    keys = np.concatenate([stream_keys(sc.seed, TAG_MOCAP, n), stream_keys(sc.seed, TAG_GYRO, n)])
    return SensorState(
        timing=np.array([d, every_of(mc.rate, h), every_of(imu.rate, h)], np.int64),
        sigma=np.array([mc.sigma_pos, mc.sigma_vel, mc.sigma_att, imu.noise_density * np.sqrt(f_gyro),
                        imu.bias_walk / np.sqrt(f_gyro)]),
        hist_pos=ring(w.pos), hist_vel=ring(w.vel), hist_quat=ring(w.quat), hist_R=ring(w.R), hist_euler=ring(w.euler),
        keys=keys, counters=np.zeros(2 * n, np.int64), bias=np.full((n, 3), float(imu.bias_init)),
        qbuf=np.zeros(7 * n), vbuf=np.zeros(6 * n), qadr=np.arange(n, dtype=np.int64) * 7,
        vadr=np.arange(n, dtype=np.int64) * 6, scratch=np.zeros((n, 3)),
        log_pos=log_zeros((rows, n, 3)), log_vel=log_zeros((rows, n, 3)), log_euler=log_zeros((rows, n, 3)),
        log_omega=log_zeros((rows, n, 3)),
    )


@numba.njit(cache=True, inline="always")
def sensors(k, w, st):
    """The measurements of step k into ``obs_*`` (held between samples), and their log row."""
    # inlined into the loop: hands the kernel only the fields it uses (a call with all of ``w`` copies it)
    return _sensors_kernel(k, w.log_every, w.pos, w.vel, w.quat, w.R, w.euler, w.omega, w.obs_pos, w.obs_vel,
                           w.obs_quat, w.obs_R, w.obs_euler, w.obs_omega, st)


# Called, not inlined: compiled once (cached) and shared by every loop that enables it (pipeline.py, "Compile time")
@numba.njit(cache=True)
def _sensors_kernel(k, log_every, pos, vel, quat, R, euler, omega, obs_pos, obs_vel, obs_quat, obs_R, obs_euler,
                    obs_omega, st):
    """The work of :func:`sensors`, on the fields of ``w`` it hands over."""
    d, every_m, every_g = st.timing[0], st.timing[1], st.timing[2]
    depth = st.hist_pos.shape[0]
    r = k % depth
    st.hist_pos[r] = pos
    st.hist_vel[r] = vel
    st.hist_quat[r] = quat
    st.hist_R[r] = R
    st.hist_euler[r] = euler
    j = k - d
    sg = st.sigma
    n = pos.shape[0]
    if j >= 0 and j % every_m == 0:
        s = j % depth
        mocap_sample(st.hist_pos[s], st.hist_vel[s], st.hist_quat[s], st.hist_R[s], st.hist_euler[s], sg[0], sg[1],
                     sg[2], st.keys[:n], st.counters[:n], obs_pos, obs_vel, obs_quat, obs_R, obs_euler,
                     st.qbuf, st.vbuf, st.qadr, st.vadr, st.scratch)
    if k % every_g == 0:
        gyro_sample(omega, st.bias, sg[3], sg[4], st.keys[n:], st.counters[n:], obs_omega)
    if k % log_every == 0:
        row = k // log_every
        st.log_pos[row] = obs_pos
        st.log_vel[row] = obs_vel
        st.log_euler[row] = obs_euler
        st.log_omega[row] = obs_omega
    return 0


def series(run, st: SensorState, r0: int, r1: int) -> dict:
    """The stage's ``timeseries.npz`` arrays for log rows ``[r0, r1)``: the measurements the controller was
    given."""
    return {"meas_pos": st.log_pos[r0:r1], "meas_vel": st.log_vel[r0:r1], "meas_euler": st.log_euler[r0:r1],
            "meas_omega": st.log_omega[r0:r1]}


def summary(run, st: SensorState, k_end: int) -> tuple[dict, list[dict]]:
    """Per agent the RMS measurement error of position and body rates over the run."""
    rows = -(-k_end // run.sc.output.log_every)
    log = run.w.log
    out = []
    for i in range(run.sc.n):
        ep = st.log_pos[:rows, i] - log.pos[:rows, i]
        eo = st.log_omega[:rows, i] - log.omega[:rows, i]
        out.append({"meas_rms_pos_err": float(np.sqrt(np.mean(np.sum(ep**2, axis=1)))) if rows else None,
                    "meas_rms_omega_err": float(np.sqrt(np.mean(np.sum(eo**2, axis=1)))) if rows else None})
    return {"sensors": {"mocap_latency_s": int(st.timing[0]) * run.sc.physics.timestep,
                        "mocap_every_steps": int(st.timing[1]), "gyro_every_steps": int(st.timing[2])}}, out
