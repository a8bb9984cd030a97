"""The cascaded PID baseline's parameters (``kind = "pid"``: the scenario's ``[controller]`` keys):
units, defaults for the paper's 1.4 kg airframe that scale with mass and inertia, and one-line
errors naming the field."""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real

import numpy as np

from quavmj.controllers.baselines.triggers import TRIGGERS, TwoLoopTrigger

# ---- parameters ----------------------------------------------------------------------------

Num = float | tuple[float, ...]

#: Fields given per world/body axis (scalar, (3,) or (N,3)) and their bound: (name, op, bound).
AXIS_FIELDS = (
    ("kp", ">=", 0.0), ("ki", ">=", 0.0), ("kd", ">=", 0.0), ("vel_max", ">", 0.0), ("int_p_limit", ">=", 0.0),
    ("k_att", ">", 0.0), ("rate_max", ">", 0.0), ("kp_rate", ">", 0.0), ("ki_rate", ">=", 0.0),
    ("kd_rate", ">=", 0.0), ("int_rate_limit", ">=", 0.0),
)
#: Fields that may be +inf (the limit is off).
_MAY_BE_INF = ("vel_max",)
#: Fields given per agent (scalar or (N,)).
AGENT_FIELDS = (("psi_d", None, None), ("tilt_max", ">", 0.0), ("acc_z_min", ">", 0.0))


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
class PIDParams(TwoLoopTrigger):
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
        for name, op, bound in AXIS_FIELDS:
            a = _numeric(name, getattr(self, name))
            if a.ndim > 2 or (a.ndim >= 1 and a.shape[-1] != 3):
                _fail(name, "must be a scalar, (3,) per axis or (N, 3)", getattr(self, name))
            _check_bound(name, a, op, bound)
        for name, op, bound in AGENT_FIELDS:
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
        if not isinstance(self.trigger, str) or self.trigger not in TRIGGERS:
            _fail("trigger", f"must be one of {sorted(TRIGGERS)}", self.trigger)
        thr = self.threshold
        if isinstance(thr, (tuple, list, np.ndarray)):
            if len(thr) != 2:
                _fail("threshold", "must be a scalar or a pair (position, attitude)", thr)
            for j, v in enumerate(thr):
                _real(f"threshold[{j}]", v, gt=0.0)
        else:
            _real("threshold", thr, gt=0.0)


# ---- compiled records and kernel -----------------------------------------------------------
