"""The realizable variant's record (what its stages read) and state (what they keep), README §16.

The plant numbers (feasible set, lag, delay) are the airframe's and the command link's: the
record is built with them zeroed at construction and filled by ``FormationController.reset`` from
``interface.Airframe`` (:func:`fill_plant`), so nothing of the plant is guessed by the controller.
"""

from __future__ import annotations

import math
from collections import namedtuple
from typing import NamedTuple

import numpy as np

from quavmj.controllers.realizable.params import RealizableParams

__all__ = [
    "MODE_BOX",
    "MODE_ROTORS",
    "PL",
    "RG",
    "RealizableRecord",
    "RealizableState",
    "fill_plant",
    "pack_realizable",
]

#: rows of ``RealizableRecord.plant`` (each (N,)): the box limits (ideal airframe), the lag time
#: constant τ_m [s], the exact per-step decay e^{−h/τ} and mean factor of the lag, the hover thrust.
PL = namedtuple("Rows", "F_max t0 t1 t2 tau decay mean mass")(*range(8))
#: rows of ``RealizableRecord.gains``
RG = namedtuple("Rows", "eta_cmd lag_gain aw_rate aw_gain thrust_lead")(*range(5))
MODE_BOX, MODE_ROTORS = 0, 1


class RealizableRecord(NamedTuple):
    """What the realizable variant's stages read (README §16): gains rows :data:`RG`; the plant rows
    :data:`PL`, the allocation inverse and the mode are zero until :func:`fill_plant` at reset."""

    gains: np.ndarray  # (5,) RG
    plant: np.ndarray  # (8,N) PL, filled at reset
    Ainv: np.ndarray  # (N,4,4) the mixer's inverse allocation (rotors), filled at reset
    fmax: np.ndarray  # (N,) N per rotor, filled at reset
    mode: np.ndarray  # (1,) int64: MODE_BOX | MODE_ROTORS, filled at reset
    delay: int  # D: whole control steps between a command and the actuator
    predictor: int  # 1: predict over D


class RealizableState(NamedTuple):
    """The realizable variant's mutable state, preallocated: the modelled actuator lag, the ring of the last
    D+1 commands, the command filters, the anti-windup states, the prediction over D and the saturation
    counts."""

    wa: np.ndarray  # (N,4) the modelled wrench at the actuator (F, τ), state of the lag
    buf: np.ndarray  # (D+1,N,4) the commands of the last D+1 steps, ring buffer
    head: np.ndarray  # (1,) int64 ring position of step k
    tf: np.ndarray  # (N,3) command-filter state of the desired torque [N m]
    tfd: np.ndarray  # (N,3) its rate [N m/s]
    tF: np.ndarray  # (N,) command-filter state of the desired thrust [N] (thrust_lead)
    tFd: np.ndarray  # (N,) its rate [N/s]
    zeta_p: np.ndarray  # (N,3) anti-windup state of the position loop [m/s]
    zeta_a: np.ndarray  # (N,3) anti-windup state of the attitude loop [rad/s]
    pred: np.ndarray  # (4,N,3) p, v, Σ, Ω predicted at k + D
    wpred: np.ndarray  # (N,4) the actuator's wrench predicted at k + D
    lead: np.ndarray  # (3,3) y₀, ẏ₀, ÿ₀ at k + D
    work: np.ndarray  # (3,4) scratch of the projection
    sat: np.ndarray  # (N,) int64 steps on which the projection changed the command

    @classmethod
    def zeros(cls, n: int, delay: int) -> RealizableState:
        """A reset state for ``n`` agents and a command delay of ``delay`` steps (the ring holds D+1 commands)."""
        return cls(np.zeros((n, 4)), np.zeros((delay + 1, n, 4)), np.zeros(1, np.int64), np.zeros((n, 3)),
                   np.zeros((n, 3)), np.zeros(n), np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((4, n, 3)), np.zeros((n, 4)),
                   np.zeros((3, 3)), np.zeros((3, 4)), np.zeros(n, np.int64))


def pack_realizable(p: RealizableParams, n: int, dt: float, delay_s: float) -> RealizableRecord:
    """The record with the plant rows zero (``fill_plant`` sets them); ValueError names the field."""
    p.check(dt)
    if not (isinstance(delay_s, (int, float)) and math.isfinite(delay_s) and delay_s >= 0):
        raise ValueError(f"command_delay: {delay_s!r} must be a finite number >= 0 s")
    delay = math.floor(delay_s / dt + 0.5)
    gains = np.array([p.eta_cmd, p.lag_gain, p.aw_rate, p.aw_gain, float(p.thrust_lead)], dtype=float)
    return RealizableRecord(gains, np.zeros((len(PL), n)), np.zeros((n, 4, 4)), np.zeros(n),
                            np.zeros(1, np.int64), delay, int(bool(p.predictor)))


def fill_plant(R: RealizableRecord, airframe, h: float) -> None:
    """The airframe's feasible set and lag into the record (in place). ``airframe`` is an
    ``interface.Airframe``: with ``allocation`` given, the rotors' set (``A⁻¹``, ``rotor_f_max``);
    else the box ``thrust_max``, ``torque_max``. The lag is ``tau_m`` (0 or absent: none)."""
    n = R.fmax.shape[0]
    pl = R.plant
    pl[PL.F_max] = np.broadcast_to(np.asarray(airframe.thrust_max, float), (n,))
    tm = np.broadcast_to(np.asarray(airframe.torque_max, float), (n, 3))
    pl[PL.t0], pl[PL.t1], pl[PL.t2] = tm[:, 0], tm[:, 1], tm[:, 2]
    pl[PL.mass] = np.broadcast_to(np.asarray(airframe.mass, float), (n,))
    tau = getattr(airframe, "tau_m", None)
    tau = np.zeros(n) if tau is None else np.broadcast_to(np.asarray(tau, float), (n,)).copy()
    if np.any(~(tau >= 0)):
        raise ValueError(f"airframe.tau_m: {tau.tolist()} must be >= 0 s")
    pl[PL.tau] = tau
    with np.errstate(divide="ignore"):
        decay = np.where(tau > 0, np.exp(-h / np.where(tau > 0, tau, 1.0)), 0.0)
    pl[PL.decay] = decay
    pl[PL.mean] = np.where(tau > 0, (tau / h) * (1.0 - decay), 0.0)
    A = getattr(airframe, "allocation", None)
    if A is None:
        R.mode[0] = MODE_BOX
        return
    A = np.broadcast_to(np.asarray(A, float), (n, 4, 4))
    R.Ainv[:] = np.linalg.inv(A)
    R.fmax[:] = np.broadcast_to(np.asarray(airframe.rotor_f_max, float), (n,))
    R.mode[0] = MODE_ROTORS
