"""Units and meanings of the scenario keys whose dataclasses live in ``quavmj.controllers``.

The testbed's own scenario dataclasses carry theirs on the field (``quavmj.config.schema.key``);
the controller's parameter classes stay free of testbed helpers (controllers/ imports numpy and
numba only), so their entries are kept here, one table per class, beside the scenario's
``[controller]`` and ``[constraints]`` specs. ``"@"`` as a unit means "the unit of the constraint
group" (m, m/s, rad or rad/s). tests/config/test_scenario_reference.py fails when a field has no entry.
"""

from __future__ import annotations

from quavmj.controllers.constraints import Bound, ConstraintGroup
from quavmj.controllers.params import (
    AttitudeGains,
    ControllerGains,
    FilterParams,
    GuardParams,
    ObserverParams,
    PositionGains,
    TriggerParams,
)
from quavmj.controllers.realizable.params import RealizableParams

__all__ = ["DOCS"]

PER = "scalar, (N,) or (N,3)"



def _backstepping(loop: str, gains: tuple[str, str], betas: tuple[str, str], eqs: tuple[str, str, str],
                  sub: str) -> dict[str, tuple[str, str, str]]:
    """The position and attitude loops' tables: the same gains of the paper's two backstepping loops."""
    outer, inner = ("position", "velocity") if loop == "position" else ("attitude", "rate")
    table = {gains[0]: ("1/s", PER, f"{outer} backstepping gain {gains[0]} ({eqs[0]})"),
             gains[1]: ("1/s", PER, f"{inner} backstepping gain {gains[1]} ({eqs[1]})")}
    table.update({b: ("", PER, f"TBLF weight {b}") for b in betas})
    table.update({"delta_k": ("", PER, f"adaptive law leakage delta_k ({eqs[2]})"),
                  "delta_c": ("", PER, f"adaptive law gain delta_c ({eqs[2]})"),
                  "delta_d": ("", PER, f"adaptive law gain delta_d ({eqs[2]})"),
                  "chibar": ("", PER, f"chi-bar_{sub} of ({eqs[1]})"),
                  "rho": ("", PER, f"rho_{sub} of ({eqs[1]})")})
    return table


#: class -> field -> (unit, shape, one-line meaning)
DOCS: dict[type, dict[str, tuple[str, str, str]]] = {
    ControllerGains: {
        "psi_d": ("rad", "scalar or (N,)", "desired yaw psi_d"),
        "literal_signs": ("", "", "the paper's + signs in (44)/(65) (diverges; correction #5)"),
        "variant": ("", "", "paper (the published design) or realizable (feasible commands, anti-windup, lag "
                    "inversion, delay predictor: controllers/README.md §16)"),
    },
    RealizableParams: {
        "eta_cmd": ("s", "scalar", "time constant of the command filter on the torque (§16.3), >= dt"),
        "lag_gain": ("", "scalar", "rate of the actuator error in units of 1/tau_m (1: exact lag inverse)"),
        "aw_rate": ("1/s", "scalar", "decay rate c of the anti-windup auxiliary systems (§16.2)"),
        "aw_gain": ("", "scalar", "share of the auxiliary state the laws take back (1: k zeta)"),
        "predictor": ("", "", "predict the state over the command link's fixed delay (§16.4)"),
        "thrust_lead": ("", "scalar", "largest lead tau_m/eta of the thrust's lag inversion (its filter: "
                        "max(eta_cmd, tau_m/thrust_lead), §16.3; 0: thrust not inverted)"),
        "trigger_budget": ("m", "scalar", "position error the attitude AETM may cost at worst: sets its floor chi "
                           "from the loop gains where chi is the paper's (§16.7; 0: the paper's chi)"),
    },
    ObserverParams: {
        "gamma": ("", "(3,) or (N,3)", "ESO gains (g1, g2, g3), L_j = g_j eps^j (must be Hurwitz)"),
        "kappa": ("1/s", "scalar or (N,)", "growth rate kappa of the time-varying gain eps(t), (14)"),
        "eps0": ("", "scalar or (N,)", "final gain eps0 of (14)"),
        "mode": ("", "", "tgeso (eps(t) of (14)) or fixed (eps = eps0, the comparison ESO)"),
        "gain_form": ("", "", "power (L_j = g_j eps^j) or linear (L_j = g_j eps)"),
        "init": ("", "", "warm (from the measured state) or cold (all zero)"),
        "disc": ("", "", "discretisation: trap (matches RK4), semi (MuJoCo Euler) or euler (errata only)"),
        "innovation": ("", "", "hinv (M = H^-1, correction #16) or identity (M = I)"),
        "allow_non_hurwitz": ("", "", "run gains that fail the Routh test anyway"),
    },
    PositionGains: _backstepping("position", ("k1", "k2"), ("beta1", "beta2"), ("36", "44", "45"), "p"),
    AttitudeGains: _backstepping("attitude", ("k3", "k4"), ("beta3", "beta4"), ("57", "65", "66"), "Theta"),
    TriggerParams: {
        "mode": ("", "", "aetm (adaptive event trigger), fixed (fixed threshold) or time (every step)"),
        "chi": ("", "scalar or (N,)", "AETM threshold floor chi"),
        "sigma1": ("", "scalar or (N,)", "AETM sigma1 of chi + sigma1 / (alpha |e1| + sigma2)"),
        "sigma2": ("", "scalar or (N,)", "AETM sigma2"),
        "alpha": ("", "scalar or (N,)", "AETM alpha"),
        "threshold": ("", "scalar or (N,)", "threshold of mode = fixed"),
    },
    FilterParams: {
        "eta_p": ("s", PER, "time constant of the position DSC filter (41); >= physics.timestep"),
        "eta_att1": ("s", PER, "time constant of the attitude DSC filter (55)"),
        "eta_att2": ("s", PER, "time constant of the rate DSC filter (62)"),
    },
    GuardParams: {
        "tilt_clamp": ("", "", "G1: clamp the commanded tilt at tilt_max"),
        "tilt_max": ("rad", "scalar or (N,)", "G1's tilt limit (< pi/2)"),
        "u3_min": ("", "scalar or (N,)", "G2: floor of the vertical command, a fraction of g"),
        "ref_clip": ("", "", "G3: fraction of the velocity and rate bounds a reference may reach"),
        "barrier_clip": ("", "", "G5: fraction of the barrier width the error may reach"),
    },
    ConstraintGroup: {
        "upper": ("@", "", "upper bound b(t)"),
        "lower": ("@", "", "lower bound b(t)"),
    },
    Bound: {
        "const": ("@", "scalar, (3,), (N,) or (N,3)", "constant part of b(t) = const + sin_amp sin(sin_freq t + "
                  "sin_phase) + exp_amp exp(-exp_rate t)"),
        "sin_amp": ("@", "scalar, (3,), (N,) or (N,3)", "amplitude of the sine part"),
        "sin_freq": ("rad/s", "scalar, (3,), (N,) or (N,3)", "frequency of the sine part"),
        "sin_phase": ("rad", "scalar, (3,), (N,) or (N,3)", "phase of the sine part"),
        "exp_amp": ("@", "scalar, (3,), (N,) or (N,3)", "amplitude of the decaying part"),
        "exp_rate": ("1/s", "scalar, (3,), (N,) or (N,3)", "decay rate of the decaying part"),
    },
}
