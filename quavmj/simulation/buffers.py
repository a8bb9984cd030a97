"""The arrays one run allocates before its first step, grouped as the stages see them.

Every stage of the pipeline (``quavmj.simulation.pipeline``) is called as ``stage(k, w)`` with
``w`` a :class:`StepData`: the MuJoCo arrays, where each agent lives in them, the per-step
buffers, the leader, the chunk's precomputed disturbances, the log. All of it is allocated by
the runner before the first step; no stage allocates. NamedTuples of arrays, so that the same
record is an argument of compiled (numba) and Python code alike.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from quavmj.simulation.memory import log_zeros

__all__ = ["PlantIndex", "Buffers", "Log", "Envelope", "MjArrays", "ChunkInputs", "StepData", "make_buffers",
           "make_log"]


class PlantIndex(NamedTuple):
    """Where each agent lives in MuJoCo's arrays, and its physical parameters."""

    qpos_adr: np.ndarray  # (N,) int
    qvel_adr: np.ndarray  # (N,) int
    body_id: np.ndarray  # (N,) int
    ctrl_adr: np.ndarray  # (N,) int, thrust; torques follow
    mass: np.ndarray  # (N,) kg
    inertia: np.ndarray  # (N,3) kg m^2
    thrust_max: np.ndarray  # (N,) N
    torque_max: np.ndarray  # (N,3) N m
    offsets: np.ndarray  # (N,3) m, formation offsets chi_i, for the envelope check
    drag_lin: np.ndarray  # (N,3) N s/m
    drag_quad: np.ndarray  # (N,3) N s^2/m^2


class Buffers(NamedTuple):
    """The state read this step and the commands and disturbances applied over it."""

    pos: np.ndarray  # (N,3) m, world
    vel: np.ndarray  # (N,3) m/s, world
    quat: np.ndarray  # (N,4) w x y z
    R: np.ndarray  # (N,3,3) body to world
    euler: np.ndarray  # (N,3) rad, ZYX (phi, theta, psi)
    omega: np.ndarray  # (N,3) rad/s, body
    thrust: np.ndarray  # (N,) N, commanded
    torque: np.ndarray  # (N,3) N m, commanded
    D1: np.ndarray  # (N,3) m/s^2, world, applied this step
    D2: np.ndarray  # (N,3) rad/s^2, body, applied this step
    clipped: np.ndarray  # (N,) bool, the command was clipped to the actuator limits


class Log(NamedTuple):
    """Logged rows; row r holds step ``r * log_every``."""

    pos: np.ndarray  # (T,N,3)
    vel: np.ndarray
    quat: np.ndarray  # (T,N,4)
    euler: np.ndarray
    omega: np.ndarray
    thrust: np.ndarray  # (T,N)
    torque: np.ndarray  # (T,N,3)
    dist_true_p: np.ndarray  # (T,N,3)
    dist_true_att: np.ndarray
    clipped: np.ndarray  # (T,N) bool
    signals: np.ndarray  # (T,N,S) controller signals
    transmitted: np.ndarray  # (T,N,L) 1.0 where a controller loop sent a command at that step


class Envelope(NamedTuple):
    """Plausibility limits; leaving them means the simulation has diverged."""

    max_distance: float  # m from the agent's formation reference
    max_speed: float  # m/s
    max_tilt: float  # rad, |roll| and |pitch|
    max_rate: float  # rad/s


class MjArrays(NamedTuple):
    """The ``MjData`` arrays the stages read and write (views: no copy)."""

    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    xfrc_applied: np.ndarray
    userdata: np.ndarray


class ChunkInputs(NamedTuple):
    """Inputs precomputed for one chunk of steps; row ``k - first[0]`` belongs to step k."""

    first: np.ndarray  # (1,) int64, the chunk's first step
    D1: np.ndarray  # (K,N,3) m/s^2
    D2: np.ndarray  # (K,N,3) rad/s^2
    wind: np.ndarray  # (K,N,3) m/s


class StepData(NamedTuple):
    """Everything a stage may read or write in one step, flat: one array per field.

    Flat on purpose: inside a compiled stage, taking a nested tuple out of a tuple (``w.buf``) takes
    a reference to *every* array in it (an atomic operation each); with one array per field a stage
    pays only for the arrays it touches (measured: nested, +7 µs per step at N = 4). The groups of
    the types above are views for Python (``w.buf``, ``w.idx``, ``w.log``, …): :meth:`build` makes
    a StepData from them.
    """

    h: float  # s, the physics step
    # MjData arrays (views: no copy)
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    xfrc_applied: np.ndarray
    userdata: np.ndarray
    wrench_mode: bool
    # PlantIndex
    qpos_adr: np.ndarray
    qvel_adr: np.ndarray
    body_id: np.ndarray
    ctrl_adr: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    thrust_max: np.ndarray
    torque_max: np.ndarray
    offsets: np.ndarray
    drag_lin: np.ndarray
    drag_quad: np.ndarray
    # Buffers
    pos: np.ndarray
    vel: np.ndarray
    quat: np.ndarray
    R: np.ndarray
    euler: np.ndarray
    omega: np.ndarray
    thrust: np.ndarray
    torque: np.ndarray
    D1: np.ndarray
    D2: np.ndarray
    clipped: np.ndarray
    # What the controller observes and what the airframe receives. By default these are the same
    # arrays as pos … omega and thrust, torque (aliases: no copy, so an ideal run is bit for bit
    # today's); a stage that declares them in ``Stage.writes`` (sensors, a command link) gets
    # arrays of its own, which it fills before the stages that read them.
    obs_pos: np.ndarray  # (N,3) what the controller is given as pos (control reads obs_*)
    obs_vel: np.ndarray
    obs_quat: np.ndarray
    obs_R: np.ndarray
    obs_euler: np.ndarray
    obs_omega: np.ndarray
    rx_thrust: np.ndarray  # (N,) N, the command as the airframe receives it (actuation reads rx_*)
    rx_torque: np.ndarray  # (N,3) N m
    rotor_cmd: np.ndarray  # (N,4) N, a controller's own rotor commands (protocol v2 ``commands = "rotors"``)
    rotor_f: np.ndarray  # (N,4) N, each rotor's thrust now (a rotor airframe's lag state; NaN before its first step)
    # the leader, over the whole run: (steps+1,3) m, m/s, m/s²
    leader_pos: np.ndarray
    leader_vel: np.ndarray
    leader_acc: np.ndarray
    # ChunkInputs of the chunk being stepped (replaced per chunk)
    chunk_first: np.ndarray
    chunk_D1: np.ndarray
    chunk_D2: np.ndarray
    chunk_wind: np.ndarray
    # the controller
    control_every: int  # the controller runs at steps k % control_every == 0 (its outputs held between)
    signals: np.ndarray  # (N,S) the controller's signals, rewritten at every control step
    transmitted: np.ndarray  # (N,L) the controller's "sent at this call" flags, one column per loop
    sent: np.ndarray  # (N,L) int64, transmissions counted so far, per agent and loop
    # Log (log_<field>)
    log_pos: np.ndarray
    log_vel: np.ndarray
    log_quat: np.ndarray
    log_euler: np.ndarray
    log_omega: np.ndarray
    log_thrust: np.ndarray
    log_torque: np.ndarray
    log_dist_true_p: np.ndarray
    log_dist_true_att: np.ndarray
    log_clipped: np.ndarray
    log_signals: np.ndarray
    log_transmitted: np.ndarray
    log_every: int
    env: Envelope
    sat_count: np.ndarray  # (N,) int64, steps on which an agent's command was clipped
    stop: np.ndarray  # (2,) int64, (agent, quantity) of a stage that stopped the run

    @classmethod
    def build(cls, *, h, mj: MjArrays, wrench_mode, idx: PlantIndex, buf: Buffers, leader_pos, leader_vel,
              leader_acc, chunk: ChunkInputs, control_every, signals, transmitted, sent, log: Log, log_every, env,
              sat_count, stop) -> StepData:
        """Flatten the Python-side groups into one StepData; the ``obs_*`` wires start as the true-state
        buffers themselves (a sensors stage rewires them), ``rotor_cmd`` zero, ``rotor_f`` NaN (no rotor
        step yet)."""
        wires = (buf.pos, buf.vel, buf.quat, buf.R, buf.euler, buf.omega, buf.thrust, buf.torque,
                 np.zeros((buf.thrust.shape[0], 4)), np.full((buf.thrust.shape[0], 4), np.nan))
        return cls(h, *mj, wrench_mode, *idx, *buf, *wires, leader_pos, leader_vel, leader_acc, *chunk, control_every,
                   signals, transmitted, sent, *log, log_every, env, sat_count, stop)

    def with_chunk(self, chunk: ChunkInputs) -> StepData:
        """The same StepData with the next chunk's inputs (first-step flags, disturbance, wind): no array is
        copied."""
        return self._replace(chunk_first=chunk.first, chunk_D1=chunk.D1, chunk_D2=chunk.D2, chunk_wind=chunk.wind)

    def rewired(self, fields: tuple[str, ...]) -> StepData:
        """A copy whose ``fields`` (aliases such as ``obs_pos``) are arrays of their own, zero."""
        return self._replace(**{f: np.zeros_like(getattr(self, f)) for f in fields})

    @property
    def mj(self) -> MjArrays:
        """The MjData views, regrouped for Python."""
        return MjArrays(*(getattr(self, f) for f in MjArrays._fields))

    @property
    def idx(self) -> PlantIndex:
        """The plant's per-agent addresses and parameters, regrouped for Python."""
        return PlantIndex(*(getattr(self, f) for f in PlantIndex._fields))

    @property
    def buf(self) -> Buffers:
        """The per-step state and command buffers, regrouped for Python."""
        return Buffers(*(getattr(self, f) for f in Buffers._fields))

    @property
    def chunk(self) -> ChunkInputs:
        """The current chunk's inputs, regrouped from the ``chunk_*`` fields."""
        return ChunkInputs(*(getattr(self, f"chunk_{f}") for f in ChunkInputs._fields))

    @property
    def log(self) -> Log:
        """The logged rows, regrouped from the ``log_*`` fields (what ``timeseries.npz`` is written from)."""
        return Log(*(getattr(self, f"log_{f}") for f in Log._fields))


def make_buffers(n: int) -> Buffers:
    """Zeroed per-step buffers for ``n`` agents: pose, wrench, disturbance terms and the clip flags."""
    return Buffers(
        pos=np.zeros((n, 3)), vel=np.zeros((n, 3)), quat=np.zeros((n, 4)), R=np.zeros((n, 3, 3)),
        euler=np.zeros((n, 3)), omega=np.zeros((n, 3)), thrust=np.zeros(n), torque=np.zeros((n, 3)),
        D1=np.zeros((n, 3)), D2=np.zeros((n, 3)), clipped=np.zeros(n, dtype=np.bool_),
    )


def make_log(rows: int, n: int, n_signals: int, n_loops: int) -> Log:
    """A log of ``rows`` rows, in memory faulted in as it is written (``quavmj.simulation.memory``)."""
    return Log(
        pos=log_zeros((rows, n, 3)), vel=log_zeros((rows, n, 3)), quat=log_zeros((rows, n, 4)),
        euler=log_zeros((rows, n, 3)), omega=log_zeros((rows, n, 3)), thrust=log_zeros((rows, n)),
        torque=log_zeros((rows, n, 3)), dist_true_p=log_zeros((rows, n, 3)), dist_true_att=log_zeros((rows, n, 3)),
        clipped=log_zeros((rows, n), dtype=np.bool_), signals=log_zeros((rows, n, n_signals)),
        transmitted=log_zeros((rows, n, n_loops)),
    )
