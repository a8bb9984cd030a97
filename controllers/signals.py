"""The columns of the formation controller's ``signals`` array ``(N, S)``: what it logs.

Every stage writes its outputs into named columns; a later stage that needs a 3-vector of an
earlier one (e₁, α₁, Σ_d, …) reads it from there, so the stages share no temporaries.
``SIGNAL_LAYOUT`` maps each name to its columns; the ``C_*`` constants are the first column
of each, compile-time constants inside the kernels.
"""

from __future__ import annotations

__all__ = ["SIGNAL_LAYOUT", "N_SIGNALS", "layout"]

_SIGNALS = (
    ("e1", 3), ("e2", 3), ("e_att1", 3), ("e_att2", 3),
    ("alpha1", 3), ("alpha_p2", 3), ("alpha_att1", 3), ("alpha_att2", 3),
    ("omega_p", 3), ("u_p", 3), ("omega_att", 3), ("u_att", 3),
    ("sigma_d", 3), ("dist_est_p", 3), ("dist_est_att", 3),
    ("margin_p1", 3), ("margin_p2", 3), ("margin_att1", 3), ("margin_att2", 3),
    ("trigger_p", 1), ("trigger_att", 1), ("trig_err_p", 1), ("trig_thr_p", 1),
    ("trig_err_att", 1), ("trig_thr_att", 1), ("count_p", 1), ("count_att", 1),
    ("eps_p", 1), ("eps_att", 1), ("thrust", 1),
)


def layout(signals: tuple[tuple[str, int], ...]) -> tuple[dict[str, slice], int]:
    """``((name, width), …)`` → (name → its columns, total width): a controller's ``signal_layout``."""
    out, c = {}, 0
    for name, w in signals:
        out[name] = slice(c, c + w)
        c += w
    return out, c


#: name → columns of ``signals``. margin_* are k − |e| of the four barriers (p1 on the
#: consensus error e₁, p2 on e₂, att1 on e_Θ1, att2 on e_Θ2).
SIGNAL_LAYOUT, N_SIGNALS = layout(_SIGNALS)
_c = {k: v.start for k, v in SIGNAL_LAYOUT.items()}
C_E1, C_E2, C_EA1, C_EA2 = _c["e1"], _c["e2"], _c["e_att1"], _c["e_att2"]
C_A1, C_AP2, C_AA1, C_AA2 = _c["alpha1"], _c["alpha_p2"], _c["alpha_att1"], _c["alpha_att2"]
C_WP, C_UP, C_WA, C_UA = _c["omega_p"], _c["u_p"], _c["omega_att"], _c["u_att"]
C_SD, C_DP, C_DA = _c["sigma_d"], _c["dist_est_p"], _c["dist_est_att"]
C_M1, C_M2, C_M3, C_M4 = _c["margin_p1"], _c["margin_p2"], _c["margin_att1"], _c["margin_att2"]
C_TP, C_TA, C_EP, C_HP = _c["trigger_p"], _c["trigger_att"], _c["trig_err_p"], _c["trig_thr_p"]
C_EA, C_HA, C_NP, C_NA = _c["trig_err_att"], _c["trig_thr_att"], _c["count_p"], _c["count_att"]
C_XP, C_XA, C_F = _c["eps_p"], _c["eps_att"], _c["thrust"]
