"""Geometric tracking control on SE(3) as a formation baseline (protocol v2).

Lee, Leok & McClamroch, "Geometric tracking control of a quadrotor UAV on SE(3)", CDC 2010
("Lee" below), in the z-up world of controllers/README.md §1
(gravity −g e₃, thrust +F R e₃, R body → world, Ω in the body frame). MuJoCo-free.

**Sign changes from Lee's z-down form** (Lee: m v̇ = m g e₃ − f R e₃ with e₃ pointing down).
Substituting x_W = T x_L, R_W = T R_L T, Ω_W = T Ω_L, M_W = T M_L with T = diag(1, −1, −1) (a rotation by π about x):

1. Desired force (in Lee's f and b₃d the vector is −k_x e_x − k_v e_v − m g e₃ + m ẍ_d):
   here A = −k_x e_x − k_v e_v **+ m g e₃** + m ẍ_d (gravity enters with the opposite sign).
2. Thrust (Lee: f = −(…)·R e₃): here F = **+** A·(R e₃) (the thrust acts along +R e₃).
3. Desired thrust axis (Lee: b₃d = −(…)/‖…‖): here b₃d = **+** A/‖A‖.
4. Heading: b₁c = (cos ψ_d, sin ψ_d, 0) with ψ_d the z-up yaw of README §1 (in Lee's frame the
   same vector would describe −ψ_d). b₂d = b₃d × b₁c/‖b₃d × b₁c‖, b₁d = b₂d × b₃d,
   R_d = [b₁d b₂d b₃d] as in Lee (unchanged: the cross products are T-equivariant).
5. Attitude errors and moment (Lee) unchanged: e_R = ½ vee(R_dᵀR − RᵀR_d),
   e_Ω = Ω − RᵀR_d Ω_d, M = −k_R e_R − k_Ω e_Ω + Ω × JΩ − J(Ω̂ RᵀR_d Ω_d − RᵀR_d Ω̇_d).

**Simplification: Ω_d = Ω̇_d = 0.** The desired attitude comes from the position loop without
jerk feed-forward (the leader's jerk is not observed), so e_Ω = Ω and
M = −k_R e_R − k_Ω Ω + Ω × JΩ. On a 1 m, 0.5 rad/s circle the neglected Ω_d is ≈ 0.013 rad/s.

**Formation** (agent i; χ_i its offset, y₀ the leader, w = ``consensus`` ∈ [0, 1]):

    e_x,i = (1 − w)(p_i − y₀ − χ_i) + w Σ_j a_ij [(p_i − χ_i) − (p_j − χ_j)]
    e_v,i = (1 − w)(v_i − ẏ₀)      + w Σ_j a_ij (v_i − v_j)
    ẍ_d,i = ÿ₀

summed over the in-neighbours j of ``Formation.adjacency`` (a_ij > 0: i receives j). w = 0
(default) is pure leader following: every agent sees y₀, ẏ₀, ÿ₀ in the observation, so the
pinning gains b_i are not used. w = 1 drops the leader term and is refused for an agent with no
in-neighbours (it would have no position reference).

**Gains** scale with the plant (built in ``reset`` from the airframe): per world axis
k_x = m ω_x², k_v = 2 ζ_x m ω_x; per body axis k_R = J ω_R², k_Ω = 2 ζ_R J ω_R. With Ω_d = 0
and small errors each loop is then m ë + k_v ė + k_x e = 0 and J ë_R + k_Ω ė_R + k_R e_R ≈ 0.

**Triggering** (README §9 semantics, ``trigger.trigger_stage`` with a ``TriggerRecord``): the
position loop transmits ω_p = A/m [m/s²] → held u_p; the agent computes F = m u_p·(R e₃) and R_d
from the held u_p at every call. The attitude loop transmits ω_att = M/J [rad/s²] → held u_att;
τ = J u_att. "time": every call transmits; "fixed": transmit when ‖ω − u‖₂ ≥ threshold
(one threshold per loop). The first call after ``reset`` always transmits.

**Guards**: ‖A/m‖ < ``A_MIN_REL``·g (no usable thrust direction): b₃d = R e₃ (no attitude demand)
and F = m u_p·R e₃ ≈ 0. b₃d ∥ b₁c (a horizontal demand along the heading): b₁c is replaced by
the current body x axis R e₁ (or R e₂ if that is parallel too). With these the commands are
finite for finite inputs; an agent whose thrust or torque still comes out non-finite (a NaN in
its observation) gets F = 0, τ = 0 at that call and its held commands are cleared, so the next
finite call transmits afresh. Thrust is not clipped here: the plant clips to [0, thrust_max]
and reports; F < 0 (A pointing below the rotor plane) is passed on as it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real
from typing import NamedTuple

import numpy as np
from numba import njit

from quavmj.controllers.interface import Airframe, Formation, Observation
from quavmj.controllers.records import TriggerRecord
from quavmj.controllers.trigger import MODE_FIXED, MODE_TIME, trigger_stage

__all__ = ["SE3Params", "SE3Controller", "SE3Record", "SE3State", "se3_step", "SIGNAL_LAYOUT",
           "N_SIGNALS", "A_MIN_REL"]

#: Guard: ‖A/m‖ below A_MIN_REL·g has no usable direction (b₃d falls back to R e₃).
A_MIN_REL = 1e-6
#: Guard: ‖b₃d × b₁c‖ below this and b₁c is replaced by the body x (then y) axis.
_CROSS_MIN = 1e-6

_SIGNALS = (
    ("e_x", 3), ("e_v", 3), ("e_R", 3), ("e_Omega", 3), ("force_des", 3), ("thrust_cmd", 1),
    ("tilt_des", 1),
    ("omega_p", 3), ("u_p", 3), ("omega_att", 3), ("u_att", 3),
    ("trigger_p", 1), ("trig_err_p", 1), ("trig_thr_p", 1), ("count_p", 1),
    ("trigger_att", 1), ("trig_err_att", 1), ("trig_thr_att", 1), ("count_att", 1),
)  # fmt: skip


def _layout() -> tuple[dict[str, slice], int]:
    out, c = {}, 0
    for name, w in _SIGNALS:
        out[name] = slice(c, c + w)
        c += w
    return out, c


#: name → columns of ``signals``. e_x, e_v: the (mixed) errors fed back; force_des: A [N]
#: (continuous); thrust_cmd: F [N]; tilt_des: ∠(b₃d, e₃) [rad] of the held u_p; omega_p / u_p:
#: A/m continuous / held [m/s²]; omega_att / u_att: M/J continuous / held [rad/s²]; trigger_*,
#: trig_err_*, trig_thr_*, count_*: the trigger columns of ``trigger.trigger_stage``.
SIGNAL_LAYOUT, N_SIGNALS = _layout()
_c = {k: v.start for k, v in SIGNAL_LAYOUT.items()}
C_EX, C_EV, C_ER, C_EW, C_FD, C_F, C_TILT = (_c[k] for k in ("e_x", "e_v", "e_R", "e_Omega", "force_des",
                                                                 "thrust_cmd", "tilt_des"))
C_WP, C_UP, C_WA, C_UA = _c["omega_p"], _c["u_p"], _c["omega_att"], _c["u_att"]
C_TP, C_EP, C_HP, C_NP = _c["trigger_p"], _c["trig_err_p"], _c["trig_thr_p"], _c["count_p"]
C_TA, C_EA, C_HA, C_NA = _c["trigger_att"], _c["trig_err_att"], _c["trig_thr_att"], _c["count_att"]

_TRIGGERS = {"time": MODE_TIME, "fixed": MODE_FIXED}


# ---- parameters ----------------------------------------------------------------------------

def _fail(name: str, what: str, value) -> None:
    raise ValueError(f"se3.{name}: {what}, got {value!r}")


def _real(name: str, value, *, gt: float | None = None, ge: float | None = None,
          le: float | None = None) -> None:
    """One finite real number with optional bounds; ValueError naming the field."""
    if isinstance(value, bool) or not isinstance(value, Real):
        _fail(name, "must be a real number", value)
    if not math.isfinite(value):
        _fail(name, "must be finite", value)
    if gt is not None and not value > gt:
        _fail(name, f"must be > {gt:g}", value)
    if ge is not None and not value >= ge:
        _fail(name, f"must be >= {ge:g}", value)
    if le is not None and not value <= le:
        _fail(name, f"must be <= {le:g}", value)


def _real_or_seq(name: str, value, length: int | None, **bounds) -> None:
    """A scalar, or a sequence of ``length`` scalars (any length if None), each checked."""
    if isinstance(value, (tuple, list, np.ndarray)):
        seq = list(np.asarray(value, dtype=object).ravel()) if isinstance(value, np.ndarray) else list(value)
        if (length is not None and len(seq) != length) or len(seq) == 0 or (
                isinstance(value, np.ndarray) and value.ndim != 1):
            _fail(name, f"must be a scalar or a sequence of {length or 'N'} values", value)
        for j, v in enumerate(seq):
            _real(f"{name}[{j}]", v, **bounds)
    else:
        _real(name, value, **bounds)


@dataclass(frozen=True)
class SE3Params:
    """Gains and switches of :class:`SE3Controller` (module docstring); SI units.

    Defaults suit the paper's 1.4 kg airframe and, because the gains are natural frequencies and
    damping ratios scaled by m and J in ``reset``, a 27 g Crazyflie as well.

    Attributes:
        omega_x: position-loop natural frequency ω_x [rad/s], scalar or per world axis (x, y, z).
        zeta_x: position-loop damping ratio ζ_x [-], scalar or per world axis.
        omega_R: attitude-loop natural frequency ω_R [rad/s], scalar or per body axis.
        zeta_R: attitude-loop damping ratio ζ_R [-], scalar or per body axis.
        psi_d: desired yaw ψ_d [rad], scalar or one per agent.
        consensus: weight w ∈ [0, 1] of the neighbour (consensus) error; 0 = leader following.
        period: control period [s], a multiple of the physics step; None = every physics step.
        trigger: "time" (every call transmits) or "fixed" (threshold on ‖ω − u‖₂).
        threshold: fixed-trigger thresholds (position loop on A/m [m/s²], attitude loop on M/J
            [rad/s²]); a scalar applies to both loops.
    """

    omega_x: float | tuple[float, float, float] = 4.0
    zeta_x: float | tuple[float, float, float] = 1.0
    omega_R: float | tuple[float, float, float] = 20.0
    zeta_R: float | tuple[float, float, float] = 1.0
    psi_d: float | tuple[float, ...] = 0.0
    consensus: float = 0.0
    period: float | None = None
    trigger: str = "time"
    threshold: float | tuple[float, float] = (0.1, 2.0)

    def __post_init__(self) -> None:
        for name in ("omega_x", "zeta_x", "omega_R", "zeta_R"):
            _real_or_seq(name, getattr(self, name), 3, gt=0.0)
        _real_or_seq("psi_d", self.psi_d, None)
        _real("consensus", self.consensus, ge=0.0, le=1.0)
        if self.period is not None:
            _real("period", self.period, gt=0.0)
        if not isinstance(self.trigger, str) or self.trigger not in _TRIGGERS:
            _fail("trigger", f"must be one of {sorted(_TRIGGERS)}", self.trigger)
        _real_or_seq("threshold", self.threshold, 2, gt=0.0)

    def thresholds(self) -> tuple[float, float]:
        """(position loop [m/s²], attitude loop [rad/s²])."""
        t = self.threshold
        return (float(t[0]), float(t[1])) if isinstance(t, (tuple, list, np.ndarray)) else (float(t), float(t))


# ---- compiled records and kernel -----------------------------------------------------------

class SE3Record(NamedTuple):
    """What the kernel reads, built in ``reset`` from the parameters and the airframe."""

    mass: np.ndarray  # (N,) kg
    inertia: np.ndarray  # (N,3) kg m², diag J
    g: float  # m/s²
    kx: np.ndarray  # (N,3) N/m, m ω_x²
    kv: np.ndarray  # (N,3) N s/m, 2 ζ_x m ω_x
    kR: np.ndarray  # (N,3) N m/rad, J ω_R²
    kW: np.ndarray  # (N,3) N m s/rad, 2 ζ_R J ω_R
    cpsi: np.ndarray  # (N,) cos ψ_d
    spsi: np.ndarray  # (N,) sin ψ_d
    offsets: np.ndarray  # (N,3) m, χ_i
    indptr: np.ndarray  # (N+1,) int64, CSR in-neighbour lists of the adjacency
    indices: np.ndarray  # (E,) int64, j of each edge a_ij
    weights: np.ndarray  # (E,) a_ij
    consensus: float  # w
    a_min: float  # m/s², A_MIN_REL·g
    trigger_p: TriggerRecord
    trigger_att: TriggerRecord


class SE3State(NamedTuple):
    """Mutable state, preallocated: held commands, transmission counts, the first-call flag."""

    u_p: np.ndarray  # (N,3) m/s², held A/m
    u_a: np.ndarray  # (N,3) rad/s², held M/J
    counts: np.ndarray  # (2,N) int64: transmissions of the position and the attitude loop
    first: np.ndarray  # (1,) int64: 1 until the first call after reset

    @classmethod
    def zeros(cls, n: int) -> SE3State:
        return cls(np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((2, n), dtype=np.int64),
                   np.ones(1, dtype=np.int64))


@njit(cache=True)
def se3_position_law(pos, vel, leader_pos, leader_vel, leader_acc, P, signals):
    """e_x, e_v (formation form, module docstring) and A = −k_x e_x − k_v e_v + m g e₃ + m ÿ₀ for
    every agent; writes e_x, e_v, force_des and omega_p = A/m."""
    mass, kx, kv, off = P.mass, P.kx, P.kv, P.offsets
    indptr, indices, weights, w, g = P.indptr, P.indices, P.weights, P.consensus, P.g
    for i in range(pos.shape[0]):
        m = mass[i]
        for c in range(3):
            qi = pos[i, c] - off[i, c]
            ex = qi - leader_pos[c]
            ev = vel[i, c] - leader_vel[c]
            if w > 0.0:
                cx = 0.0
                cv = 0.0
                for ed in range(indptr[i], indptr[i + 1]):
                    j = indices[ed]
                    cx += weights[ed] * (qi - (pos[j, c] - off[j, c]))
                    cv += weights[ed] * (vel[i, c] - vel[j, c])
                ex = (1.0 - w) * ex + w * cx
                ev = (1.0 - w) * ev + w * cv
            a = -kx[i, c] * ex - kv[i, c] * ev + m * leader_acc[c]
            if c == 2:
                a += m * g
            signals[i, C_EX + c] = ex
            signals[i, C_EV + c] = ev
            signals[i, C_FD + c] = a
            signals[i, C_WP + c] = a / m


@njit(cache=True)
def se3_attitude_law(R, omega, P, u_p, thrust, signals):
    """From the held u_p = A/m: F = m u_p·(R e₃), R_d = [b₁d b₂d b₃d] (guards in the module
    docstring), e_R = ½ vee(R_dᵀR − RᵀR_d), e_Ω = Ω, and ω_att = M/J with
    M = −k_R e_R − k_Ω e_Ω + Ω × JΩ (Lee's M with Ω_d = Ω̇_d = 0). Writes F into ``thrust``."""
    mass, J, kR, kW, cpsi, spsi, a_min = P.mass, P.inertia, P.kR, P.kW, P.cpsi, P.spsi, P.a_min
    for i in range(R.shape[0]):
        u0, u1, u2 = u_p[i, 0], u_p[i, 1], u_p[i, 2]
        # F = A·(R e₃): thrust along the current body z axis.
        F = mass[i] * (u0 * R[i, 0, 2] + u1 * R[i, 1, 2] + u2 * R[i, 2, 2])
        thrust[i] = F
        signals[i, C_F] = F
        nu = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        if nu < a_min:
            b30, b31, b32 = R[i, 0, 2], R[i, 1, 2], R[i, 2, 2]
        else:
            b30, b31, b32 = u0 / nu, u1 / nu, u2 / nu
        # b₂d = b₃d × b₁c / ‖·‖ with b₁c = (cos ψ_d, sin ψ_d, 0); fallbacks R e₁, R e₂.
        c0, c1, c2 = cpsi[i], spsi[i], 0.0
        b20, b21, b22 = b31 * c2 - b32 * c1, b32 * c0 - b30 * c2, b30 * c1 - b31 * c0
        n2 = math.sqrt(b20 * b20 + b21 * b21 + b22 * b22)
        if n2 < _CROSS_MIN:
            c0, c1, c2 = R[i, 0, 0], R[i, 1, 0], R[i, 2, 0]
            b20, b21, b22 = b31 * c2 - b32 * c1, b32 * c0 - b30 * c2, b30 * c1 - b31 * c0
            n2 = math.sqrt(b20 * b20 + b21 * b21 + b22 * b22)
            if n2 < _CROSS_MIN:
                c0, c1, c2 = R[i, 0, 1], R[i, 1, 1], R[i, 2, 1]
                b20, b21, b22 = b31 * c2 - b32 * c1, b32 * c0 - b30 * c2, b30 * c1 - b31 * c0
                n2 = math.sqrt(b20 * b20 + b21 * b21 + b22 * b22)
        b20, b21, b22 = b20 / n2, b21 / n2, b22 / n2
        # b₁d = b₂d × b₃d
        b10, b11, b12 = b21 * b32 - b22 * b31, b22 * b30 - b20 * b32, b20 * b31 - b21 * b30
        # Q = R_dᵀR: Q_ab = b_a·(R e_b); e_R = ½ vee(Q − Qᵀ) = ½ (Q₂₁ − Q₁₂, Q₀₂ − Q₂₀, Q₁₀ − Q₀₁).
        q01 = b10 * R[i, 0, 1] + b11 * R[i, 1, 1] + b12 * R[i, 2, 1]
        q02 = b10 * R[i, 0, 2] + b11 * R[i, 1, 2] + b12 * R[i, 2, 2]
        q10 = b20 * R[i, 0, 0] + b21 * R[i, 1, 0] + b22 * R[i, 2, 0]
        q12 = b20 * R[i, 0, 2] + b21 * R[i, 1, 2] + b22 * R[i, 2, 2]
        q20 = b30 * R[i, 0, 0] + b31 * R[i, 1, 0] + b32 * R[i, 2, 0]
        q21 = b30 * R[i, 0, 1] + b31 * R[i, 1, 1] + b32 * R[i, 2, 1]
        er0, er1, er2 = 0.5 * (q21 - q12), 0.5 * (q02 - q20), 0.5 * (q10 - q01)
        w0, w1, w2 = omega[i, 0], omega[i, 1], omega[i, 2]
        j0, j1, j2 = J[i, 0], J[i, 1], J[i, 2]
        # Ω × JΩ
        g0 = w1 * (j2 * w2) - w2 * (j1 * w1)
        g1 = w2 * (j0 * w0) - w0 * (j2 * w2)
        g2 = w0 * (j1 * w1) - w1 * (j0 * w0)
        signals[i, C_ER] = er0
        signals[i, C_ER + 1] = er1
        signals[i, C_ER + 2] = er2
        signals[i, C_EW] = w0
        signals[i, C_EW + 1] = w1
        signals[i, C_EW + 2] = w2
        signals[i, C_WA] = (-kR[i, 0] * er0 - kW[i, 0] * w0 + g0) / j0
        signals[i, C_WA + 1] = (-kR[i, 1] * er1 - kW[i, 1] * w1 + g1) / j1
        signals[i, C_WA + 2] = (-kR[i, 2] * er2 - kW[i, 2] * w2 + g2) / j2
        signals[i, C_TILT] = math.acos(min(1.0, max(-1.0, b32)))


@njit(cache=True)
def se3_step(k, t, pos, vel, quat, R, euler, omega, leader_pos, leader_vel, leader_acc,
             thrust, torque, signals, transmitted, P, S):
    """One call of the SE(3) formation controller for all agents (protocol v2 kernel).

    Position law → position trigger (ω_p → u_p) → thrust and attitude law from u_p → attitude
    trigger (ω_att → u_att) → τ = J u_att. ``P``: :class:`SE3Record`; ``S``: :class:`SE3State`
    (mutated). ``quat`` and ``euler`` are not used (the geometry uses ``R``); ``k`` and ``t`` are
    not used either (the first call after reset is ``S.first``).
    """
    first = S.first[0] != 0
    u_p, u_a, counts, J = S.u_p, S.u_a, S.counts, P.inertia
    se3_position_law(pos, vel, leader_pos, leader_vel, leader_acc, P, signals)
    trigger_stage(first, P.trigger_p, signals, C_EX, C_WP, u_p, counts[0], C_TP, C_EP, C_HP, C_NP)
    se3_attitude_law(R, omega, P, u_p, thrust, signals)
    trigger_stage(first, P.trigger_att, signals, C_ER, C_WA, u_a, counts[1], C_TA, C_EA, C_HA, C_NA)
    for i in range(pos.shape[0]):
        ok = math.isfinite(thrust[i])
        for c in range(3):
            torque[i, c] = J[i, c] * u_a[i, c]
            ok = ok and math.isfinite(torque[i, c])
        if not ok:  # non-finite input: no command, and clear the held ones so the next call resends
            thrust[i] = 0.0
            for c in range(3):
                torque[i, c] = 0.0
                u_p[i, c] = 0.0
                u_a[i, c] = 0.0
        for c in range(3):
            signals[i, C_UP + c] = u_p[i, c]
            signals[i, C_UA + c] = u_a[i, c]
        transmitted[i, 0] = signals[i, C_TP]
        transmitted[i, 1] = signals[i, C_TA]
    S.first[0] = 0


@njit(cache=True)
def _rotation_from_euler(euler, R):
    """R = R_z(ψ) R_y(θ) R_x(φ) (README §1) into ``R (N,3,3)``, for observations without R."""
    for i in range(euler.shape[0]):
        cf, sf = math.cos(euler[i, 0]), math.sin(euler[i, 0])
        ct, st = math.cos(euler[i, 1]), math.sin(euler[i, 1])
        cp, sp = math.cos(euler[i, 2]), math.sin(euler[i, 2])
        R[i, 0, 0] = cp * ct
        R[i, 0, 1] = cp * st * sf - sp * cf
        R[i, 0, 2] = cp * st * cf + sp * sf
        R[i, 1, 0] = sp * ct
        R[i, 1, 1] = sp * st * sf + cp * cf
        R[i, 1, 2] = sp * st * cf - cp * sf
        R[i, 2, 0] = -st
        R[i, 2, 1] = ct * sf
        R[i, 2, 2] = ct * cf


# ---- the controller ------------------------------------------------------------------------

def _per_axis(value, n: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()[None, :].repeat(n, axis=0)


class SE3Controller:
    """Lee et al.'s geometric SE(3) tracking controller as a formation controller (protocol v2).

    Args:
        params: gains and switches (:class:`SE3Params`; defaults if None).
        formation: offsets χ_i and the leader graph (required; ``n`` = number of offsets).

    ``kernel`` is :func:`se3_step`; ``kernel_args = (SE3Record, SE3State)``, built by ``reset``
    (empty before). ``loops = ("p", "att")``.
    """

    Params = SE3Params  # the scenario's [controller] keys when kind = "se3"
    loops = ("p", "att")

    def __init__(self, params: SE3Params | None = None, formation: Formation | None = None) -> None:
        self.params = params if params is not None else SE3Params()
        if not isinstance(self.params, SE3Params):
            raise ValueError(f"se3.params: expected SE3Params, got {type(self.params).__name__}")
        if formation is None:
            raise ValueError("se3.formation: required (offsets and adjacency), got None")
        offsets = np.asarray(formation.offsets, dtype=float)
        if offsets.ndim != 2 or offsets.shape[1] != 3 or offsets.shape[0] < 1:
            raise ValueError(f"se3.formation.offsets: shape {offsets.shape}, expected (N, 3)")
        if not np.all(np.isfinite(offsets)):
            i = int(np.argwhere(~np.isfinite(offsets))[0][0])
            raise ValueError(f"se3.formation.offsets: non-finite value for agent {i}")
        n = offsets.shape[0]
        adj = np.asarray(formation.adjacency, dtype=float)
        if adj.shape != (n, n):
            raise ValueError(f"se3.formation.adjacency: shape {adj.shape}, expected ({n}, {n})")
        if not np.all(np.isfinite(adj)) or np.any(adj < 0):
            i, j = np.argwhere(~(np.isfinite(adj) & (adj >= 0)))[0]
            raise ValueError(f"se3.formation.adjacency: a[{i},{j}] = {adj[i, j]!r} must be finite and >= 0")
        adj = adj.copy()
        np.fill_diagonal(adj, 0.0)  # a_ii contributes (p_i − χ_i) − (p_i − χ_i) = 0 anyway
        w = float(self.params.consensus)
        if w == 1.0 and np.any(adj.sum(axis=1) == 0):
            i = int(np.argmax(adj.sum(axis=1) == 0))
            raise ValueError(f"se3.consensus: 1 leaves agent {i} (no in-neighbours) without a position "
                             f"reference, got {self.params.consensus!r}")
        psi = np.asarray(self.params.psi_d, dtype=float).ravel()
        if psi.size not in (1, n):
            raise ValueError(f"se3.psi_d: {psi.size} values for N={n} agents, expected 1 or {n}")
        self._psi = np.broadcast_to(psi, (n,)).copy()
        self._offsets = np.ascontiguousarray(offsets)
        rows, cols = np.nonzero(adj)
        self._indptr = np.zeros(n + 1, dtype=np.int64)
        np.add.at(self._indptr, rows + 1, 1)
        self._indptr = np.cumsum(self._indptr).astype(np.int64)
        self._indices = cols.astype(np.int64)  # np.nonzero is row-major: already grouped by row
        self._weights = adj[rows, cols].astype(float)
        self.formation = formation
        self.n = n
        self.period = None if self.params.period is None else float(self.params.period)
        self.signals = np.zeros((n, N_SIGNALS))
        self.signal_layout = dict(SIGNAL_LAYOUT)
        self.transmitted = np.zeros((n, len(self.loops)))
        self.kernel = se3_step
        self.kernel_args: tuple = ()
        self._state = SE3State.zeros(n)
        self._R = np.zeros((n, 3, 3))
        self._quat = np.zeros((n, 4))
        self._acc0 = np.zeros(3)

    # ---- interface -----------------------------------------------------------------------
    def reset(self, t: float, obs: Observation, airframe: Airframe, h: float) -> None:
        """Validate h, the period, the airframe and the observation; build the record (gains from
        m, J, g); clear the state; check that F and b₃d can be computed for every agent."""
        n, p = self.n, self.params
        if isinstance(h, bool) or not isinstance(h, Real) or not (math.isfinite(h) and h > 0):
            raise ValueError(f"se3.h: physics step must be a finite number > 0, got {h!r}")
        if not (isinstance(t, Real) and math.isfinite(t)):
            raise ValueError(f"se3.t: must be finite, got {t!r}")
        if self.period is not None:
            r = self.period / h
            if round(r) < 1 or abs(r - round(r)) > 1e-9 * max(1.0, r):
                raise ValueError(f"se3.period: {self.period!r} s is not a multiple of the physics step "
                                 f"h = {h!r} s")
        mass, inertia, g = self._check_airframe(airframe)
        obs = self._check_obs(obs)
        thr_p, thr_a = p.thresholds()
        mode = _TRIGGERS[p.trigger]

        def trig(threshold: float) -> TriggerRecord:
            z = np.zeros(n)
            return TriggerRecord.of(mode=mode, chi=z.copy(), sigma1=z.copy(), sigma2=np.ones(n), alpha=z.copy(),
                                 threshold=np.full(n, threshold))

        wx, zx = _per_axis(p.omega_x, n), _per_axis(p.zeta_x, n)
        wr, zr = _per_axis(p.omega_R, n), _per_axis(p.zeta_R, n)
        m3 = mass[:, None]
        rec = SE3Record(
            mass=mass, inertia=inertia, g=g,
            kx=m3 * wx ** 2, kv=2.0 * zx * m3 * wx, kR=inertia * wr ** 2, kW=2.0 * zr * inertia * wr,
            cpsi=np.cos(self._psi), spsi=np.sin(self._psi), offsets=self._offsets,
            indptr=self._indptr, indices=self._indices, weights=self._weights,
            consensus=float(p.consensus), a_min=A_MIN_REL * g,
            trigger_p=trig(thr_p), trigger_att=trig(thr_a),
        )
        # F must be computable at t0: ‖A/m‖ ≥ a_min for every agent (dry run on copies).
        S = SE3State.zeros(n)
        sig, tr = np.zeros_like(self.signals), np.zeros_like(self.transmitted)
        F, tau = np.zeros(n), np.zeros((n, 3))
        se3_step(0, float(t), obs.pos, obs.vel, obs.quat, obs.R, obs.euler, obs.omega, obs.leader_pos,
                 obs.leader_vel, obs.leader_acc, F, tau, sig, tr, rec, S)
        a = np.linalg.norm(sig[:, SIGNAL_LAYOUT["omega_p"]], axis=1)
        for i in range(n):
            if not a[i] >= rec.a_min:
                raise ValueError(f"se3.reset: agent {i}: desired force A/m = {a[i]:.3g} m/s² is (near) "
                                 f"zero at t0, the thrust F = A·(R e3) and its direction cannot be computed")
        bad = ~np.all(np.isfinite(sig), axis=1)
        if bad.any():
            raise ValueError(f"se3.reset: agent {int(np.argmax(bad))}: non-finite command at t0")
        for a_ in self._state:
            a_[...] = 0
        self._state.first[0] = 1
        self.signals[...] = 0.0
        self.transmitted[...] = 0.0
        self.kernel_args = (rec, self._state)

    def step(self, k: int, t: float, obs: Observation, thrust: np.ndarray, torque: np.ndarray) -> None:
        """One call via the compiled kernel; writes ``thrust (N,)`` [N] and ``torque (N,3)`` [N·m]."""
        if not self.kernel_args:
            raise RuntimeError("SE3Controller.step called before reset")
        R = obs.R
        if R is None:
            _rotation_from_euler(obs.euler, self._R)
            R = self._R
        quat = self._quat if obs.quat is None else obs.quat
        acc = self._acc0 if obs.leader_acc is None else obs.leader_acc
        se3_step(k, t, obs.pos, obs.vel, quat, R, obs.euler, obs.omega, obs.leader_pos, obs.leader_vel,
                 acc, thrust, torque, self.signals, self.transmitted, *self.kernel_args)

    def counts(self) -> dict[str, np.ndarray]:
        """Transmissions since reset per agent: ``{"p": (N,), "att": (N,)}``."""
        c = self._state.counts
        return {"p": c[0].copy(), "att": c[1].copy()}

    # ---- helpers -------------------------------------------------------------------------
    def _check_airframe(self, af: Airframe) -> tuple[np.ndarray, np.ndarray, float]:
        n = self.n
        if not isinstance(af, Airframe):
            raise ValueError(f"se3.airframe: expected an interface.Airframe, got {type(af).__name__}")
        g = af.gravity
        if isinstance(g, bool) or not isinstance(g, Real) or not (math.isfinite(g) and g > 0):
            raise ValueError(f"se3.airframe.gravity: must be a finite number > 0, got {g!r}")
        out = []
        for name, shape in (("mass", (n,)), ("inertia", (n, 3))):
            a = np.asarray(getattr(af, name), dtype=float)
            if a.shape != shape:
                raise ValueError(f"se3.airframe.{name}: shape {a.shape}, expected {shape}")
            bad = ~(np.isfinite(a) & (a > 0))
            if bad.any():
                idx = tuple(np.argwhere(bad)[0].tolist())
                raise ValueError(f"se3.airframe.{name}: agent {idx[0]}: must be finite and > 0, got {a[idx]!r}")
            out.append(np.ascontiguousarray(a))
        return out[0], out[1], float(g)

    def _check_obs(self, obs: Observation) -> Observation:
        """Shapes, finiteness, R orthonormal (computed from Euler if absent); returns float64 copies."""
        n = self.n
        shapes = {"pos": (n, 3), "vel": (n, 3), "euler": (n, 3), "omega": (n, 3), "leader_pos": (3,),
                  "leader_vel": (3,), "quat": (n, 4), "R": (n, 3, 3), "leader_acc": (3,)}
        vals = {}
        for name, shape in shapes.items():
            raw = getattr(obs, name)
            if raw is None and name in ("quat", "R", "leader_acc"):
                if name == "R":
                    raw = np.zeros((n, 3, 3))
                    _rotation_from_euler(np.ascontiguousarray(vals["euler"]), raw)
                else:
                    raw = np.zeros(shape)
            a = np.ascontiguousarray(raw, dtype=np.float64)
            if a.shape != shape:
                raise ValueError(f"se3.observation.{name}: shape {a.shape}, expected {shape}")
            if not np.all(np.isfinite(a)):
                idx = tuple(np.argwhere(~np.isfinite(a))[0].tolist())
                who = f"agent {idx[0]}" if len(shape) > 1 else f"component {idx[0]}"
                raise ValueError(f"se3.observation.{name}: {who}: non-finite value {a[idx]!r}")
            vals[name] = a
        R = vals["R"]
        err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
        det = np.linalg.det(R)
        for i in range(n):
            if not (err[i] < 1e-6 and det[i] > 0):
                raise ValueError(f"se3.observation.R: agent {i}: not a rotation matrix "
                                 f"(max |RᵀR − I| = {err[i]:.3g}, det = {det[i]:.3g})")
        return Observation(**vals)
