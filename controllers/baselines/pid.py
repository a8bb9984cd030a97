"""Cascaded PID formation controller (protocol v2), in the style of the Crazyflie firmware's PID
controller and gym-pybullet-drones' ``DSLPIDControl``. MuJoCo-free (numpy + numba).

Frames of controllers/README.md §1: z-up world, gravity −g e₃, thrust +F R e₃, ZYX Euler
Σ = (φ, θ, ψ), R body → world, body rates Ω. Every gain is **normalised by the plant**: the outer
gains are accelerations per metre (the force is m × that), the inner gains angular accelerations
(the torque is J × that), so the same :class:`PIDParams` fly a 1.4 kg airframe and a 27 g
Crazyflie. T below is the controller's own period (``params.period``, or the physics step h).

**Formation error** (agent i, offset χ_i, leader y₀, w = ``consensus`` ∈ [0, 1]; the same
definition as the SE(3) baseline, signs flipped to "reference minus state"):

    e_p,i = (1 − w)(y₀ + χ_i − p_i) − w Σ_j a_ij [(p_i − χ_i) − (p_j − χ_j)]
    e_v,i = (1 − w)(ẏ₀ − v_i)      − w Σ_j a_ij (v_i − v_j)

summed over the in-neighbours j of ``Formation.adjacency`` (a_ij > 0: i receives j; the diagonal
is ignored). w = 0 (default) is pure leader following (every agent observes y₀, ẏ₀, ÿ₀; the
pinning gains are not used). w = 1 is refused for an agent without in-neighbours.

**Outer loop** (per world axis; loop "p"):

    a_raw = ÿ₀ + k_d sat(k_p e_p / k_d, vel_max) + k_i I_p + k_d e_v + g e₃     I_p ≈ ∫ e_p dt
    a_d   = a_raw with a_z ← max(a_z, acc_z_min) and the horizontal part scaled down to
            ‖a_xy‖ ≤ a_z tan(tilt_max)                              (tilt cone, altitude first)

Unsaturated, the first term is k_p e_p: a_raw is the PID law ÿ₀ + k_p e_p + k_i I_p + k_d e_v + g e₃.
``vel_max`` limits the correction velocity k_p e_p / k_d that the P term asks for on top of ẏ₀
(the Crazyflie's position → velocity cascade, whose xyVelMax/zVelMax it mirrors): a large step
then approaches at ≤ vel_max instead of accelerating into an overshoot the tilt cone cannot
brake. The tilt limit is a cone on a_d itself (not separate clamps of φ_d and θ_d), so a
saturated demand keeps its vertical component and its horizontal direction. The position
trigger sends a_d → held u_p. From the held u_p, at every call:

    F   = clip(m u_p·(R e₃), 0, thrust_max)      projection on the *current* thrust axis (DSL),
                                                  not m‖u_p‖: while the attitude still lags,
                                                  only the demand's share along the actual
                                                  axis is produced (F = 0 upside down)
    φ_d, θ_d = eq. (52) on u_p (``extraction.extract1`` with G1 off: the cone already bounds
               the tilt, so (F/m)R(Σ_d)e₃ ∥ u_p exactly), ψ_d = ``psi_d``

**Inner loop** (loop "att"):

    e_Σ  = Σ_d − Σ  (yaw wrapped to (−π, π])
    Ω_d  = clip(H(Σ)⁻¹ (k_att ⊙ e_Σ), ±rate_max)      Euler-rate demand mapped to body rates
    α_d  = k_p,Ω e_Ω + k_i,Ω I_Ω − k_d,Ω ΔΩ/T        e_Ω = Ω_d − Ω; derivative on the measurement
    τ    = clip(J α_d + Ω × JΩ, ±torque_max)         gyroscopic term included (feedback-linearised)

The attitude trigger sends α_d (after the torque clip, expressed back as J⁻¹(τ − Ω × JΩ)) →
held u_Θ; τ = clip(J u_Θ + Ω × JΩ) with the current Ω. "time": every call transmits; "fixed":
when ‖ω − u‖₂ ≥ threshold (``trigger.trigger_stage``). The first call after reset transmits.

**Integrators and anti-wind-up** (both loops, forward Euler over T; the integral used at a call
is the one accumulated *before* it, updated after the output is known):

1. *clamp*: |k_i I| ≤ ``int_p_limit`` [m/s²] (position) and ≤ ``int_rate_limit`` [rad/s²] (rate),
   i.e. |I| ≤ limit/k_i per axis (I ≡ 0 where k_i = 0);
2. *conditional integration* (``conditional=True``, default): an axis does not integrate while
   its output saturates and the error would push further into saturation — any axis: its
   correction velocity is clipped at vel_max; x, y: the tilt cone is active and e_p,c has the
   sign of a_raw,c; z: m a_d·(R e₃) ≥ thrust_max with e_z > 0, or ≤ 0 (or a_raw,z < acc_z_min)
   with e_z < 0; rate axis c: the unclipped torque exceeds ±torque_max,c with e_Ω,c of the same
   sign. Saturation is judged on the continuous command of this call (before the trigger).

**Guards**: no NaN for finite inputs (a_z ≥ acc_z_min > 0; the only divisions are by k_d > 0,
J > 0, T > 0 and by ‖a_xy‖ where it exceeds a_z tan(tilt_max) > 0); if an input is non-finite,
the agent's thrust and torque are 0 and its non-finite signals and state are zeroed (the next
finite call recovers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real
from typing import NamedTuple

import numpy as np
from numba import njit

from quavmj.controllers.extraction import extract1
from quavmj.controllers.interface import Airframe, Formation, Observation
from quavmj.controllers.records import TriggerRecord
from quavmj.controllers.trigger import MODE_FIXED, MODE_TIME, trigger_stage

__all__ = ["PIDParams", "PIDController", "PIDGains", "PIDState", "pid_step", "SIGNAL_LAYOUT",
           "N_SIGNALS"]

_SIGNALS = (
    ("e_p", 3), ("e_v", 3), ("int_p", 3), ("acc_des", 3), ("acc_cmd", 3), ("euler_des", 3),
    ("e_att", 3), ("rate_des", 3), ("e_rate", 3), ("int_rate", 3), ("alpha_des", 3),
    ("alpha_cmd", 3), ("thrust_cmd", 1), ("sat_p", 3), ("sat_rate", 3),
    ("trigger_p", 1), ("trig_err_p", 1), ("trig_thr_p", 1), ("count_p", 1),
    ("trigger_att", 1), ("trig_err_att", 1), ("trig_thr_att", 1), ("count_att", 1),
)  # fmt: skip


def _layout() -> tuple[dict[str, slice], int]:
    out, c = {}, 0
    for name, w in _SIGNALS:
        out[name] = slice(c, c + w)
        c += w
    return out, c


#: name → columns of ``signals``. e_p, e_v: the (mixed) errors fed back [m], [m/s]; int_p: I_p
#: used at this call [m s]; acc_des: a_d after the tilt cone (continuous) [m/s²]; acc_cmd: the
#: held u_p [m/s²]; euler_des: Σ_d [rad]; e_att: Σ_d − Σ (yaw wrapped) [rad]; rate_des: Ω_d
#: [rad/s]; e_rate: Ω_d − Ω [rad/s]; int_rate: I_Ω used at this call [rad]; alpha_des: α_d after
#: the torque clip (continuous) [rad/s²]; alpha_cmd: the held u_Θ [rad/s²]; thrust_cmd: F [N];
#: sat_p, sat_rate: 1 where that axis's integrator was frozen (conditional integration);
#: trigger_*, trig_err_*, trig_thr_*, count_*: the columns of ``trigger.trigger_stage``.
SIGNAL_LAYOUT, N_SIGNALS = _layout()
_c = {k: v.start for k, v in SIGNAL_LAYOUT.items()}
C_EP, C_EV, C_IP, C_AD, C_AC, C_SD = (_c[k] for k in ("e_p", "e_v", "int_p", "acc_des", "acc_cmd",
                                                      "euler_des"))
C_EA, C_RD, C_ER, C_IR, C_WD, C_WC = (_c[k] for k in ("e_att", "rate_des", "e_rate", "int_rate",
                                                      "alpha_des", "alpha_cmd"))
C_F, C_SP, C_SR = _c["thrust_cmd"], _c["sat_p"], _c["sat_rate"]
C_TP, C_TEP, C_THP, C_NP = _c["trigger_p"], _c["trig_err_p"], _c["trig_thr_p"], _c["count_p"]
C_TA, C_TEA, C_THA, C_NA = _c["trigger_att"], _c["trig_err_att"], _c["trig_thr_att"], _c["count_att"]

_TRIGGERS = {"time": MODE_TIME, "fixed": MODE_FIXED}

# ---- parameters ----------------------------------------------------------------------------

Num = float | tuple[float, ...]

#: Fields given per world/body axis (scalar, (3,) or (N,3)) and their bound: (name, op, bound).
_AXIS_FIELDS = (
    ("kp", ">=", 0.0), ("ki", ">=", 0.0), ("kd", ">=", 0.0), ("vel_max", ">", 0.0), ("int_p_limit", ">=", 0.0),
    ("k_att", ">", 0.0), ("rate_max", ">", 0.0), ("kp_rate", ">", 0.0), ("ki_rate", ">=", 0.0),
    ("kd_rate", ">=", 0.0), ("int_rate_limit", ">=", 0.0),
)
#: Fields that may be +inf (the limit is off).
_MAY_BE_INF = ("vel_max",)
#: Fields given per agent (scalar or (N,)).
_AGENT_FIELDS = (("psi_d", None, None), ("tilt_max", ">", 0.0), ("acc_z_min", ">", 0.0))


def _fail(name: str, what: str, value) -> None:
    """ValueError "pid.<field>: <what>, got <value>" on one line (arrays as lists, long values cut)."""
    text = repr(value.tolist()) if isinstance(value, np.ndarray) else repr(value)
    text = " ".join(text.split())
    raise ValueError(f"pid.{name}: {what}, got {text if len(text) <= 80 else text[:77] + '...'}")


def _fmt(v) -> str:
    """A number as the user would write it (−1 rather than −1.0)."""
    v = float(v)
    return repr(int(v)) if v.is_integer() and abs(v) < 1e15 else repr(v)


def _check_bound(name: str, a: np.ndarray, op: str | None, bound: float | None) -> None:
    ok = np.isfinite(a) | ((a == np.inf) if name in _MAY_BE_INF else False)
    if not np.all(ok):
        raise ValueError(f"pid.{name}: must be finite, got {_fmt(a[~ok].ravel()[0])}")
    if op is None:
        return
    bad = ~(a >= bound) if op == ">=" else ~(a > bound)
    if bad.any():
        sym = "≥" if op == ">=" else ">"
        raise ValueError(f"pid.{name}: must be {sym} {_fmt(bound)}, got {_fmt(a[bad].ravel()[0])}")


def _numeric(name: str, value) -> np.ndarray:
    if isinstance(value, (bool, str)) or value is None:
        _fail(name, "must be a number or a sequence of numbers", value)
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        _fail(name, "must be a number or a sequence of numbers", value)
    return a


def _real(name: str, value, *, gt: float | None = None, ge: float | None = None,
          le: float | None = None, lt: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        _fail(name, "must be a real number", value)
    v = float(value)
    if not math.isfinite(v):
        _fail(name, "must be finite", value)
    for bound, ok, sym in ((gt, lambda b: v > b, ">"), (ge, lambda b: v >= b, "≥"),
                           (le, lambda b: v <= b, "≤"), (lt, lambda b: v < b, "<")):
        if bound is not None and not ok(bound):
            raise ValueError(f"pid.{name}: must be {sym} {bound:g}, got {_fmt(v)}")
    return v


@dataclass(frozen=True)
class PIDParams:
    """Gains, limits and switches of :class:`PIDController` (module docstring); SI units.

    Per-axis fields (the first group) are a scalar, a ``(3,)`` sequence (x, y, z or roll, pitch,
    yaw) or an ``(N, 3)`` nested sequence; per-agent fields a scalar or an ``(N,)`` sequence.
    Defaults: the position loop's characteristic polynomial is (s + 5)³ in x, y and z
    (k_p = 3ω², k_i = ω³, k_d = 3ω with ω = 5 rad/s), the attitude loop 25 rad/s, the rate loop
    60 rad/s (PI, zero at 1.7 rad/s): they fly the 1.4 kg airframe of the paper and a 27 g
    Crazyflie alike, every physics step (1 ms) or every 10 ms.

    Attributes:
        kp: position gain k_p [m/s² per m = 1/s²], per world axis.
        ki: position integral gain k_i [1/s³], per world axis (0 disables the integrator).
        kd: velocity gain k_d [1/s], per world axis.
        vel_max: limit of the correction velocity |k_p e_p / k_d| [m/s] relative to ẏ₀, per world
            axis (inf: off; ignored where k_d = 0).
        int_p_limit: clamp of the integral term |k_i I_p| [m/s²], per world axis.
        k_att: attitude gain [1/s]: desired Euler rate per rad of attitude error, per axis.
        rate_max: body-rate demand limit |Ω_d| [rad/s], per body axis.
        kp_rate: rate gain [1/s]: angular acceleration per rad/s of rate error, per body axis.
        ki_rate: rate integral gain [1/s²], per body axis.
        kd_rate: rate derivative gain [-] (on the measured Ω, backward difference over T).
        int_rate_limit: clamp of the rate integral term |k_i,Ω I_Ω| [rad/s²], per body axis.
        psi_d: desired yaw ψ_d [rad], per agent.
        tilt_max: cone limit of the thrust-axis tilt [rad] in (0, π/2), per agent (default
            0.9·π/6: 10 % inside the paper's |φ|, |θ| < π/6 constraint).
        acc_z_min: floor of the vertical acceleration demand a_z [m/s²] > 0, per agent.
        consensus: weight w ∈ [0, 1] of the neighbour (consensus) error; 0 = leader following.
        conditional: conditional integration (anti-wind-up 2 of the module docstring); the
            clamp (1) always acts.
        period: control period [s], a multiple of the physics step; None = every physics step.
        trigger: "time" (every call transmits) or "fixed" (threshold on ‖ω − u‖₂).
        threshold: fixed-trigger thresholds (position loop on a_d [m/s²], attitude loop on α_d
            [rad/s²]); a scalar applies to both loops.
    """

    kp: Num = 75.0
    ki: Num = 125.0
    kd: Num = 15.0
    vel_max: Num = 2.0
    int_p_limit: Num = 4.0
    k_att: Num = 25.0
    rate_max: Num = (10.0, 10.0, 5.0)
    kp_rate: Num = 60.0
    ki_rate: Num = 100.0
    kd_rate: Num = 0.0
    int_rate_limit: Num = 50.0
    psi_d: Num = 0.0
    tilt_max: Num = 0.9 * math.pi / 6
    acc_z_min: Num = 1.0
    consensus: float = 0.0
    conditional: bool = True
    period: float | None = None
    trigger: str = "time"
    threshold: float | tuple[float, float] = (0.05, 2.0)

    def __post_init__(self) -> None:
        for name, op, bound in _AXIS_FIELDS:
            a = _numeric(name, getattr(self, name))
            if a.ndim > 2 or (a.ndim >= 1 and a.shape[-1] != 3):
                _fail(name, "must be a scalar, (3,) per axis or (N, 3)", getattr(self, name))
            _check_bound(name, a, op, bound)
        for name, op, bound in _AGENT_FIELDS:
            a = _numeric(name, getattr(self, name))
            if a.ndim > 1:
                _fail(name, "must be a scalar or (N,) per agent", getattr(self, name))
            _check_bound(name, a, op, bound)
        tilt = _numeric("tilt_max", self.tilt_max)
        if np.any(tilt >= math.pi / 2):
            raise ValueError(f"pid.tilt_max: must be < π/2, got {_fmt(tilt[tilt >= math.pi / 2].ravel()[0])}")
        _real("consensus", self.consensus, ge=0.0, le=1.0)
        if not isinstance(self.conditional, (bool, np.bool_)):
            _fail("conditional", "must be True or False", self.conditional)
        if self.period is not None:
            _real("period", self.period, gt=0.0)
        if not isinstance(self.trigger, str) or self.trigger not in _TRIGGERS:
            _fail("trigger", f"must be one of {sorted(_TRIGGERS)}", self.trigger)
        thr = self.threshold
        if isinstance(thr, (tuple, list, np.ndarray)):
            if len(thr) != 2:
                _fail("threshold", "must be a scalar or a pair (position, attitude)", thr)
            for j, v in enumerate(thr):
                _real(f"threshold[{j}]", v, gt=0.0)
        else:
            _real("threshold", thr, gt=0.0)

    def thresholds(self) -> tuple[float, float]:
        """(position loop [m/s²], attitude loop [rad/s²])."""
        t = self.threshold
        if isinstance(t, (tuple, list, np.ndarray)):
            return float(t[0]), float(t[1])
        return float(t), float(t)


# ---- compiled records and kernel -----------------------------------------------------------

class PIDGains(NamedTuple):
    """Per-agent gains and limits the kernel reads, built in ``reset`` (airframe, period)."""

    dt: float  # s, the controller period T (integrators, rate derivative)
    g: float  # m/s²
    conditional: int  # 1: conditional integration on
    consensus: float  # w
    mass: np.ndarray  # (N,) kg
    inertia: np.ndarray  # (N,3) kg m², diag J
    thrust_max: np.ndarray  # (N,) N
    torque_max: np.ndarray  # (N,3) N m
    kp: np.ndarray  # (N,3) 1/s²
    ki: np.ndarray  # (N,3) 1/s³
    kd: np.ndarray  # (N,3) 1/s
    vel_max: np.ndarray  # (N,3) m/s, clip of the correction velocity k_p e_p / k_d (inf: off)
    ip_max: np.ndarray  # (N,3) m s, |I_p| clamp (= int_p_limit/k_i; 0 where k_i = 0)
    tan_tilt: np.ndarray  # (N,) tan(tilt_max)
    az_min: np.ndarray  # (N,) m/s²
    cpsi: np.ndarray  # (N,) cos ψ_d
    spsi: np.ndarray  # (N,) sin ψ_d
    psi_d: np.ndarray  # (N,) rad
    k_att: np.ndarray  # (N,3) 1/s
    rate_max: np.ndarray  # (N,3) rad/s
    kp_rate: np.ndarray  # (N,3) 1/s
    ki_rate: np.ndarray  # (N,3) 1/s²
    kd_rate: np.ndarray  # (N,3) -
    ir_max: np.ndarray  # (N,3) rad, |I_Ω| clamp
    offsets: np.ndarray  # (N,3) m, χ_i
    indptr: np.ndarray  # (N+1,) int64, CSR in-neighbour lists of the adjacency
    indices: np.ndarray  # (E,) int64
    weights: np.ndarray  # (E,) a_ij
    trigger_p: TriggerRecord
    trigger_att: TriggerRecord


class PIDState(NamedTuple):
    """Mutable state, preallocated: integrators, held commands, Ω of the last call, counts."""

    int_p: np.ndarray  # (N,3) m s, I_p
    int_r: np.ndarray  # (N,3) rad, I_Ω
    u_p: np.ndarray  # (N,3) m/s², held a_d
    u_a: np.ndarray  # (N,3) rad/s², held α_d
    omega_prev: np.ndarray  # (N,3) rad/s
    counts: np.ndarray  # (2,N) int64: transmissions of the position and the attitude loop
    first: np.ndarray  # (1,) int64: 1 until the first call after reset

    @classmethod
    def zeros(cls, n: int) -> PIDState:
        return cls(np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)),
                   np.zeros((n, 3)), np.zeros((2, n), dtype=np.int64), np.ones(1, dtype=np.int64))


@njit(cache=True, inline="always")
def pid_position_law(R, pos, vel, leader_pos, leader_vel, leader_acc, P, S, signals):
    """Outer loop for every agent: e_p, e_v (formation form), a_raw, the tilt cone → a_d
    (acc_des), then the integrator update with the clamp and conditional integration."""
    kp, ki, kd, ipm, tan_tilt, az_min, vmax = P.kp, P.ki, P.kd, P.ip_max, P.tan_tilt, P.az_min, P.vel_max
    mass, fmax, off, indptr, indices, weights = P.mass, P.thrust_max, P.offsets, P.indptr, P.indices, P.weights
    w, g, dt, cond = P.consensus, P.g, P.dt, P.conditional
    I = S.int_p
    for i in range(pos.shape[0]):
        e0 = e1 = e2 = 0.0
        a0 = a1 = a2 = 0.0
        v0 = v1 = v2 = False
        for c in range(3):
            qi = pos[i, c] - off[i, c]
            e = leader_pos[c] - qi
            ev = leader_vel[c] - vel[i, c]
            if w > 0.0:
                cx = 0.0
                cv = 0.0
                for ed in range(indptr[i], indptr[i + 1]):
                    j = indices[ed]
                    cx += weights[ed] * (qi - (pos[j, c] - off[j, c]))
                    cv += weights[ed] * (vel[i, c] - vel[j, c])
                e = (1.0 - w) * e - w * cx
                ev = (1.0 - w) * ev - w * cv
            # k_p e_p = k_d v_c with the correction velocity v_c clipped to ±vel_max
            pe = kp[i, c] * e
            clip = False
            if kd[i, c] > 0.0:
                vc = pe / kd[i, c]
                vm = vmax[i, c]
                if vc > vm or vc < -vm:
                    clip = True
                    pe = kd[i, c] * (vm if vc > vm else -vm)
            a = leader_acc[c] + pe + ki[i, c] * I[i, c] + kd[i, c] * ev
            signals[i, C_EP + c] = e
            signals[i, C_EV + c] = ev
            signals[i, C_IP + c] = I[i, c]
            if c == 0:
                e0, a0, v0 = e, a, clip
            elif c == 1:
                e1, a1, v1 = e, a, clip
            else:
                e2, a2, v2 = e, a + g, clip
        # tilt cone: a_z ≥ acc_z_min, ‖a_xy‖ ≤ a_z tan(tilt_max)
        low = a2 < az_min[i]
        az = az_min[i] if low else a2
        hn = math.sqrt(a0 * a0 + a1 * a1)
        hmax = az * tan_tilt[i]
        cone = hn > hmax
        s = hmax / hn if cone else 1.0
        d0, d1 = a0 * s, a1 * s
        signals[i, C_AD] = d0
        signals[i, C_AD + 1] = d1
        signals[i, C_AD + 2] = az
        # thrust the continuous demand would need along the current axis
        fc = mass[i] * (d0 * R[i, 0, 2] + d1 * R[i, 1, 2] + az * R[i, 2, 2])
        f0 = cond != 0 and (v0 or (cone and e0 * a0 > 0.0))
        f1 = cond != 0 and (v1 or (cone and e1 * a1 > 0.0))
        f2 = cond != 0 and (v2 or (fc >= fmax[i] and e2 > 0.0) or ((fc <= 0.0 or low) and e2 < 0.0))
        for c in range(3):
            frozen = f0 if c == 0 else (f1 if c == 1 else f2)
            ec = e0 if c == 0 else (e1 if c == 1 else e2)
            if not frozen:
                v = I[i, c] + dt * ec
                lim = ipm[i, c]
                I[i, c] = lim if v > lim else (-lim if v < -lim else v)
            signals[i, C_SP + c] = 1.0 if frozen else 0.0


@njit(cache=True, inline="always")
def pid_attitude_law(first, R, euler, omega, P, S, thrust, signals):
    """Inner loop for every agent from the held u_p: F (projection, clipped), Σ_d (52), e_Σ,
    Ω_d = clip(H⁻¹ k_att e_Σ), rate PID → α_d with the torque clip (alpha_des), then the rate
    integrator update with the clamp and conditional integration. Writes F into ``thrust``."""
    mass, fmax, J, tmax, cpsi, spsi, psi_d = P.mass, P.thrust_max, P.inertia, P.torque_max, P.cpsi, P.spsi, P.psi_d
    az_min, k_att, rmax, kpr, kir, kdr, irm = P.az_min, P.k_att, P.rate_max, P.kp_rate, P.ki_rate, P.kd_rate, P.ir_max
    dt, cond = P.dt, P.conditional
    u_p, I, wprev = S.u_p, S.int_r, S.omega_prev
    for i in range(euler.shape[0]):
        u0, u1, u2 = u_p[i, 0], u_p[i, 1], u_p[i, 2]
        F = mass[i] * (u0 * R[i, 0, 2] + u1 * R[i, 1, 2] + u2 * R[i, 2, 2])
        F = 0.0 if F < 0.0 else (fmax[i] if F > fmax[i] else F)
        thrust[i] = F
        signals[i, C_F] = F
        _, phi_d, theta_d = extract1(u0, u1, u2, cpsi[i], spsi[i], mass[i], az_min[i], 1.0, 0)
        # e_Σ = Σ_d − Σ, yaw wrapped to (−π, π]
        es0 = phi_d - euler[i, 0]
        es1 = theta_d - euler[i, 1]
        es2 = psi_d[i] - euler[i, 2]
        es2 = math.pi - ((math.pi - es2) % (2.0 * math.pi))
        signals[i, C_SD] = phi_d
        signals[i, C_SD + 1] = theta_d
        signals[i, C_SD + 2] = psi_d[i]
        signals[i, C_EA] = es0
        signals[i, C_EA + 1] = es1
        signals[i, C_EA + 2] = es2
        # Ω_d = H(Σ)⁻¹ (k_att ⊙ e_Σ), clipped per body axis
        cf, sf = math.cos(euler[i, 0]), math.sin(euler[i, 0])
        ct, st = math.cos(euler[i, 1]), math.sin(euler[i, 1])
        s0, s1, s2 = k_att[i, 0] * es0, k_att[i, 1] * es1, k_att[i, 2] * es2
        r0 = s0 - st * s2
        r1 = cf * s1 + sf * ct * s2
        r2 = -sf * s1 + cf * ct * s2
        w0, w1, w2 = omega[i, 0], omega[i, 1], omega[i, 2]
        j0, j1, j2 = J[i, 0], J[i, 1], J[i, 2]
        # Ω × JΩ
        g0 = w1 * (j2 * w2) - w2 * (j1 * w1)
        g1 = w2 * (j0 * w0) - w0 * (j2 * w2)
        g2 = w0 * (j1 * w1) - w1 * (j0 * w0)
        for c in range(3):
            rd = r0 if c == 0 else (r1 if c == 1 else r2)
            rm = rmax[i, c]
            rd = rm if rd > rm else (-rm if rd < -rm else rd)
            er = rd - omega[i, c]
            dw = 0.0 if first else (omega[i, c] - wprev[i, c]) / dt
            a = kpr[i, c] * er + kir[i, c] * I[i, c] - kdr[i, c] * dw
            gc = g0 if c == 0 else (g1 if c == 1 else g2)
            jc = j0 if c == 0 else (j1 if c == 1 else j2)
            tau = jc * a + gc
            tm = tmax[i, c]
            hi, lo = tau > tm, tau < -tm
            tau = tm if hi else (-tm if lo else tau)
            signals[i, C_RD + c] = rd
            signals[i, C_ER + c] = er
            signals[i, C_IR + c] = I[i, c]
            signals[i, C_WD + c] = (tau - gc) / jc
            frozen = cond != 0 and ((hi and er > 0.0) or (lo and er < 0.0))
            if not frozen:
                v = I[i, c] + dt * er
                lim = irm[i, c]
                I[i, c] = lim if v > lim else (-lim if v < -lim else v)
            signals[i, C_SR + c] = 1.0 if frozen else 0.0
            wprev[i, c] = omega[i, c]


@njit(cache=True)
def _sanitize(i, thrust, torque, signals, S):
    """Agent i had a non-finite input: motors off, non-finite signals and state zeroed."""
    thrust[i] = 0.0
    for c in range(3):
        torque[i, c] = 0.0
    for c in range(signals.shape[1]):
        if not math.isfinite(signals[i, c]):
            signals[i, c] = 0.0
    for a in (S.int_p, S.int_r, S.u_p, S.u_a, S.omega_prev):
        for c in range(3):
            if not math.isfinite(a[i, c]):
                a[i, c] = 0.0


@njit(cache=True)
def pid_step(k, t, pos, vel, quat, R, euler, omega, leader_pos, leader_vel, leader_acc,
             thrust, torque, signals, transmitted, P, S):
    """One call of the cascaded PID formation controller for all agents (protocol v2 kernel).

    Outer loop → position trigger (a_d → u_p) → thrust, Σ_d and inner loop from u_p → attitude
    trigger (α_d → u_Θ) → τ = clip(J u_Θ + Ω × JΩ). ``P``: :class:`PIDGains`; ``S``:
    :class:`PIDState` (mutated). ``quat``, ``k`` and ``t`` are not used (the first call after
    reset is ``S.first``); R gives the thrust axis, the Euler angles the attitude error.
    """
    first = S.first[0] != 0
    J, tmax, u_p, u_a, counts = P.inertia, P.torque_max, S.u_p, S.u_a, S.counts
    pid_position_law(R, pos, vel, leader_pos, leader_vel, leader_acc, P, S, signals)
    trigger_stage(first, P.trigger_p, signals, C_EP, C_AD, u_p, counts[0], C_TP, C_TEP, C_THP, C_NP)
    pid_attitude_law(first, R, euler, omega, P, S, thrust, signals)
    trigger_stage(first, P.trigger_att, signals, C_ER, C_WD, u_a, counts[1], C_TA, C_TEA, C_THA, C_NA)
    for i in range(pos.shape[0]):
        w0, w1, w2 = omega[i, 0], omega[i, 1], omega[i, 2]
        j0, j1, j2 = J[i, 0], J[i, 1], J[i, 2]
        g0 = w1 * (j2 * w2) - w2 * (j1 * w1)
        g1 = w2 * (j0 * w0) - w0 * (j2 * w2)
        g2 = w0 * (j1 * w1) - w1 * (j0 * w0)
        ok = math.isfinite(thrust[i])
        for c in range(3):
            gc = g0 if c == 0 else (g1 if c == 1 else g2)
            tau = J[i, c] * u_a[i, c] + gc
            tm = tmax[i, c]
            tau = tm if tau > tm else (-tm if tau < -tm else tau)
            torque[i, c] = tau
            ok = ok and math.isfinite(tau)
            signals[i, C_AC + c] = u_p[i, c]
            signals[i, C_WC + c] = u_a[i, c]
        if not ok:
            _sanitize(i, thrust, torque, signals, S)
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

def _per_axis(name: str, value, n: int) -> np.ndarray:
    """A per-axis field as (N,3): scalar, (3,) or (N,3)."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 2 and a.shape != (n, 3):
        raise ValueError(f"pid.{name}: shape {a.shape} for N={n} agents, expected (3,) or ({n}, 3)")
    return np.ascontiguousarray(np.broadcast_to(a, (n, 3)), dtype=float)


def _per_agent(name: str, value, n: int) -> np.ndarray:
    """A per-agent field as (N,): scalar or (N,)."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 1 and a.shape != (n,):
        raise ValueError(f"pid.{name}: {a.shape[0]} values for N={n} agents, expected 1 or {n}")
    return np.ascontiguousarray(np.broadcast_to(a, (n,)), dtype=float)


class PIDController:
    """Cascaded PID formation controller (protocol v2; module docstring for the laws).

    Args:
        params: gains, limits and switches (:class:`PIDParams`; defaults if None).
        formation: offsets χ_i and the leader graph (required; ``n`` = number of offsets).

    ``kernel`` is :func:`pid_step`; ``kernel_args = (PIDGains, PIDState)``, built by ``reset``
    (empty before). ``loops = ("p", "att")``.
    """

    Params = PIDParams  # the scenario's [controller] keys when kind = "pid"
    loops = ("p", "att")

    def __init__(self, params: PIDParams | None = None, formation: Formation | None = None) -> None:
        self.params = params if params is not None else PIDParams()
        if not isinstance(self.params, PIDParams):
            raise ValueError(f"pid.params: expected PIDParams, got {type(self.params).__name__}")
        if formation is None:
            raise ValueError("pid.formation: required (offsets, adjacency, pinning), got None")
        offsets = np.asarray(formation.offsets, dtype=float)
        if offsets.ndim != 2 or offsets.shape[1] != 3 or offsets.shape[0] < 1:
            raise ValueError(f"pid.formation.offsets: shape {offsets.shape}, expected (N, 3)")
        if not np.all(np.isfinite(offsets)):
            i = int(np.argwhere(~np.isfinite(offsets))[0][0])
            raise ValueError(f"pid.formation.offsets: agent {i}: must be finite, got {offsets[i].tolist()!r}")
        n = offsets.shape[0]
        adj = np.asarray(formation.adjacency, dtype=float)
        if adj.shape != (n, n):
            raise ValueError(f"pid.formation.adjacency: shape {adj.shape}, expected ({n}, {n})")
        if not (np.all(np.isfinite(adj)) and np.all(adj >= 0)):
            i, j = np.argwhere(~(np.isfinite(adj) & (adj >= 0)))[0]
            raise ValueError(f"pid.formation.adjacency: a[{i},{j}] must be finite and ≥ 0, got {float(adj[i, j])!r}")
        adj = adj.copy()
        np.fill_diagonal(adj, 0.0)
        p = self.params
        if p.consensus == 1.0 and np.any(adj.sum(axis=1) == 0):
            i = int(np.argmax(adj.sum(axis=1) == 0))
            raise ValueError(f"pid.consensus: 1 leaves agent {i} (no in-neighbours) without a position "
                             f"reference, got {p.consensus!r}")
        self._axis = {name: _per_axis(name, getattr(p, name), n) for name, _, _ in _AXIS_FIELDS}
        self._agent = {name: _per_agent(name, getattr(p, name), n) for name, _, _ in _AGENT_FIELDS}
        rows, cols = np.nonzero(adj)
        counts = np.bincount(rows, minlength=n)
        self._indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self._indices = cols.astype(np.int64)  # np.nonzero is row-major: grouped by row
        self._weights = adj[rows, cols].astype(float)
        self._offsets = np.ascontiguousarray(offsets)
        self.formation = formation
        self.n = n
        self.period = None if p.period is None else float(p.period)
        self.signals = np.zeros((n, N_SIGNALS))
        self.signal_layout = dict(SIGNAL_LAYOUT)
        self.transmitted = np.zeros((n, len(self.loops)))
        self.kernel = pid_step
        self.kernel_args: tuple = ()
        self._state = PIDState.zeros(n)
        self._R = np.zeros((n, 3, 3))
        self._quat = np.zeros((n, 4))
        self._acc0 = np.zeros(3)

    # ---- interface -----------------------------------------------------------------------
    def reset(self, t: float, obs: Observation, airframe: Airframe, h: float) -> None:
        """Validate h, the period, the airframe and the observation; build the gains record (the
        controller period T = ``period`` or h); clear the integrators and the held commands."""
        n, p = self.n, self.params
        if isinstance(h, bool) or not isinstance(h, Real) or not (math.isfinite(h) and h > 0):
            raise ValueError(f"pid.h: physics step must be a finite number > 0, got {h!r}")
        if isinstance(t, bool) or not (isinstance(t, Real) and math.isfinite(t)):
            raise ValueError(f"pid.t: must be a finite number, got {t!r}")
        dt = float(h)
        if self.period is not None:
            r = self.period / h
            if round(r) < 1 or abs(r - round(r)) > 1e-9 * max(1.0, r):
                raise ValueError(f"pid.period: must be a multiple of the physics step h = {h!r} s, "
                                 f"got {self.period!r}")
            dt = self.period
        mass, inertia, fmax, tmax, g = self._check_airframe(airframe)
        self._check_obs(obs)
        ax, ag = self._axis, self._agent
        bad = ax["kp_rate"] * dt >= 2.0
        if bad.any():
            v = ax["kp_rate"][bad][0]
            raise ValueError(f"pid.kp_rate: kp_rate·T must be < 2 (the rate loop is unstable at T = {dt:g} s), "
                             f"got {v:g}")
        hover = mass * g
        if np.any(fmax <= hover):
            i = int(np.argmax(fmax <= hover))
            raise ValueError(f"pid.airframe.thrust_max: agent {i}: must exceed m g = {hover[i]:.4g} N to "
                             f"hover, got {float(fmax[i])!r}")

        thr_p, thr_a = p.thresholds()
        mode = _TRIGGERS[p.trigger]

        def trig(threshold: float) -> TriggerRecord:
            z = np.zeros(n)
            return TriggerRecord.of(mode=mode, chi=z.copy(), sigma1=z.copy(), sigma2=np.ones(n),
                                 alpha=z.copy(), threshold=np.full(n, threshold))

        def limit(term: np.ndarray, gain: np.ndarray) -> np.ndarray:
            out = np.zeros_like(term)
            np.divide(term, gain, out=out, where=gain > 0)
            return out

        psi = ag["psi_d"]
        self.kernel_args = (PIDGains(
            dt=dt, g=g, conditional=int(bool(p.conditional)), consensus=float(p.consensus),
            mass=mass, inertia=inertia, thrust_max=fmax, torque_max=tmax,
            kp=ax["kp"], ki=ax["ki"], kd=ax["kd"], vel_max=ax["vel_max"], ip_max=limit(ax["int_p_limit"], ax["ki"]),
            tan_tilt=np.tan(ag["tilt_max"]), az_min=ag["acc_z_min"],
            cpsi=np.cos(psi), spsi=np.sin(psi), psi_d=psi.copy(),
            k_att=ax["k_att"], rate_max=ax["rate_max"], kp_rate=ax["kp_rate"], ki_rate=ax["ki_rate"],
            kd_rate=ax["kd_rate"], ir_max=limit(ax["int_rate_limit"], ax["ki_rate"]),
            offsets=self._offsets, indptr=self._indptr, indices=self._indices, weights=self._weights,
            trigger_p=trig(thr_p), trigger_att=trig(thr_a),
        ), self._state)
        for a in self._state:
            a[...] = 0
        self._state.first[0] = 1
        self.signals[...] = 0.0
        self.transmitted[...] = 0.0

    def step(self, k: int, t: float, obs: Observation, thrust: np.ndarray, torque: np.ndarray) -> None:
        """One call via the compiled kernel; writes ``thrust (N,)`` [N] and ``torque (N,3)`` [N·m]."""
        if not self.kernel_args:
            raise RuntimeError("PIDController.step called before reset")
        R = obs.R
        if R is None:
            _rotation_from_euler(obs.euler, self._R)
            R = self._R
        quat = self._quat if obs.quat is None else obs.quat
        acc = self._acc0 if obs.leader_acc is None else obs.leader_acc
        pid_step(k, t, obs.pos, obs.vel, quat, R, obs.euler, obs.omega, obs.leader_pos, obs.leader_vel,
                 acc, thrust, torque, self.signals, self.transmitted, *self.kernel_args)

    def counts(self) -> dict[str, np.ndarray]:
        """Transmissions since reset per agent: ``{"p": (N,), "att": (N,)}``."""
        c = self._state.counts
        return {"p": c[0].copy(), "att": c[1].copy()}

    # ---- helpers -------------------------------------------------------------------------
    def _check_airframe(self, af: Airframe):
        n = self.n
        if not isinstance(af, Airframe):
            raise ValueError(f"pid.airframe: expected an interface.Airframe, got {type(af).__name__}")
        g = af.gravity
        if isinstance(g, bool) or not isinstance(g, Real) or not (math.isfinite(g) and g > 0):
            raise ValueError(f"pid.airframe.gravity: must be a finite number > 0, got {g!r}")
        out = []
        for name, shape in (("mass", (n,)), ("inertia", (n, 3)), ("thrust_max", (n,)), ("torque_max", (n, 3))):
            a = np.asarray(getattr(af, name), dtype=float)
            if a.shape != shape:
                raise ValueError(f"pid.airframe.{name}: shape {a.shape}, expected {shape}")
            bad = ~(np.isfinite(a) & (a > 0))
            if bad.any():
                idx = tuple(np.argwhere(bad)[0].tolist())
                raise ValueError(f"pid.airframe.{name}: agent {idx[0]}: must be finite and > 0, got {float(a[idx])!r}")
            out.append(np.ascontiguousarray(a))
        return (*out, float(g))

    def _check_obs(self, obs: Observation) -> None:
        """Shapes and finiteness of the fields present (quat, R, leader_acc may be None)."""
        n = self.n
        shapes = {"pos": (n, 3), "vel": (n, 3), "euler": (n, 3), "omega": (n, 3), "leader_pos": (3,),
                  "leader_vel": (3,), "quat": (n, 4), "R": (n, 3, 3), "leader_acc": (3,)}
        for name, shape in shapes.items():
            raw = getattr(obs, name)
            if raw is None and name in ("quat", "R", "leader_acc"):
                continue
            a = np.asarray(raw, dtype=np.float64)
            if a.shape != shape:
                raise ValueError(f"pid.observation.{name}: shape {a.shape}, expected {shape}")
            if not np.all(np.isfinite(a)):
                idx = tuple(np.argwhere(~np.isfinite(a))[0].tolist())
                who = f"agent {idx[0]}" if len(shape) > 1 else f"component {idx[0]}"
                raise ValueError(f"pid.observation.{name}: {who}: non-finite value {float(a[idx])!r}")
