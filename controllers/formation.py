"""The paper's formation controller: TGESO + TBLF backstepping + AETM, all agents at once.

:func:`formation_step` is one controller step, written as the sequence of README §11 steps 3–11
(controllers/README.md "One step, in order"); each stage is a compiled function of its own
module taking the record of its loop (``quavmj.controllers.records``):

1. constraint bounds at t_k                   ``constraints.evaluate_bounds``
2. observers: position, attitude              ``observer.observe_position`` / ``observe_attitude``
3. position law (34), (36), (44), (45)        ``position.position_law``
4. position trigger → u_p                     ``trigger.trigger_stage``
5. extraction (52) → F, Σ_d                   ``extraction.extraction_stage``
6. attitude law (57), (65), (66)              ``attitude.attitude_law``
7. attitude trigger → u_Θ                     ``trigger.trigger_stage``
8. DSC filters (41), (55), (62)               ``filters.filters_stage``
9. store: τ = J u_Θ, the sample and drive of the next observer step   :func:`store_stage`
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quavmj.controllers.attitude import attitude_law
from quavmj.controllers.constraints import AXES, GROUPS, evaluate_bounds
from quavmj.controllers.extraction import extraction_stage
from quavmj.controllers.filters import filters_stage
from quavmj.controllers.interface import Airframe, NeighbourChannel, Observation
from quavmj.controllers.kinematics import CPHI, CPSI, CTH, SPHI, SPSI, STH, thrust_axis3
from quavmj.controllers.observer import observe_attitude, observe_position
from quavmj.controllers.params import FormationParams, TriggerParams
from quavmj.controllers.position import position_law
from quavmj.controllers.realizable.gains import scale_to_lag, trigger_threshold, with_realizable_defaults
from quavmj.controllers.realizable.records import PL, RealizableState, fill_plant, pack_realizable
from quavmj.controllers.realizable.step import realizable_step
from quavmj.controllers.records import FormationRecord, FormationState, pack
from quavmj.controllers.rows import ATT, EXT, POS, TRG, Z
from quavmj.controllers.signals import (
    C_E1,
    C_EA,
    C_EA1,
    C_EP,
    C_HA,
    C_HP,
    C_NA,
    C_NP,
    C_TA,
    C_TP,
    C_UA,
    C_UP,
    C_WA,
    C_WP,
    N_SIGNALS,
    SIGNAL_LAYOUT,
)
from quavmj.controllers.trigger import trigger_stage

__all__ = ["FormationController", "formation_step", "store_stage", "SIGNAL_LAYOUT", "N_SIGNALS"]


@njit(cache=True, inline="always")  # inlined into formation_step: no call per stage
def store_stage(t, pos, euler, thrust, torque, inertia, mass, g, S, signals, transmitted):
    """README §11 step 11: the torque τ = J u_Θ, and for the next observer step the sample y_k = (p, Σ), the
    drives b_p = (F/m)R(Σ_k)e₃ − g e₃ (applied F) and b_Θ = u_Θ + f_Θ, trig(Σ_k) and t_k."""
    z, tr, tr_prev = S.z, S.trig, S.trig_prev
    for i in range(pos.shape[0]):
        ax = thrust_axis3(tr[CPHI, i], tr[SPHI, i], tr[CTH, i], tr[STH, i], tr[CPSI, i], tr[SPSI, i])
        fm = thrust[i] / mass[i]
        for c in range(3):
            torque[i, c] = inertia[i, c] * z[Z.u_a, i, c]
            z[Z.y_p, i, c] = pos[i, c]
            z[Z.y_a, i, c] = euler[i, c]
            z[Z.b_p, i, c] = fm * ax[c]
            z[Z.b_a, i, c] = z[Z.u_a, i, c] + z[Z.f_att, i, c]
            signals[i, C_UP + c] = z[Z.u_p, i, c]
            signals[i, C_UA + c] = z[Z.u_a, i, c]
        z[Z.b_p, i, 2] -= g
        transmitted[i, 0] = signals[i, C_TP]  # the runner counts the loops' transmissions from these
        transmitted[i, 1] = signals[i, C_TA]
        for r in range(tr.shape[0]):
            tr_prev[r, i] = tr[r, i]
    S.t_prev[0] = t


@njit(cache=True)  # called by the run's loop, not inlined: compiled once for every pipeline (pipeline.py)
def formation_step(k, t, pos, vel, quat, R, euler, omega, leader_pos, leader_vel, leader_acc, thrust, torque,
                   signals, transmitted, P, S):
    """One controller step for all agents (the module docstring's sequence); outputs in place.

    The kernel of protocol v2 (``quavmj.controllers.interface``); the paper's controller reads the
    ZYX Euler angles, not ``quat``/``R``, and no leader acceleration (its filters differentiate).

    ``P`` is the :class:`FormationRecord`, ``S`` the :class:`FormationState` (mutated). ``k == 0``
    initialises the observers (warm/cold), the filters (ς(0) = their input) and forces both
    transmissions.
    """
    first = k == 0
    evaluate_bounds(P.cons, t, S.bnd)
    observe_position(first, t, pos, vel, P.observer_p, P.h, S, signals)
    observe_attitude(first, t, euler, omega, P.observer_att, P.h, S, signals)
    position_law(first, pos, vel, leader_pos, leader_vel, P.position, P.graph, P.g, P.ref_clip,
                 P.barrier_clip, P.sign, S, signals)
    u_p, u_a = S.z[Z.u_p], S.z[Z.u_a]
    trigger_stage(first, P.trigger_p, signals, C_E1, C_WP, u_p, S.counts[0], C_TP, C_EP, C_HP, C_NP)
    extraction_stage(P.extraction, u_p, thrust, signals)
    attitude_law(first, euler, omega, P.attitude, P.inertia, P.ref_clip, P.barrier_clip, P.sign, S, signals)
    trigger_stage(first, P.trigger_att, signals, C_EA1, C_WA, u_a, S.counts[1], C_TA, C_EA, C_HA, C_NA)
    filters_stage(S, P.h)
    store_stage(t, pos, euler, thrust, torque, P.inertia, P.extraction.params[EXT.mass], P.g, S, signals, transmitted)


_MARGIN_OF = {"p1": "margin_p1", "p2": "margin_p2", "att1": "margin_att1", "att2": "margin_att2"}


class FormationController:
    """The paper's controller as resolved in README §13 (TGESO + TBLF backstepping + AETM).

    Args:
        params: the parameter tree (defaults: README §12, the paper's 4 agents).

    Attributes follow :class:`quavmj.controllers.interface.Controller`; ``kernel`` is
    :func:`formation_step` and ``kernel_args = (FormationRecord, FormationState)``.
    """

    def __init__(self, params: FormationParams | None = None) -> None:
        self.params = params if params is not None else FormationParams()
        if self.params.variant == "realizable":
            self.params = with_realizable_defaults(self.params)
        kp: FormationRecord = pack(self.params)
        self.n = kp.n
        self.dt = kp.h
        self.period = None  # every physics step: the observers and filters are discretised at h
        self.loops = ("p", "att")
        self._state = FormationState.zeros(kp.n, len(kp.graph.indices))
        S, G = self._state, kp.graph  # the neighbour-channel extension of the protocol
        self.neighbour_channel = NeighbourChannel(G.indptr, G.indices, S.nb_pos, S.nb_vel, S.nb_age, S.nb_live,
                                                  S.nb_on)
        self.loop_outputs = {"p": ("thrust",), "att": ("torque",)}
        self.signals = np.zeros((kp.n, N_SIGNALS))
        self.transmitted = np.zeros((kp.n, 2))
        self.signal_layout = dict(SIGNAL_LAYOUT)
        if self.params.variant not in ("paper", "realizable"):
            raise ValueError(f"variant: {self.params.variant!r} is not one of ['paper', 'realizable']")
        self.kernel = formation_step
        self.kernel_args = (kp, self._state)
        self._real = None
        if self.params.variant == "realizable":  # README §16: the same stages plus its own, one kernel
            rr = pack_realizable(self.params.realizable, kp.n, kp.h, self.params.command_delay)
            self._real = (rr, RealizableState.zeros(kp.n, rr.delay))
            self.kernel = realizable_step
            self._k34 = kp.attitude.gains[[ATT.k3, ATT.k4]].copy()
            self._chi0 = kp.trigger_att.params[TRG.chi].copy()
            self.kernel_args = (kp, self._state, *self._real)

    # ---- interface -----------------------------------------------------------------------
    def reset(self, t: float, obs: Observation, airframe: Airframe | None = None, h: float | None = None) -> None:
        """Check the observation and the initial state against every constraint, check that
        Σ_d(0) lies inside the attitude bounds, then clear the controller state.

        The paper's controller carries its own model of the plant (``FormationParams.mass``,
        ``inertia``, ``g``, ``dt``); with ``airframe`` and ``h`` given, they must agree with it."""
        if h is not None and abs(float(h) - self.dt) > 1e-15:
            raise ValueError(f"controller.dt: {self.dt} s, but the physics step is {h} s")
        if airframe is not None:
            self._check_airframe(airframe)
        if self._real is not None:
            if airframe is None or h is None:
                raise ValueError("controller.variant = 'realizable' needs the airframe and the physics step at reset")
            fill_plant(self._real[0], airframe, float(h))
            q = self.kernel_args[0].attitude.gains  # README §16.6: the rate loop against the lag, from the params
            q[ATT.k3], q[ATT.k4] = self._k34
            scale_to_lag(q, ATT.k3, ATT.k4, self._real[0].plant[PL.tau])
            kp, tp = self.kernel_args[0], self.params.trigger_att  # README §16.7: χ_Θ from the gains
            kp.trigger_att.params[TRG.chi] = self._chi0
            budget = self.params.realizable.trigger_budget
            if budget > 0 and tp.mode == "aetm" and np.all(np.asarray(tp.chi) == TriggerParams().chi):
                p = kp.position.gains
                kp.trigger_att.params[TRG.chi] = trigger_threshold(self._chi0, p[POS.k1], p[POS.k2], q[ATT.k3],
                                                                   q[ATT.k4], float(airframe.gravity), budget)
            for a in self._real[1]:
                a[...] = 0
        obs = self._check_obs(obs)
        t = float(t)
        bounds = self.params.constraints.evaluate(np.array([t]), obs.leader_pos[None, :], self.n)
        for g, x in zip(GROUPS, (obs.pos, obs.vel, obs.euler, obs.omega)):
            lo, hi = bounds[g][0][0], bounds[g][1][0]
            self._inside(x, lo, hi, f"initial state outside constraint group {g}")
        for a in self._state:
            a[...] = 0
        self._state.nb_live[:] = 1.0  # no network until a network stage turns the channel on (after reset)
        # Dry run of step 0 on copies: Σ_d(0) and the barrier errors must be admissible.
        S = self._state.copy()
        sig = np.zeros_like(self.signals)
        F, tau = np.zeros(self.n), np.zeros((self.n, 3))
        quat, R, acc = self._unused(obs)
        extra = () if self._real is None else (self._real[0], type(self._real[1])(*(a.copy() for a in self._real[1])))
        self.kernel(0, t, obs.pos, obs.vel, quat, R, obs.euler, obs.omega, obs.leader_pos,
                    obs.leader_vel, acc, F, tau, sig, np.zeros_like(self.transmitted), self.kernel_args[0], S, *extra)
        lo, hi = bounds["att1"][0][0], bounds["att1"][1][0]
        self._inside(sig[:, SIGNAL_LAYOUT["sigma_d"]], lo, hi,
                     "desired attitude Σ_d(0) outside constraint group att1", "att1")
        for g in GROUPS:
            m = sig[:, SIGNAL_LAYOUT[_MARGIN_OF[g]]]
            if np.any(~(m > 0)):
                i, j = np.argwhere(~(m > 0))[0]
                raise ValueError(f"initial barrier error outside the {g} barrier for agent {i}, "
                                 f"axis {AXES[g][j]} (margin {m[i, j]:.4g})")
        if not (np.all(np.isfinite(F)) and np.all(np.isfinite(tau))):
            raise ValueError("controller produced a non-finite command at step 0")

    def step(self, k: int, t: float, obs: Observation, thrust: np.ndarray, torque: np.ndarray) -> None:
        """README §11 steps 3–11 via the compiled kernel; writes ``thrust`` (N,), ``torque`` (N,3)."""
        quat, R, acc = self._unused(obs)
        self.kernel(k, t, obs.pos, obs.vel, quat, R, obs.euler, obs.omega, obs.leader_pos,
                    obs.leader_vel, acc, thrust, torque, self.signals, self.transmitted, *self.kernel_args)

    def counts(self) -> dict[str, np.ndarray]:
        """Transmissions so far per agent: ``{"p": (N,), "att": (N,)}`` (README §9)."""
        c = self._state.counts
        return {"p": c[0].copy(), "att": c[1].copy()}

    # ---- helpers -------------------------------------------------------------------------
    def _unused(self, obs: Observation):
        """quat, R, leader_acc as arrays (the kernel ignores them; one compiled signature)."""
        if obs.quat is not None and obs.R is not None and obs.leader_acc is not None:
            return obs.quat, obs.R, obs.leader_acc
        if not hasattr(self, "_blank"):
            self._blank = (np.zeros((self.n, 4)), np.zeros((self.n, 3, 3)), np.zeros(3))
        return self._blank

    def _check_airframe(self, airframe: Airframe) -> None:
        kp = self.kernel_args[0]
        for name, mine, plant in (("mass", kp.extraction.mass, airframe.mass),
                                  ("inertia", kp.inertia, airframe.inertia)):
            plant = np.asarray(plant, dtype=float)
            if plant.shape != mine.shape or not np.allclose(mine, plant, rtol=1e-12, atol=0):
                raise ValueError(f"controller.{name}: the controller's {mine.tolist()} differs from the "
                                 f"airframe's {plant.tolist()}")
        if abs(float(airframe.gravity) - kp.g) > 1e-12:
            raise ValueError(f"controller.g: {kp.g} m/s², the physics has {airframe.gravity} m/s²")

    def _check_obs(self, obs: Observation) -> Observation:
        n = self.n
        out = []
        for name, shape in zip(Observation._fields[:6], [(n, 3)] * 4 + [(3,), (3,)]):
            a = np.ascontiguousarray(getattr(obs, name), dtype=np.float64)
            if a.shape != shape:
                raise ValueError(f"observation.{name}: shape {a.shape}, expected {shape}")
            if not np.all(np.isfinite(a)):
                i = np.argwhere(~np.isfinite(a))[0]
                raise ValueError(f"observation.{name}: non-finite value at index {tuple(i.tolist())}")
            out.append(a)
        return Observation(*out, obs.quat, obs.R, obs.leader_acc)

    @staticmethod
    def _inside(x, lo, hi, what: str, group: str | None = None) -> None:
        bad = ~((x > lo) & (x < hi))
        if bad.any():
            i, j = np.argwhere(bad)[0]
            g = group or what.rsplit(" ", 1)[-1]
            raise ValueError(f"{what} for agent {i}, axis {AXES[g][j]}: {x[i, j]:.6g} not in "
                             f"({lo[i, j]:.6g}, {hi[i, j]:.6g})")
