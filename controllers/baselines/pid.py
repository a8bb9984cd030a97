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
from numbers import Real

import numpy as np

from quavmj.controllers.baselines.formation_input import formation_arrays
from quavmj.controllers.baselines.kernel_step import KernelStep
from quavmj.controllers.baselines.pid_kernel import (  # the compiled part (re-exported)
    N_SIGNALS,
    SIGNAL_LAYOUT,
    PIDGains,
    PIDState,
    pid_step,
)
from quavmj.controllers.baselines.pid_params import _AGENT_FIELDS, _AXIS_FIELDS, _TRIGGERS, PIDParams
from quavmj.controllers.interface import Airframe, Formation, Observation
from quavmj.controllers.records import TriggerRecord

__all__ = ["PIDParams", "PIDController", "PIDGains", "PIDState", "pid_step", "SIGNAL_LAYOUT",
           "N_SIGNALS"]


def _per_axis(name: str, value, n: int) -> np.ndarray:
    """A per-axis field as (N,3): scalar, (3,) or (N,3)."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 2 and a.shape != (n, 3):
        raise ValueError(f"pid.{name}: shape {a.shape} for N={n} agents, expected (3,) or ({n}, 3)")
    return np.array(np.broadcast_to(a, (n, 3)), dtype=float, order="C")  # a writable C copy: one compiled signature


def _per_agent(name: str, value, n: int) -> np.ndarray:
    """A per-agent field as (N,): scalar or (N,)."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 1 and a.shape != (n,):
        raise ValueError(f"pid.{name}: {a.shape[0]} values for N={n} agents, expected 1 or {n}")
    return np.array(np.broadcast_to(a, (n,)), dtype=float, order="C")  # a writable C copy: one compiled signature


class PIDController(KernelStep):
    """Cascaded PID formation controller (protocol v2; module docstring for the laws).

    Args:
        params: gains, limits and switches (:class:`PIDParams`; defaults if None).
        formation: offsets χ_i and the leader graph (required; ``n`` = number of offsets).

    ``kernel`` is :func:`pid_step`; ``kernel_args = (PIDGains, PIDState)``, built by ``reset``
    (empty before). ``loops = ("p", "att")``.
    """

    Params = PIDParams  # the scenario's [controller] keys when kind = "pid"
    loops = ("p", "att")
    loop_outputs = {"p": ("thrust",), "att": ("torque",)}  # what a transmission carries over a radio link

    def __init__(self, params: PIDParams | None = None, formation: Formation | None = None) -> None:
        self.params = params if params is not None else PIDParams()
        if not isinstance(self.params, PIDParams):
            raise ValueError(f"pid.params: expected PIDParams, got {type(self.params).__name__}")
        p = self.params
        fa = formation_arrays("pid", formation, float(p.consensus))
        n = fa.offsets.shape[0]
        self._axis = {name: _per_axis(name, getattr(p, name), n) for name, _, _ in _AXIS_FIELDS}
        self._agent = {name: _per_agent(name, getattr(p, name), n) for name, _, _ in _AGENT_FIELDS}
        self._offsets, self._indptr, self._indices, self._weights = fa.offsets, fa.indptr, fa.indices, fa.weights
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
            out.append(np.array(a, order="C"))  # writable, whatever the caller's: one compiled signature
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
