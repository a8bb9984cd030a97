"""The realizable variant's default gains (README §16.6): where a gain is left at the paper's
default, the variant uses its own, chosen for an airframe whose torque is bounded and lags.

All gains are per unit mass and inertia already (the laws command accelerations: u_p [m/s²] and
u_Θ [rad/s²]; F = m·|u|, τ = J u_Θ), so one set serves the 1.4 kg paper quad and the 27 g Crazyflie.
What changes is the loop separation: the paper's rate loop (k₄ = 15) is 1.5× its attitude loop
(k₃ = 10), and its DSC filters (η = 20 ms, 10 ms) differentiate the triggered, piecewise-constant
Σ_d into angular-acceleration spikes the rotors cannot give. The variant keeps each loop ≥ 2× slower
than the one inside it: position (k₁, k₂) = (1, 2), attitude k₃ = 4, rate k₄ = 20 [1/s], filters
η = 50 ms and 30 ms, a tilt guard of 0.6·π/6 (a 40 % reserve on the π/6 attitude bound for the
overshoot a torque- and lag-limited attitude loop has), and the observers at their final gain ε₀
from t = 0 (mode "fixed": the TGESO's ramp ε(t) = 3^{2t} leaves D̂ unlearned for ~1 s and sweeps
its lightly damped mode through the loops' bandwidth; README §16.6).
"""

from __future__ import annotations

import dataclasses
import math

__all__ = ["LAG_BANDWIDTH", "REALIZABLE_DEFAULTS", "scale_to_lag", "trigger_threshold", "with_realizable_defaults"]

#: k₄τ_m at most: the rate loop's bandwidth against the inverted lag (README §16.6).
LAG_BANDWIDTH = 0.725

#: (group, field) -> the variant's value, used where the field holds the paper's default.
REALIZABLE_DEFAULTS = {
    ("position", "k1"): 1.0,
    ("position", "k2"): 2.0,
    ("attitude", "k3"): 4.0,
    ("attitude", "k4"): 20.0,
    ("filters", "eta_att1"): 0.05,
    ("filters", "eta_att2"): 0.03,
    ("guards", "tilt_max"): 0.6 * math.pi / 6.0,
    ("observer_p", "mode"): "fixed",
    ("observer_att", "mode"): "fixed",
}


def with_realizable_defaults(gains):
    """``gains`` (a ControllerGains dataclass) with the variant's defaults where a field is the paper's.

    A field the user set to another value is kept; so is one set to exactly the paper's default
    (it cannot be told from unset: README §16.6 says so)."""
    from quavmj.controllers.params import ControllerGains

    paper = ControllerGains()
    groups = {}
    for (group, name), value in REALIZABLE_DEFAULTS.items():
        current = groups.get(group, getattr(gains, group))
        if getattr(current, name) == getattr(getattr(paper, group), name):
            groups[group] = dataclasses.replace(current, **{name: value})
    return dataclasses.replace(gains, **groups) if groups else gains


def scale_to_lag(gains, k3, k4, tau):
    """The attitude gains of the record ``gains`` (rows ``k3``, ``k4``, each (N,3)) for the lag ``tau``
    (N,) [s], in place: where k₄τ_m > LAG_BANDWIDTH, k₄ ← LAG_BANDWIDTH/τ_m and k₃ scaled with it
    (the loop ratio kept). Why: the inversion's lead τ_m ṫ_f is k₄τ_m times the command at the rate
    loop's bandwidth; above ~0.7 the torque-limited attitude loop overshoots its π/6 bound on the paper's initial transient (measured: k₄ = 20 at τ_m = 50 ms crossed att1 at 0.50 s; k₄ = 14.5 held it) (README §16.6)."""
    import numpy as np

    tau = np.asarray(tau, dtype=float).reshape(-1, 1)
    with np.errstate(divide="ignore"):
        cap = np.where(tau > 0, LAG_BANDWIDTH / np.where(tau > 0, tau, 1.0), np.inf)
    ratio = np.minimum(1.0, cap / gains[k4])
    gains[k4] *= ratio
    gains[k3] *= ratio


def trigger_threshold(chi_paper, k1, k2, k3, k4, g, budget):
    """The attitude AETM's floor χ_Θ per agent (N,) for a position-error budget ``budget`` [m] (README §16.7).

    Between events the held u_Θ differs from ω_Θ by at most χ_Θ (+ σ₁/σ₂): an angular-acceleration
    input δ on the attitude error chain ė₃ = −k₃e₃ + e₄, ė₄ = −k₄e₄ − e₃ + δ, whose static gain is
    1/(1 + k₃k₄); the tilt error tilts the thrust, g e₃ of horizontal acceleration on the position
    chain, static gain 1/(1 + k₁k₂). χ_Θ = (1 + k₃k₄)(1 + k₁k₂) budget / g keeps that worst case
    (a δ of constant sign) at ``budget``; never below the paper's χ. ``k*`` (N,3), the slowest axis."""
    import numpy as np

    k12 = np.min(np.asarray(k1) * np.asarray(k2), axis=1)
    k34 = np.min(np.asarray(k3) * np.asarray(k4), axis=1)
    return np.maximum(chi_paper, (1.0 + k34) * (1.0 + k12) * budget / g)
