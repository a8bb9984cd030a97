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

import numpy as np

from quavmj.controllers.baselines.lifecycle import BaselineController
from quavmj.controllers.baselines.pid.kernel import (  # the compiled part (re-exported)
    N_SIGNALS,
    SIGNAL_LAYOUT,
    PIDGains,
    PIDState,
    pid_step,
)
from quavmj.controllers.baselines.pid.params import AGENT_FIELDS, AXIS_FIELDS, PIDParams
from quavmj.controllers.interface import Airframe, Formation, Observation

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


class PIDController(BaselineController):
    """Cascaded PID formation controller (protocol v2; module docstring for the laws).

    Args:
        params: gains, limits and switches (:class:`PIDParams`; defaults if None).
        formation: offsets χ_i and the leader graph (required; ``n`` = number of offsets).

    ``kernel`` is :func:`pid_step`; ``kernel_args = (PIDGains, PIDState)``, built by ``reset``
    (empty before). ``loops = ("p", "att")``.
    """

    name = "pid"
    Params = PIDParams  # the scenario's [controller] keys when kind = "pid"
    State = PIDState

    def __init__(self, params: PIDParams | None = None, formation: Formation | None = None) -> None:
        self._build(params, formation, pid_step, SIGNAL_LAYOUT, N_SIGNALS)
        p, n = self.params, self.n
        self._axis = {name: _per_axis(name, getattr(p, name), n) for name, _, _ in AXIS_FIELDS}
        self._agent = {name: _per_agent(name, getattr(p, name), n) for name, _, _ in AGENT_FIELDS}

    # ---- interface -----------------------------------------------------------------------
    def reset(self, t: float, obs: Observation, airframe: Airframe, h: float) -> None:
        """Validate h, the period, the airframe and the observation; build the gains record (the
        controller period T = ``period`` or h); clear the integrators and the held commands."""
        p = self.params
        dt = self._check_step(t, h)
        mass, inertia, fmax, tmax, g = self._check_airframe(airframe, ("mass", "inertia", "thrust_max", "torque_max"))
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

        trigger_p, trigger_att = p.trigger_records(self.n)

        def limit(term: np.ndarray, gain: np.ndarray) -> np.ndarray:
            out = np.zeros_like(term)
            np.divide(term, gain, out=out, where=gain > 0)
            return out

        psi = ag["psi_d"]
        self._start(PIDGains(
            dt=dt, g=g, conditional=int(bool(p.conditional)), consensus=float(p.consensus),
            mass=mass, inertia=inertia, thrust_max=fmax, torque_max=tmax,
            kp=ax["kp"], ki=ax["ki"], kd=ax["kd"], vel_max=ax["vel_max"], ip_max=limit(ax["int_p_limit"], ax["ki"]),
            tan_tilt=np.tan(ag["tilt_max"]), az_min=ag["acc_z_min"],
            cpsi=np.cos(psi), spsi=np.sin(psi), psi_d=psi.copy(),
            k_att=ax["k_att"], rate_max=ax["rate_max"], kp_rate=ax["kp_rate"], ki_rate=ax["ki_rate"],
            kd_rate=ax["kd_rate"], ir_max=limit(ax["int_rate_limit"], ax["ki_rate"]),
            offsets=self._offsets, indptr=self._indptr, indices=self._indices, weights=self._weights,
            trigger_p=trigger_p, trigger_att=trigger_att,
        ))
