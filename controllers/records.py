"""The validated records the compiled stages of the formation controller read, one per loop.

``pack(FormationParams)`` broadcasts every parameter to the agents (and axes), checks it
(ValueError naming the field, agent and axis) and returns a :class:`FormationRecord`: the
observer, position, attitude, trigger and extraction records of the loops of README §11, plus
what the loops share. Each stage takes the record of its own loop, so a reader checking a law
against its equation sees exactly the gains it uses (controllers/README.md lists them).
:class:`FormationState` is the controller's mutable state, preallocated.

All arrays are float64 with the agent axis first: ``(N, 3)`` per agent and axis, ``(N,)`` per
agent; switches are ints (numba compiles one kernel for every value).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from quavmj.controllers.graph import LeaderGraph
from quavmj.controllers.observer import DISCRETISATIONS, check_hurwitz, switch_time
from quavmj.controllers.params import (
    AttitudeGains,
    FormationParams,
    LoopGains,
    ObserverParams,
    PositionGains,
    TriggerParams,
)
from quavmj.controllers.rows import ATT, EXT, OBS, POS, TRG, Z
from quavmj.controllers.trigger import TRIGGER_MODES

__all__ = ["ObserverRecord", "PositionRecord", "AttitudeRecord", "TriggerRecord", "ExtractionRecord",
           "GraphRecord", "FormationRecord", "FormationState", "pack", "OBS", "POS", "ATT", "TRG", "EXT", "Z"]


def _named_rows(rows, field: str):
    """Read-only attributes ``record.<row>`` -> ``record.<field>[row]`` (Python side: tests, tools)."""

    def add(cls):
        for name, i in rows._asdict().items():
            setattr(cls, name, property(lambda self, i=i: getattr(self, field)[i], doc=f"{field}[{name}]"))
        return cls

    return add


# A record is one stacked array with named rows (plus switches), not a tuple of arrays: every array
# taken out of a tuple inside a kernel costs an atomic reference-count pair, and the kernels index
# ``gains[POS.k1, i, c]`` directly instead (measured: 221 increfs in the step with separate arrays,
# 4.4 -> 9.9 µs per step at N = 4).


@_named_rows(OBS, "schedule")
class ObserverRecord(NamedTuple):
    """One loop's ESO, eqs. (13), (14), (30); ``schedule`` rows :data:`OBS` (κ, ε₀, t_s [s])."""

    gamma: np.ndarray  # (N,3) γ₁, γ₂, γ₃: L_j = γ_j ε^j (or γ_j ε)
    schedule: np.ndarray  # (3,N) κ, ε₀ of (14) and the switch time t_s
    fixed: int  # 1: ε ≡ ε₀ (the fixed-gain ESO)
    linear: int  # 1: L_j = γ_j ε ("linear" reading)
    cold: int  # 1: x̂(0) = 0; 0: warm start from the first sample
    disc: int  # DISC_TRAP | DISC_SEMI | DISC_EULER
    hinv: int  # 1: M = H⁻¹ on the innovation (attitude loop)


@_named_rows(POS, "gains")
class PositionRecord(NamedTuple):
    """Gains of (36), (44), (45) and the filter (41): rows :data:`POS`, each (N,3); χ̄_p, ρ_p of
    (45), η [s] of (41)."""

    gains: np.ndarray  # (10,N,3)


@_named_rows(ATT, "gains")
class AttitudeRecord(NamedTuple):
    """Gains of (57), (65), (66) and the filters (55), (62): rows :data:`ATT`, each (N,3)."""

    gains: np.ndarray  # (11,N,3)


@_named_rows(TRG, "params")
class TriggerRecord(NamedTuple):
    """One loop's trigger: AETM threshold χ + σ₁/(α‖e₁‖ + σ₂), or a fixed threshold; rows
    :data:`TRG`, each (N,)."""

    mode: int  # MODE_AETM | MODE_FIXED | MODE_TIME
    params: np.ndarray  # (5,N)

    @classmethod
    def of(cls, mode: int, chi, sigma1, sigma2, alpha, threshold) -> "TriggerRecord":
        """Pack one loop's trigger from its (N,) arrays, stacked in :data:`TRG` row order."""
        return cls(int(mode), np.ascontiguousarray(np.stack([chi, sigma1, sigma2, alpha, threshold]), dtype=float))


@_named_rows(EXT, "params")
class ExtractionRecord(NamedTuple):
    """Eq. (52) with guards G1, G2: rows :data:`EXT` (mass [kg], ψ_d [rad], u3_min [m/s²] (G2),
    tilt_max [rad] (G1)), each (N,)."""

    params: np.ndarray  # (4,N)
    tilt_clamp: int  # 1: G1 on


class GraphRecord(NamedTuple):
    """The formation and its leader graph (34): offsets and the CSR in-neighbour lists."""

    offsets: np.ndarray  # (N,3) m, χ_i
    indptr: np.ndarray  # (N+1,) int
    indices: np.ndarray  # (E,) int, j of each edge a_ij
    weights: np.ndarray  # (E,) a_ij
    pin: np.ndarray  # (N,) b_i, the leader's weight
    gamma_deg: np.ndarray  # (N,) Γ_i = Σ_j a_ij + b_i


class FormationRecord(NamedTuple):
    """Everything the compiled controller reads, one record per loop plus what they share."""

    h: float  # s, the controller step
    g: float  # m/s²
    ref_clip: float  # G3: fraction of the velocity / rate bounds a virtual control may use
    barrier_clip: float  # G5: fraction of the barrier width the error is clamped to
    sign: float  # −1: the corrected signs of (44)/(65); +1: the paper's literal ones
    inertia: np.ndarray  # (N,3) kg m², diag J
    cons: np.ndarray  # (4,2,6,N,3) constraint coefficients (quavmj.controllers.constraints)
    graph: GraphRecord
    observer_p: ObserverRecord
    observer_att: ObserverRecord
    position: PositionRecord
    attitude: AttitudeRecord
    trigger_p: TriggerRecord
    trigger_att: TriggerRecord
    extraction: ExtractionRecord

    @property
    def n(self) -> int:
        """Number of agents N."""
        return self.inertia.shape[0]


@_named_rows(Z, "z")
class FormationState(NamedTuple):
    """The controller's mutable state, preallocated. ``z`` rows :data:`Z`, each (N,3): x̂ of both
    ESOs; the sample y and drive b stored for the next observer step (README §11 step 11); the
    DSC filter states ς and their rates ς̇ of this step; the held commands u; the gyroscopic term
    f_Θ of this step. Then trig(Σ) of this and of the previous step, transmission counts, t_{k−1}
    and the bounds at t_k.
    """

    z: np.ndarray  # (19,N,3)
    trig: np.ndarray  # (7,N) trig(Σ_k) (quavmj.controllers.kinematics CPHI … SPSI)
    trig_prev: np.ndarray  # (7,N) trig(Σ_{k−1}), for the attitude observer
    counts: np.ndarray  # (2,N) int64: transmissions of the position and the attitude loop
    t_prev: np.ndarray  # (1,) s
    bnd: np.ndarray  # (4,2,2,N,3) (b, ḃ) of every group and side at t_k
    # The neighbour channel (quavmj.controllers.interface.NeighbourChannel), one row per edge of
    # GraphRecord's CSR order: used in (34) in place of pos[j], vel[j] only when nb_on[0] == 1.
    nb_pos: np.ndarray  # (E,3) m, the last received position of the edge's sender
    nb_vel: np.ndarray  # (E,3) m/s
    nb_age: np.ndarray  # (E,) s, how old that value is
    nb_live: np.ndarray  # (E,) 1.0 while the link is in range, 0.0 while it is gone from the graph
    nb_on: np.ndarray  # (1,) int64, 1 = a network stage fills the arrays above

    @classmethod
    def zeros(cls, n: int, edges: int = 0) -> FormationState:
        """A zero state for ``n`` agents and ``edges`` neighbour-channel edges (every link live, the channel
        off); ``reset`` fills it in place."""
        return cls(np.zeros((len(Z), n, 3)), np.zeros((7, n)), np.zeros((7, n)), np.zeros((2, n), dtype=np.int64),
                   np.zeros(1), np.zeros((4, 2, 2, n, 3)), np.zeros((edges, 3)), np.zeros((edges, 3)),
                   np.zeros(edges), np.ones(edges), np.zeros(1, np.int64))

    def copy(self) -> FormationState:
        """A copy of every array: ``reset``'s dry run of step 0 works on it and leaves the live state untouched."""
        return FormationState(*(a.copy() for a in self))


# ---- validation / broadcasting -----------------------------------------------------------

def _arr(name: str, value, n: int, axes: bool, *, positive: bool = False, nonneg: bool = False,
         gt: float | None = None, ge: float | None = None) -> np.ndarray:
    """Broadcast ``value`` to (N,) or (N,3) (``axes``) and check it; ValueError names the agent."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: not numeric ({value!r})") from exc
    shape = (n, 3) if axes else (n,)
    if a.ndim == 0:
        out = np.full(shape, float(a))
    elif a.shape == (n,):
        out = np.repeat(a[:, None], 3, axis=1) if axes else a.copy()
    elif axes and a.shape == (n, 3):
        out = a.copy()
    else:
        want = "a scalar, (N,)" + (" or (N,3)" if axes else "")
        raise ValueError(f"{name}: shape {a.shape} for N={n} agents, expected {want}")
    checks = [(~np.isfinite(out), "must be finite")]
    if positive:
        checks.append((~(out > 0), "must be > 0"))
    if nonneg:
        checks.append((~(out >= 0), "must be ≥ 0"))
    if gt is not None:
        checks.append((~(out > gt), f"must be > {gt:g}"))
    if ge is not None:
        checks.append((~(out >= ge), f"must be ≥ {ge:g}"))
    for bad, what in checks:
        if bad.any():
            idx = np.argwhere(bad)[0]
            where = f"agent {idx[0]}" + (f", axis {idx[1]}" if axes else "")
            raise ValueError(f"{name}: value {out[tuple(idx)]!r} for {where} {what}")
    return out


def _vec3(name: str, value, n: int, *, positive: bool = False) -> np.ndarray:
    """A 3-vector per agent: (3,) for all agents or (N,3)."""
    a = np.asarray(value, dtype=float)
    if a.shape == (3,):
        a = np.broadcast_to(a, (n, 3))
    if a.shape != (n, 3):
        raise ValueError(f"{name}: shape {a.shape}, expected (3,) or ({n}, 3)")
    return _arr(name, a, n, True, positive=positive)


def _choice(name: str, value: str, options: dict | tuple) -> int:
    opts = list(options)
    if value not in opts:
        raise ValueError(f"{name}: {value!r} is not one of {opts}")
    return options[value] if isinstance(options, dict) else opts.index(value)


def _observer(prefix: str, p: ObserverParams, n: int, attitude: bool) -> ObserverRecord:
    gamma = _vec3(f"{prefix}.gamma", p.gamma, n)
    kappa = _arr(f"{prefix}.kappa", p.kappa, n, False, positive=True)
    eps0 = _arr(f"{prefix}.eps0", p.eps0, n, False, ge=1.0)
    fixed = _choice(f"{prefix}.mode", p.mode, ("tgeso", "fixed"))
    linear = _choice(f"{prefix}.gain_form", p.gain_form, ("power", "linear"))
    cold = _choice(f"{prefix}.init", p.init, ("warm", "cold"))
    disc = _choice(f"{prefix}.disc", p.disc, DISCRETISATIONS)
    inno = ("identity", "hinv") if attitude else ("identity",)
    hinv = _choice(f"{prefix}.innovation", p.innovation, inno)
    if not p.allow_non_hurwitz:
        # Power form: scale-free. Linear form: the roots depend on ε, check ε(0) and ε₀.
        eps_values = [[1.0, e] if not fixed else [e] for e in eps0]
        check_hurwitz(f"{prefix}.gamma", gamma, eps_values, bool(linear))
    ts = np.array([switch_time(k, e) for k, e in zip(kappa, eps0)])
    return ObserverRecord(gamma, np.stack([kappa, eps0, ts]), fixed, linear, cold, disc, hinv)


def _trigger(prefix: str, t: TriggerParams, n: int) -> TriggerRecord:
    return TriggerRecord.of(
        mode=_choice(f"{prefix}.mode", t.mode, TRIGGER_MODES),
        chi=_arr(f"{prefix}.chi", t.chi, n, False, positive=True),
        sigma1=_arr(f"{prefix}.sigma1", t.sigma1, n, False, nonneg=True),
        sigma2=_arr(f"{prefix}.sigma2", t.sigma2, n, False, positive=True),
        alpha=_arr(f"{prefix}.alpha", t.alpha, n, False, nonneg=True),
        threshold=_arr(f"{prefix}.threshold", t.threshold, n, False, positive=True),
    )


#: The bound of each role of a backstepping loop's gains (``params.LoopGains.ROLES``).
_ROLE_BOUNDS = {"gain": {"positive": True}, "leak": {"nonneg": True}, "rate": {"gt": 1.0}}


def _loop_gains(prefix: str, gains: LoopGains, table: type, n: int) -> dict[str, np.ndarray]:
    """A loop's gains table (a ``table``), every field broadcast to (N,3) and checked against its
    role's bound."""
    if not isinstance(gains, table):
        raise ValueError(f"{prefix}: expected {table.__name__}, got {type(gains).__name__}")
    return {f.name: _arr(f"{prefix}.{f.name}", getattr(gains, f.name), n, True, **_ROLE_BOUNDS[gains.ROLES[f.name]])
            for f in dataclasses.fields(gains)}


def _stack(cls, rows, fields: dict):
    """A record from named (N,3) fields, stacked in the order of ``rows`` (validated above)."""
    return cls(np.stack([fields[name] for name in rows._fields]))


def pack(p: FormationParams) -> FormationRecord:
    """Validate and broadcast the parameter tree into the records of the compiled stages."""
    offsets = np.asarray(p.offsets, dtype=float)
    if offsets.ndim != 2 or offsets.shape[1] != 3 or offsets.shape[0] < 1:
        raise ValueError(f"offsets: shape {offsets.shape}, expected (N, 3)")
    n = offsets.shape[0]
    offsets = _arr("offsets", offsets, n, True)
    if not (isinstance(p.dt, (int, float)) and math.isfinite(p.dt) and p.dt > 0):
        raise ValueError(f"dt: {p.dt!r} must be a finite number > 0")
    if not (isinstance(p.g, (int, float)) and math.isfinite(p.g) and p.g > 0):
        raise ValueError(f"g: {p.g!r} must be a finite number > 0")
    if not isinstance(p.graph, LeaderGraph):
        raise ValueError("graph: expected a LeaderGraph")
    if p.graph.n != n:
        raise ValueError(f"graph: has {p.graph.n} agents but offsets define {n}")
    indptr, indices, weights = p.graph.csr()
    _, pin = p.graph.arrays()
    op = _observer("observer_p", p.observer_p, n, attitude=False)
    oa = _observer("observer_att", p.observer_att, n, attitude=True)
    position = _stack(PositionRecord, POS, dict(
        **_loop_gains("position", p.position, PositionGains, n),
        eta=_arr("filters.eta_p", p.filters.eta_p, n, True, ge=p.dt),
    ))
    attitude = _stack(AttitudeRecord, ATT, dict(
        **_loop_gains("attitude", p.attitude, AttitudeGains, n),
        eta1=_arr("filters.eta_att1", p.filters.eta_att1, n, True, ge=p.dt),
        eta2=_arr("filters.eta_att2", p.filters.eta_att2, n, True, ge=p.dt),
    ))
    trigger_p, trigger_att = _trigger("trigger_p", p.trigger_p, n), _trigger("trigger_att", p.trigger_att, n)
    gd = p.guards
    for name in ("ref_clip", "barrier_clip"):
        v = getattr(gd, name)
        if not (isinstance(v, (int, float)) and 0 < v <= 1 and (name == "ref_clip" or v < 1)):
            raise ValueError(f"guards.{name}: {v!r} must lie in (0, 1{']' if name == 'ref_clip' else ')'}")
    tilt_max = _arr("guards.tilt_max", gd.tilt_max, n, False, positive=True)
    if np.any(tilt_max >= math.pi / 2):
        raise ValueError(f"guards.tilt_max: agent {int(np.argmax(tilt_max >= math.pi / 2))} must be < π/2")
    mass = _arr("mass", p.mass, n, False, positive=True)
    inertia = _vec3("inertia", p.inertia, n, positive=True)
    extraction = ExtractionRecord(
        np.stack([mass, _arr("psi_d", p.psi_d, n, False),
                  _arr("guards.u3_min", gd.u3_min, n, False, positive=True) * float(p.g), tilt_max]),
        int(bool(gd.tilt_clamp)))
    graph = GraphRecord(offsets=offsets, indptr=indptr, indices=indices, weights=weights, pin=pin.copy(),
                        gamma_deg=np.ascontiguousarray(p.graph.gamma, dtype=float).reshape(n))
    return FormationRecord(
        h=float(p.dt), g=float(p.g), ref_clip=float(gd.ref_clip), barrier_clip=float(gd.barrier_clip),
        sign=1.0 if p.literal_signs else -1.0, inertia=inertia, cons=p.constraints.pack(n), graph=graph,
        observer_p=op, observer_att=oa, position=position, attitude=attitude,
        trigger_p=trigger_p, trigger_att=trigger_att, extraction=extraction,
    )
