"""Parameter tree of the formation controller (defaults = README §12): what a user sets.

Every numeric field may be a scalar (all agents), a per-agent N-list or, where marked
"(N,3)", a per-agent-and-axis nested list. The TOML key path is the field path, e.g.
``controller.observer_p.gamma = [1, 3, 1.5]`` or ``controller.position.k1 = [2, 2, 3, 2]``.
``quavmj.controllers.records.pack(FormationParams)`` broadcasts, validates (ValueError naming the field and agent) and
returns the gain records the compiled stages read (``quavmj.controllers.records``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, make_dataclass
from typing import Sequence, Union

import numpy as np

from quavmj.controllers.constraints import StateConstraints
from quavmj.controllers.graph import LeaderGraph
from quavmj.controllers.realizable.params import RealizableParams

__all__ = [
    "PAPER_OFFSETS", "ObserverParams", "LoopGains", "loop_gains", "PositionGains", "AttitudeGains", "TriggerParams",
    "FilterParams", "GuardParams", "ControllerGains", "FormationParams",
]

Num = Union[float, Sequence[float], Sequence[Sequence[float]]]

#: χ_i of README §3 for Q1..Q4 (agents 0..3).
PAPER_OFFSETS = ((1.0, -1.0, 0.0), (-1.0, 1.0, 0.0), (2.0, -2.0, 0.0), (-2.0, 2.0, 0.0))


@dataclass(frozen=True)
class ObserverParams:
    """One loop's ESO (README §5).

    gamma: (γ₁, γ₂, γ₃), (3,) or (N,3); L_j = γ_j ε^j. kappa, eps0: κ, ε₀ of (14), (N,).
    mode: "tgeso" (ε(t) of (14)) | "fixed" (ε ≡ ε₀, the comparison ESO).
    gain_form: "power" (L_j = γ_j ε^j) | "linear" (L_j = γ_j ε, second baseline).
    init: "warm" (x̂₁ = y, x̂₂ = v or Ω, x̂₃ = 0) | "cold" (all zero).
    disc: "trap" (matches RK4 plants) | "semi" (MuJoCo Euler) | "euler" (errata study only).
    innovation: "hinv" (M = H⁻¹, correction #16 in README §13) | "identity" (M = I: position loop, literal (30)).
    allow_non_hurwitz: run gains failing the Routh test (paper's literal values) anyway.
    """

    gamma: Num = (1.0, 3.0, 1.5)
    kappa: Num = 2.0
    eps0: Num = 80.0
    mode: str = "tgeso"
    gain_form: str = "power"
    init: str = "warm"
    disc: str = "trap"
    innovation: str = "identity"
    allow_non_hurwitz: bool = False


class LoopGains:
    """The gains table of one of the paper's two backstepping loops (one type for both, built by
    :func:`loop_gains`): in order the loop's two backstepping gains and two TBLF weights (named
    per loop), then its adaptive law's δ_k, δ_c, δ_d and χ̄, ρ; each scalar, (N,) or (N,3).
    The class attribute ``ROLES`` maps every field to the bound ``records.pack`` checks it
    against: "gain" > 0, "leak" ≥ 0, "rate" > 1 (the adaptive law's δ_c, δ_d)."""


def loop_gains(name: str, doc: str, gains: tuple[str, str], weights: tuple[str, str],
               defaults: tuple[float, float], chibar: float) -> type:
    """A frozen dataclass ``name`` (a :class:`LoopGains`) with the fields ``gains``, ``weights``
    (defaults ``defaults``, 0.5), delta_k = 0.01, delta_c = delta_d = 1.5, ``chibar``, rho = 0.1."""
    fields = [(gains[0], "Num", defaults[0]), (gains[1], "Num", defaults[1]), (weights[0], "Num", 0.5),
              (weights[1], "Num", 0.5), ("delta_k", "Num", 0.01), ("delta_c", "Num", 1.5),
              ("delta_d", "Num", 1.5), ("chibar", "Num", chibar), ("rho", "Num", 0.1)]
    roles = {**dict.fromkeys((*gains, *weights), "gain"), "delta_k": "leak", "delta_c": "rate",
             "delta_d": "rate", "chibar": "leak", "rho": "gain"}
    cls = make_dataclass(name, fields, bases=(LoopGains,), frozen=True, namespace={"__doc__": doc, "ROLES": roles})
    cls.__module__ = __name__  # found by pickle and typing.get_type_hints ("Num") like a written class
    return cls


PositionGains = loop_gains(
    "PositionGains", "(36), (44), (45): k₁, k₂, β₁, β₂, δ_k, δ_c, δ_d, χ̄_p, ρ_p — each scalar, (N,) or (N,3).",
    ("k1", "k2"), ("beta1", "beta2"), (2.0, 5.0), chibar=0.01)
AttitudeGains = loop_gains(
    "AttitudeGains", "(57), (65), (66): k₃, k₄, β₃, β₄, δ_k, δ_c, δ_d, χ̄_Θ, ρ_Θ — each scalar, (N,) or (N,3).",
    ("k3", "k4"), ("beta3", "beta4"), (10.0, 15.0), chibar=0.5)


@dataclass(frozen=True)
class TriggerParams:
    """One loop's trigger (README §9). mode: "aetm" | "fixed" | "time".

    AETM threshold χ + σ₁/(α‖e₁‖ + σ₂); fixed threshold ``threshold``. All (N,).
    """

    mode: str = "aetm"
    chi: Num = 0.03
    sigma1: Num = 0.001
    sigma2: Num = 0.1
    alpha: Num = 1.0
    threshold: Num = 0.03


@dataclass(frozen=True)
class FilterParams:
    """Time constants η of the DSC filters (41), (55), (62) [s], scalar, (N,) or (N,3)."""

    eta_p: Num = 0.02
    eta_att1: Num = 0.02
    eta_att2: Num = 0.01


@dataclass(frozen=True)
class GuardParams:
    """README §10. tilt_clamp: G1 on/off; tilt_max [rad] (N,); u3_min: G2 floor as a fraction of g (N,);
    ref_clip: G3 fraction of the velocity/rate bounds; barrier_clip: G5 fraction of k."""

    tilt_clamp: bool = True
    tilt_max: Num = 0.9 * math.pi / 6.0
    u3_min: Num = 0.2
    ref_clip: float = 0.9
    barrier_clip: float = 0.999


def _default_constraints() -> StateConstraints:
    return StateConstraints.paper(PAPER_OFFSETS)


@dataclass(frozen=True)
class ControllerGains:
    """Everything a user tunes (README §12 defaults): the part of the parameters that does not
    describe the plant, the formation or the constraints. psi_d ψ_d [rad] (N,); literal_signs:
    the paper's + signs in (44)/(65) (diverges, correction #5 in README §13). variant: "paper" (the
    published design, bit for bit) or "realizable" (README §16: feasible commands with anti-windup,
    the actuator lag inverted, the command delay predicted); realizable: that variant's settings."""

    variant: str = "paper"
    realizable: RealizableParams = field(default_factory=RealizableParams)
    psi_d: Num = 0.5
    literal_signs: bool = False
    observer_p: ObserverParams = field(default_factory=ObserverParams)
    observer_att: ObserverParams = field(default_factory=lambda: ObserverParams(innovation="hinv"))
    position: PositionGains = field(default_factory=PositionGains)
    attitude: AttitudeGains = field(default_factory=AttitudeGains)
    trigger_p: TriggerParams = field(default_factory=TriggerParams)
    trigger_att: TriggerParams = field(default_factory=TriggerParams)
    filters: FilterParams = field(default_factory=FilterParams)
    guards: GuardParams = field(default_factory=GuardParams)


@dataclass(frozen=True)
class FormationParams(ControllerGains):
    """The whole controller (README §12 defaults, the paper's 4-agent scenario): the gains plus

    dt: control/observer step h [s]. mass [kg] (N,); inertia diag(J) [kg m²] (3,) or (N,3);
    g [m/s²]; offsets χ_i (N,3) [m] (sets N). graph, constraints: README §4, §3.
    command_delay [s]: the command link's known fixed delay (the realizable variant predicts over it).
    """

    dt: float = 0.001
    mass: Num = 1.4
    inertia: Num = (0.0211, 0.0219, 0.0366)
    g: float = 9.8
    offsets: Num = PAPER_OFFSETS
    graph: LeaderGraph = field(default_factory=LeaderGraph.paper)
    constraints: StateConstraints = field(default_factory=_default_constraints)
    command_delay: float = 0.0

    @property
    def n(self) -> int:
        """Number of agents N, set by ``offsets``."""
        return int(np.asarray(self.offsets, dtype=float).reshape(-1, 3).shape[0])

    @classmethod
    def for_agents(cls, offsets, graph: LeaderGraph | None = None, **kw) -> "FormationParams":
        """N-agent variant of the paper: paper-style boxes around each offset, a directed
        binary tree graph unless given."""
        offsets = np.asarray(offsets, dtype=float)
        return cls(offsets=offsets.tolist(),
                   graph=graph if graph is not None else LeaderGraph.tree(offsets.shape[0]),
                   constraints=StateConstraints.paper(offsets), **kw)
