"""The anti-windup auxiliary systems of the realizable variant (README §16.2).

For a loop whose last backstepping error obeys ė = u + ψ and whose command u is cut to u_r by the
feasible set (Δ = u_r − u), the auxiliary state ζ̇ = −cζ + Δ makes z = e − ζ obey ż = u + ψ + cζ:
the law written on z (its proportional term −k z = −k e + k ζ) never sees the part of the command
the airframe cannot give, and ζ decays at the rate c once the saturation ends (Chen, Ge & Ren 2011,
Automatica 47(3), eq. 9 and Lemma 1; Wen, Zhou, Ding & Wang 2011, IEEE TAC 56(7), eq. 8).
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["aux_advance"]


@njit(cache=True, inline="always")
def aux_advance(zeta, delta, c, h):
    """ζ over one step h with Δ held: the exact solution of ζ̇ = −cζ + Δ (c > 0)."""
    e = math.exp(-c * h)
    return zeta * e + (1.0 - e) / c * delta
