"""The aerodynamics stage (``[aerodynamics]``, rotor airframes only): rotor drag, ground effect and
downwash between agents (quavmj.physics.aerodynamics), added to this step's disturbance.

It runs after the disturbances stage, on the rotors' thrust at the start of the step
(``w.rotor_f``; at the first step, before the rotors have run, it adds nothing) and on the wind
stage's airspeed. Forces go into ``D1`` as ``F / m`` (world), moments into ``D2`` as ``J^-1 M``
(body): the observers estimate them with the rest of the disturbance, and ``dist_true_*`` log
them. Downwash is a loop over ordered pairs (O(N^2), the price of a pair force).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from quavmj.physics.aerodynamics import downwash, ground_effect, rotor_drag

__all__ = ["AeroState", "make", "aerodynamics"]


class AeroState(NamedTuple):
    """The aerodynamics stage's inputs: the rotor geometry and coefficients, which effects are on, and scratch."""

    positions: np.ndarray  # (4,3) m, rotor positions (one airframe for all agents)
    coef: np.ndarray  # (4,) k_f, k_d, k_z, prop_radius
    ground_z: float  # m
    rotor_drag: bool
    ground_effect: bool
    downwash: bool
    scratch: np.ndarray  # (6,)


def make(run) -> AeroState:
    """The stage's state from ``[aerodynamics]`` and the airframe's rotors, once per run."""
    sc = run.sc
    rotors = sc.airframe.rotors()
    a = sc.aerodynamics
    return AeroState(np.ascontiguousarray(rotors.positions), np.array([rotors.k_f, rotors.k_d, rotors.k_z,
                     rotors.prop_radius]), float(a.ground_z), bool(a.rotor_drag), bool(a.ground_effect),
                     bool(a.downwash), np.zeros(6))


@numba.njit(cache=True, inline="always")
def aerodynamics(k, w, st):
    """Rotor drag, ground effect and downwash of this step into ``D1`` / ``D2``."""
    # inlined into the loop: hands the kernel only the fields it uses (a call with all of ``w`` copies it)
    return _aerodynamics_kernel(k, w.rotor_f, w.chunk_wind, w.chunk_first, w.R, w.mass, w.inertia, w.pos, w.vel,
                                w.omega, w.D1, w.D2, st)


# Called, not inlined: compiled once (cached) and shared by every loop that enables it (pipeline.py, "Compile time")
@numba.njit(cache=True)
def _aerodynamics_kernel(k, f, chunk_wind, chunk_first, R, m, J, pos, vel, omega, D1, D2, st):
    """The work of :func:`aerodynamics`, on the fields of ``w`` it hands over."""
    if not np.isfinite(f[0, 0]):  # the rotors have not run yet
        return 0
    n = f.shape[0]
    wind = chunk_wind[k - chunk_first[0]]
    P, out = st.positions, st.scratch
    k_f, k_d, k_z, radius = st.coef[0], st.coef[1], st.coef[2], st.coef[3]
    for i in range(n):
        Fb0 = Fb1 = Fb2 = M0 = M1 = M2 = 0.0
        if st.rotor_drag:
            rotor_drag(R, vel, omega, wind, i, P, f, k_f, k_d, k_z, out)
            Fb0, Fb1, Fb2, M0, M1, M2 = out[0], out[1], out[2], out[3], out[4], out[5]
        if st.ground_effect:
            for r in range(4):
                height = pos[i, 2] + R[i, 2, 0] * P[r, 0] + R[i, 2, 1] * P[r, 1] + R[i, 2, 2] * P[r, 2] - st.ground_z
                extra = ground_effect(height, f[i, r], radius)
                Fb2 += extra
                M0 += P[r, 1] * extra
                M1 -= P[r, 0] * extra
        # body force to world, then per unit mass; body moment per unit inertia
        for c in range(3):
            D1[i, c] += (R[i, c, 0] * Fb0 + R[i, c, 1] * Fb1 + R[i, c, 2] * Fb2) / m[i]
        D2[i, 0] += M0 / J[i, 0]
        D2[i, 1] += M1 / J[i, 1]
        D2[i, 2] += M2 / J[i, 2]
    if st.downwash:
        for i in range(n):  # i below ...
            for q in range(n):  # ... q above
                dz = pos[q, 2] - pos[i, 2]
                if q == i or dz <= 0.0:
                    continue
                dx, dy = pos[q, 0] - pos[i, 0], pos[q, 1] - pos[i, 1]
                T = f[q, 0] + f[q, 1] + f[q, 2] + f[q, 3]
                D1[i, 2] -= downwash(dz, np.sqrt(dx * dx + dy * dy), T, radius, radius) / m[i]
    return 0
