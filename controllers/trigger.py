"""Event triggers of (45), (66) and README §9: adaptive (AETM), fixed threshold, time-driven.

One transmission = one update of one agent's held 3-vector (u_p or u_Θ); the first step always
transmits. :func:`trigger_stage` is the stage both loops of the compiled controller run (README
§11 steps 6 and 9), on the columns of their own signals; :func:`trigger_decide` is its rule.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quavmj.controllers.rows import TRG

__all__ = ["MODE_AETM", "MODE_FIXED", "MODE_TIME", "TRIGGER_MODES", "trigger_stage", "trigger_decide",
           "error_norm"]

MODE_AETM, MODE_FIXED, MODE_TIME = 0, 1, 2
TRIGGER_MODES = {"aetm": MODE_AETM, "fixed": MODE_FIXED, "time": MODE_TIME}


@njit(cache=True)
def trigger_decide(d0, d1, d2, en, mode, chi, sigma1, sigma2, alpha, threshold, first):
    """The rule for one agent: given ω − u = (d0, d1, d2) and ‖e₁‖₂ = ``en``, returns
    ``(fire, ‖ω − u‖₂, threshold)``. AETM: ‖ω − u‖₂ ≥ χ + σ₁/(α‖e₁‖₂ + σ₂); fixed:
    ‖ω − u‖₂ ≥ threshold; time-driven and the first step: always."""
    err = np.sqrt(d0 ** 2 + d1 ** 2 + d2 ** 2)
    if mode == 0:
        thr = chi + sigma1 / (alpha * en + sigma2)
    elif mode == 1:
        thr = threshold
    else:
        thr = 0.0
    return first or mode == 2 or err >= thr, err, thr


@njit(cache=True)
def error_norm(e0, e1, e2):
    """‖e‖₂ of one agent's 3-vector, as the AETM threshold uses it."""
    return np.sqrt(e0 ** 2 + e1 ** 2 + e2 ** 2)


@njit(cache=True, inline="always")  # inlined into formation_step: no call per stage
def trigger_stage(first, T, signals, col_e, col_w, u, counts, col_fired, col_err, col_thr, col_count):
    """Decide, per agent, whether to transmit ω → u (in place) and count it (``counts (N,)``).

    ``T`` is the loop's :class:`~quavmj.controllers.records.TriggerRecord`; the loop's error e
    (for the AETM threshold) and its continuous command ω are the 3 columns of ``signals`` from
    ``col_e`` and ``col_w``. Writes 1/0 transmitted, ‖ω − u‖₂ before the update, the threshold
    and the running count into the columns ``col_fired``, ``col_err``, ``col_thr``, ``col_count``.
    """
    q = T.params
    for i in range(u.shape[0]):
        en = error_norm(signals[i, col_e], signals[i, col_e + 1], signals[i, col_e + 2])
        fire, err, thr = trigger_decide(
            signals[i, col_w] - u[i, 0], signals[i, col_w + 1] - u[i, 1], signals[i, col_w + 2] - u[i, 2],
            en, T.mode, q[TRG.chi, i], q[TRG.sigma1, i], q[TRG.sigma2, i], q[TRG.alpha, i], q[TRG.threshold, i],
            first)
        if fire:
            counts[i] += 1
            for c in range(3):
                u[i, c] = signals[i, col_w + c]
        signals[i, col_fired] = 1.0 if fire else 0.0
        signals[i, col_err] = err
        signals[i, col_thr] = thr
        signals[i, col_count] = counts[i]
