"""Command-filtered inversion of the actuator's first-order lag (README §16.3).

The actuator realises ẇ = (c − w)/τ_m (quavmj.physics.rotors: each rotor's thrust, so the wrench,
lags with τ_m when the spin-up and spin-down constants are equal). The backstepping's last virtual
control τ_d passes a first-order command filter ṫ_f = (τ_d − t_f)/η, whose output t_f and exact
rate ṫ_f are known without differentiating τ_d (Farrell, Polycarpou, Sharma & Dong 2009, IEEE TAC
54(6), eq. 6). The command

    c = ŵ + τ_m ṫ_f + g (t_f − ŵ)                 (g = λτ_m, ``lag_gain``)

gives the actuator error e_w = w − t_f the dynamics ė_w = −(g/τ_m) e_w: the wrench follows t_f,
not τ_d delayed by τ_m. ŵ is the wrench the lag model predicts at the instant c arrives.
"""

from __future__ import annotations

from numba import njit

__all__ = ["filter_rate1", "lag_inverse1"]


@njit(cache=True, inline="always")
def filter_rate1(target, state, eta):
    """ṫ_f = (τ_d − t_f)/η."""
    return (target - state) / eta


@njit(cache=True, inline="always")
def lag_inverse1(t_d, t_f, t_f_rate, w_hat, tau, gain):
    """The command c of the module docstring; with τ_m = 0 (no lag) the virtual control τ_d itself."""
    if tau <= 0.0:
        return t_d
    return w_hat + tau * t_f_rate + gain * (t_f - w_hat)
