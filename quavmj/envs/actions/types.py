"""The environments' action types (``action_type=``): what a policy's four numbers per agent mean, and
their normalised ranges, centred on hover and sized from the airframe and the run's limits.

=============  =============================================  ===========================  ==================================
type           the four numbers                               mid (action 0)               half-range (action ±1)
=============  =============================================  ===========================  ==================================
``None``       today's map (``wrench`` on the ideal airframe, ``ActionMap.for_airframe``:  thrust [0, thrust_max],
               ``rotors`` on a rotor airframe)                thrust_max/2, 0 torque       ±torque_max; rotors [0, f_max]
``"wrench"``   collective thrust F [N], body torques τ [N m]  thrust_max/2, 0              thrust_max/2, torque_max (today's)
``"rotors"``   the four rotor thrusts f_r [N]                 hover: m g / 4 each          min(m g/4, f_max − m g/4)
``"attitude"`` roll φ, pitch θ [rad], yaw rate r [rad/s],     level, r = 0, T = m g        φ, θ: tilt_max (below); r: rate_max
               collective thrust T [N]                                                     T: min(m g, thrust_max − m g)
``"velocity"`` world velocity v_x, v_y, v_z [m/s], yaw rate   at rest, r = 0               v: speed_max; r: rate_max
               r [rad/s]
=============  =============================================  ===========================  ==================================

Limits (per agent, from the nominal airframe and the scenario's constraints over the whole episode):

* ``tilt_max = min(0.8 × the attitude constraint's least roll/pitch bound, 0.8 × safety.max_tilt,
  acos(m g / thrust_max))``: a held ±1 stays inside the constraint with room for the loop's overshoot,
  and the thrust can still hold the altitude at that tilt.
* ``rate_max = 0.5 ×`` the rate constraint's least yaw bound (and ``safety.max_rate``).
* ``speed_max = 0.5 ×`` the velocity constraint's least bound (and ``safety.max_speed``).

``"rotors"`` needs ``airframe.model = "rotors"``; ``"attitude"`` and ``"velocity"`` are tracked by the
compiled loops of :mod:`quavmj.envs.actions.inner_loops` at the physics rate (on a rotor airframe their
wrench goes through its mixer).
"""

from __future__ import annotations

import numpy as np

from quavmj.config.schema import ConfigError
from quavmj.envs.spaces import ActionMap

__all__ = ["ACTION_TYPES", "Limits", "check_action_type", "typed_map"]

ACTION_TYPES = ("wrench", "rotors", "attitude", "velocity")

#: Fractions of the constraint bounds the ±1 actions reach (module docstring).
TILT_FRACTION, RATE_FRACTION, SPEED_FRACTION = 0.8, 0.5, 0.5


def check_action_type(action_type, airframe_model: str) -> str | None:
    """The action type, or a one-line ConfigError (unknown, or ``rotors`` without rotors)."""
    if action_type is None:
        return None
    if action_type not in ACTION_TYPES:
        raise ConfigError("action_type", f"must be one of {', '.join(ACTION_TYPES)} (or None), got {action_type!r}")
    if action_type == "rotors" and airframe_model != "rotors":
        raise ConfigError("action_type", "'rotors' needs airframe.model = 'rotors' (the ideal airframe has no "
                          "rotors to command)")
    return action_type


class Limits:
    """The per-agent ``tilt_max``, ``rate_max``, ``speed_max`` of the module docstring (``(N,)`` each).

    ``lo``, ``hi``: the constraint bounds at every decision ``(decisions, N, 4, 3)`` (groups p1, p2,
    att1, att2 as ``Episode`` stacks them); ``safety``: the scenario's envelope.
    """

    def __init__(self, lo: np.ndarray, hi: np.ndarray, safety, mass: np.ndarray, g: float,
                 thrust_max: np.ndarray) -> None:
        least = np.minimum(hi, -lo).min(axis=0)  # (N, 4, 3): the tightest bound over the episode
        tilt = np.minimum(least[:, 2, 0], least[:, 2, 1])
        ratio = np.clip(mass * g / thrust_max, 0.0, 1.0)
        self.tilt_max = np.minimum.reduce([TILT_FRACTION * tilt, np.full_like(tilt, TILT_FRACTION * safety.max_tilt),
                                           np.arccos(ratio)])
        self.rate_max = RATE_FRACTION * np.minimum(least[:, 3, 2], safety.max_rate)
        self.speed_max = SPEED_FRACTION * np.minimum(least[:, 1].min(axis=1), safety.max_speed)
        for name in ("tilt_max", "rate_max", "speed_max"):
            value = getattr(self, name)
            if not (np.isfinite(value) & (value > 0)).all():
                i = int(np.argmax(~(np.isfinite(value) & (value > 0))))
                raise ConfigError("action_type", f"agent {i}: no room for actions: {name} = {value[i]:.3g} "
                                  "(a constraint bound at or below zero)")


def typed_map(kind: str, units: str, mass: np.ndarray, g: float, thrust_max: np.ndarray, torque_max: np.ndarray,
              f_max: float | None, limits: Limits) -> ActionMap:
    """The :class:`ActionMap` of action type ``kind`` (module docstring); ``mass``, ``thrust_max`` ``(N,)``."""
    n = mass.shape[0]
    hover = mass * g
    if kind == "wrench":
        return ActionMap.for_airframe("wrench", units, thrust_max, torque_max, None)
    if kind == "rotors":
        mid = np.repeat((hover / 4.0)[:, None], 4, axis=1)
        return ActionMap("rotors", units, mid, np.minimum(mid, float(f_max) - mid))
    if kind == "attitude":
        mid = np.zeros((n, 4))
        mid[:, 3] = hover
        half = np.stack([limits.tilt_max, limits.tilt_max, limits.rate_max,
                         np.minimum(hover, thrust_max - hover)], axis=1)
        return ActionMap("attitude", units, mid, half)
    half = np.stack([limits.speed_max, limits.speed_max, limits.speed_max, limits.rate_max], axis=1)
    return ActionMap("velocity", units, np.zeros((n, 4)), half)
