"""What a user sets for the realizable variant (``controller.realizable.*``), README §16.6."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["RealizableParams"]


@dataclass(frozen=True)
class RealizableParams:
    """eta_cmd: time constant [s] of the command filter on the torque (README §16.3), ≥ dt.
    lag_gain: λτ_m, the rate of the actuator-error dynamics ė_τ = −λ e_τ in units of 1/τ_m (1: the
    exact inverse of the lag). aw_rate: c [1/s] of the anti-windup auxiliary systems (README §16.2).
    aw_gain: how much of the auxiliary state the laws take back (1: the full k₂ζ_p, k₄ζ_Θ).
    predictor: predict the state over the command-link delay (README §16.4).
    thrust_lead: the lag on the collective thrust is inverted too, through its own command filter of
    time constant max(eta_cmd, τ_m/thrust_lead): the largest lead τ_m/η the inversion puts on a step
    of the thrust (README §16.3; 0: the thrust is not inverted).
    trigger_budget: the position error [m] the attitude AETM may cost at worst; sets its floor χ_Θ
    from the loop gains where χ is the paper's (README §16.7; 0: the paper's χ)."""

    eta_cmd: float = 0.01
    lag_gain: float = 1.0
    aw_rate: float = 20.0
    aw_gain: float = 1.0
    predictor: bool = True
    thrust_lead: float = 3.0
    trigger_budget: float = 0.005

    def check(self, dt: float) -> None:
        """ValueError naming the field for a value outside its range."""
        for name, ok in (("eta_cmd", self.eta_cmd >= dt and self.eta_cmd > 0), ("lag_gain", self.lag_gain > 0),
                         ("aw_rate", self.aw_rate > 0), ("aw_gain", self.aw_gain >= 0),
                         ("trigger_budget", self.trigger_budget >= 0), ("thrust_lead", self.thrust_lead >= 0)):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and ok):
                want = {"eta_cmd": f">= dt = {dt} s" if dt > 0 else "> 0 s", "lag_gain": "> 0", "aw_rate": "> 0 1/s", "aw_gain": ">= 0",
                        "trigger_budget": ">= 0 m", "thrust_lead": ">= 0"}[name]
                raise ValueError(f"realizable.{name}: {value!r} must be {want}")
