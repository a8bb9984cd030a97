"""The one time-varying barrier (TBLF) helper shared by all four barriers (README §6).

Inputs are per agent and axis: the error e, the upper/lower widths k_a, k_b (> 0 while the
constraint holds) and their time derivatives. The outputs are the terms the laws
(36), (44), (57), (65) need.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["barrier_scalar"]


@njit(cache=True)
def barrier_scalar(e, ka, kb, ka_dot, kb_dot, beta, delta_k, delta_c, delta_d, clip):
    """:func:`barrier_terms` for one agent and axis (scalars): ``(k, kbar, n_inv, chi, mu, margin)``.

    This is the form the fused kernel calls; the array form loops over it.
    """
    ec = min(max(e, -clip * kb), clip * ka)  # G5
    if e > 0.0:  # s = 1
        kk = ka
        kd = ka_dot
        x = 1.0 / (delta_c * delta_c * ka * ka - ec * ec)
    else:  # s = 0
        kk = kb
        kd = kb_dot
        x = 1.0 / (delta_d * delta_d * kb * kb - ec * ec)
    b2 = 2.0 * beta
    return (kk, abs(kd / kk) + delta_k, kk * kk - ec * ec, x,
            e * x * np.tanh(e * e * x * x / b2) / b2, kk - abs(e))
