"""The airframe's feasible wrench set and the projection of a command onto it (README §16.1).

A rotor airframe realises ``w = (F, τx, τy, τz) = A f`` for rotor thrusts ``f ∈ [0, f_max]⁴``
(quavmj.physics.rotors documents A; the controller gets ``A⁻¹`` and ``f_max`` as plain numbers
through ``interface.Airframe``). :func:`project_rotors` returns the command the airframe's mixer
would realise, in the same priority (the collective thrust first, then roll/pitch with their
direction kept, then yaw on what is left), so the controller knows exactly the wrench that acts.
The ideal airframe's set is the box ``[0, F_max] × Π[−τ_max, τ_max]`` (:func:`project_box`).
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["largest_step", "project_box", "project_rotors"]


@njit(cache=True, inline="always")
def largest_step(base, direction, f_max, scale_max):
    """Largest s in [0, scale_max] with ``base[r] + s·direction[r]`` in [0, f_max] for the 4 rotors."""
    s = scale_max
    for r in range(4):
        d = direction[r]
        if d > 0.0:
            s = min(s, (f_max - base[r]) / d)
        elif d < 0.0:
            s = min(s, base[r] / -d)
    return max(s, 0.0)


@njit(cache=True, inline="always")
def project_rotors(F, tx, ty, tz, Ainv, f_max, i, work):
    """Agent i's command ``(F, τ)`` projected onto its rotors' feasible set: ``(F', τx', τy', τz')``.

    ``Ainv (N,4,4)``, ``f_max`` [N] per rotor, ``work (3,4)`` scratch. Inside the set the command is
    returned unchanged; outside, F' is the largest thrust in [0, F] with zero torque feasible, then
    (τx, τy) are scaled by the largest s ∈ [0,1], then τz by the largest t ∈ [0,1]."""
    if not (math.isfinite(F) and math.isfinite(tx) and math.isfinite(ty) and math.isfinite(tz)):
        return 0.0, 0.0, 0.0, 0.0
    inside = True
    for r in range(4):
        v = Ainv[i, r, 0] * F + Ainv[i, r, 1] * tx + Ainv[i, r, 2] * ty + Ainv[i, r, 3] * tz
        if not (-1e-12 <= v <= f_max + 1e-12):
            inside = False
    if inside:
        return F, tx, ty, tz
    for r in range(4):
        work[0, r] = 0.0
        work[1, r] = Ainv[i, r, 0]
    Fc = largest_step(work[0], work[1], f_max, max(F, 0.0))
    for r in range(4):
        work[0, r] = Ainv[i, r, 0] * Fc
        work[1, r] = Ainv[i, r, 1] * tx + Ainv[i, r, 2] * ty
        work[2, r] = Ainv[i, r, 3] * tz
    s = largest_step(work[0], work[1], f_max, 1.0)
    for r in range(4):
        work[0, r] += s * work[1, r]
    t = largest_step(work[0], work[2], f_max, 1.0)
    return Fc, s * tx, s * ty, t * tz


@njit(cache=True, inline="always")
def project_box(F, tx, ty, tz, F_max, t_max0, t_max1, t_max2):
    """The ideal airframe's set: F in [0, F_max], each |τ_c| ≤ τ_max,c (its own clip, per component)."""
    if not (math.isfinite(F) and math.isfinite(tx) and math.isfinite(ty) and math.isfinite(tz)):
        return 0.0, 0.0, 0.0, 0.0
    return (min(max(F, 0.0), F_max), min(max(tx, -t_max0), t_max0), min(max(ty, -t_max1), t_max1),
            min(max(tz, -t_max2), t_max2))
