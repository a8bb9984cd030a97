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

import numpy as np

from quavmj.controllers.baselines.kernel_step import rotation_into
from quavmj.controllers.baselines.lifecycle import BaselineController
from quavmj.controllers.baselines.se3.kernel import (  # the compiled part (re-exported)
    A_MIN_REL,
    N_SIGNALS,
    SIGNAL_LAYOUT,
    SE3Record,
    SE3State,
    se3_step,
)
from quavmj.controllers.baselines.se3.params import SE3Params
from quavmj.controllers.interface import Airframe, Formation, Observation

__all__ = ["SE3Params", "SE3Controller", "SE3Record", "SE3State", "se3_step", "SIGNAL_LAYOUT",
           "N_SIGNALS", "A_MIN_REL"]


def _per_axis(value, n: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()[None, :].repeat(n, axis=0)


class SE3Controller(BaselineController):
    """Lee et al.'s geometric SE(3) tracking controller as a formation controller (protocol v2).

    Args:
        params: gains and switches (:class:`SE3Params`; defaults if None).
        formation: offsets χ_i and the leader graph (required; ``n`` = number of offsets).

    ``kernel`` is :func:`se3_step`; ``kernel_args = (SE3Record, SE3State)``, built by ``reset``
    (empty before). ``loops = ("p", "att")``.
    """

    name = "se3"
    Params = SE3Params  # the scenario's [controller] keys when kind = "se3"
    State = SE3State

    def __init__(self, params: SE3Params | None = None, formation: Formation | None = None) -> None:
        self._build(params, formation, se3_step, SIGNAL_LAYOUT, N_SIGNALS)
        n = self.n
        psi = np.asarray(self.params.psi_d, dtype=float).ravel()
        if psi.size not in (1, n):
            raise ValueError(f"se3.psi_d: {psi.size} values for N={n} agents, expected 1 or {n}")
        self._psi = np.broadcast_to(psi, (n,)).copy()

    # ---- interface -----------------------------------------------------------------------
    def reset(self, t: float, obs: Observation, airframe: Airframe, h: float) -> None:
        """Validate h, the period, the airframe and the observation; build the record (gains from
        m, J, g); clear the state; check that F and b₃d can be computed for every agent."""
        n, p = self.n, self.params
        self._check_step(t, h)
        mass, inertia, g = self._check_airframe(airframe, ("mass", "inertia"))
        obs = self._checked_obs(obs)
        trigger_p, trigger_att = p.trigger_records(n)
        wx, zx = _per_axis(p.omega_x, n), _per_axis(p.zeta_x, n)
        wr, zr = _per_axis(p.omega_R, n), _per_axis(p.zeta_R, n)
        m3 = mass[:, None]
        rec = SE3Record(
            mass=mass, inertia=inertia, g=g,
            kx=m3 * wx ** 2, kv=2.0 * zx * m3 * wx, kR=inertia * wr ** 2, kW=2.0 * zr * inertia * wr,
            cpsi=np.cos(self._psi), spsi=np.sin(self._psi), offsets=self._offsets,
            indptr=self._indptr, indices=self._indices, weights=self._weights,
            consensus=float(p.consensus), a_min=A_MIN_REL * g,
            trigger_p=trigger_p, trigger_att=trigger_att,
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
        self._start(rec)

    # ---- helpers -------------------------------------------------------------------------
    def _checked_obs(self, obs: Observation) -> Observation:
        """The checked observation (``_check_obs``) with R from the Euler angles and zero quat,
        leader_acc where absent; R must be a rotation (orthonormal, det > 0) for every agent."""
        vals = self._check_obs(obs)
        if vals["R"] is None:
            vals["R"] = np.zeros((self.n, 3, 3))
            rotation_into(vals["euler"], vals["R"])
        for name, shape in (("quat", (self.n, 4)), ("leader_acc", (3,))):
            if vals[name] is None:
                vals[name] = np.zeros(shape)
        R = vals["R"]
        err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max(axis=(1, 2))
        det = np.linalg.det(R)
        for i in range(self.n):
            if not (err[i] < 1e-6 and det[i] > 0):
                raise ValueError(f"se3.observation.R: agent {i}: not a rotation matrix "
                                 f"(max |RᵀR − I| = {err[i]:.3g}, det = {det[i]:.3g})")
        return Observation(**vals)
