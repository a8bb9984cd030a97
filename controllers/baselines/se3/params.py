"""The SE(3) baseline's parameters (``kind = "se3"``: the scenario's ``[controller]`` keys): units,
defaults that scale with the airframe's mass and inertia, and one-line errors naming the field."""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real

import numpy as np

from quavmj.controllers.baselines.triggers import TRIGGERS, TwoLoopTrigger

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
class SE3Params(TwoLoopTrigger):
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
        if not isinstance(self.trigger, str) or self.trigger not in TRIGGERS:
            _fail("trigger", f"must be one of {sorted(TRIGGERS)}", self.trigger)
        _real_or_seq("threshold", self.threshold, 2, gt=0.0)


# ---- compiled records and kernel -----------------------------------------------------------
