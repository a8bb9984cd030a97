"""Rotor aerodynamics beyond ideal thrust: rotor drag, ground effect, downwash between agents.

Pure kernels on one agent (or one pair), units SI. Each returns a force and a moment that the
aerodynamics stage (quavmj.simulation.stages.aero) adds to the agent's disturbance, so the
observers see them as the lumped disturbance they are. All three are off by default.

* **Rotor drag and induced inflow** (Förster 2015; rotorpy ``multirotor.py``): at each rotor hub,
  ``F_r = -w_r diag(k_d, k_d, k_z) v_hub`` in the body frame, with ``w_r = sqrt(f_r / k_f)`` the
  rotor speed and ``v_hub = R^T (v - v_wind) + omega x p_r`` the hub's airspeed; the moment is
  ``p_r x F_r``.
* **Ground effect** (Cheeseman & Bennett 1955, the classic in-ground-effect ratio of a rotor at
  height z above the ground): ``f_IGE / f = 1 / (1 - (R / 4z)^2)``, with z clipped to >= R/2 (the
  formula is not meant for z -> R/4; at R/2 the gain is 4/3). The extra thrust acts at the rotor.
* **Downwash** on a lower agent i from an upper agent j (a vertical distance dz > 0 and horizontal
  distance r apart): j's wake is a round turbulent jet. Momentum theory gives the far-wake speed of
  j's four rotors as one disk of area ``A_j = 4 pi R_j^2``: ``v_w = 2 sqrt(T_j / (2 rho A_j))``,
  contracted to the radius ``r_w = R_eq / sqrt(2)`` with ``R_eq = 2 R_j``. Beyond the contraction
  it spreads as a self-similar round jet (Pope, *Turbulent Flows* 2000, §5.1: centreline speed
  ``U_c = v_w min(1, B d / dz)`` with B = 5.8 and d = 2 r_w; half-width ``r_1/2 = max(r_w, S dz)``
  with S = 0.094; Gaussian profile ``u = U_c exp(-ln 2 (r / r_1/2)^2)``). The lower agent's rotor
  disks meet it as a flat plate (C_D = 1): ``F_z = -1/2 rho C_D A_i u^2``. For equal airframes
  directly below, near the upper one, the force is ``T_j`` itself (all of the jet's momentum flux)
  and it decays with both distances; it is zero side by side (dz <= 0). A first-order estimate,
  with every constant cited; it has not been fitted to a measurement.
"""

from __future__ import annotations

import math

import numba

__all__ = ["AIR_DENSITY", "rotor_drag", "ground_effect", "downwash"]

AIR_DENSITY = 1.225  # kg/m^3
JET_B, JET_S, PLATE_CD = 5.8, 0.094, 1.0  # Pope 2000 §5.1 round jet; flat plate drag coefficient
LN2, SQRT2 = math.log(2.0), math.sqrt(2.0)


@numba.njit(cache=True, inline="always")
def rotor_drag(R, vel, omega, wind, i, positions, thrusts, k_f, k_d, k_z, out):
    """Agent i's body-frame force and moment of rotor drag: ``out (6,)`` = (F_b, M_b) [N, N m].

    Agent-first arrays: ``R (N,3,3)`` body to world, ``vel (N,3)`` world [m/s], ``omega (N,3)`` body
    [rad/s], ``wind (N,3)`` world [m/s], ``thrusts (N,4)`` [N]; ``positions (4,3)`` [m]."""
    ax, ay, az = vel[i, 0] - wind[i, 0], vel[i, 1] - wind[i, 1], vel[i, 2] - wind[i, 2]
    bx = R[i, 0, 0] * ax + R[i, 1, 0] * ay + R[i, 2, 0] * az  # R^T (v - wind)
    by = R[i, 0, 1] * ax + R[i, 1, 1] * ay + R[i, 2, 1] * az
    bz = R[i, 0, 2] * ax + R[i, 1, 2] * ay + R[i, 2, 2] * az
    wx, wy, wz = omega[i, 0], omega[i, 1], omega[i, 2]
    for c in range(6):
        out[c] = 0.0
    for r in range(4):
        px, py, pz = positions[r, 0], positions[r, 1], positions[r, 2]
        hx = bx + wy * pz - wz * py  # + omega x p
        hy = by + wz * px - wx * pz
        hz = bz + wx * py - wy * px
        w = math.sqrt(max(thrusts[i, r], 0.0) / k_f)
        fx, fy, fz = -w * k_d * hx, -w * k_d * hy, -w * k_z * hz
        out[0] += fx
        out[1] += fy
        out[2] += fz
        out[3] += py * fz - pz * fy
        out[4] += pz * fx - px * fz
        out[5] += px * fy - py * fx


@numba.njit(cache=True, inline="always")
def ground_effect(height, thrust, prop_radius):
    """Extra thrust [N] of a rotor giving ``thrust`` at ``height`` [m] above the ground."""
    z = max(height, 0.5 * prop_radius)
    q = prop_radius / (4.0 * z)
    return thrust * (1.0 / (1.0 - q * q) - 1.0)


@numba.njit(cache=True, inline="always")
def downwash(dz, r, thrust_upper, radius_upper, radius_lower):
    """Downward force [N] (returned positive) on an agent ``dz`` [m] below and ``r`` [m] beside an
    agent of collective thrust ``thrust_upper`` [N]; rotor radii in m. Zero for ``dz <= 0``, and
    beyond four half-widths of the jet (where it is below 2^-32 of the centreline's)."""
    if dz <= 0.0 or thrust_upper <= 0.0:
        return 0.0
    r_w = SQRT2 * radius_upper  # the contracted wake of the equivalent disk of radius 2 R
    half = max(r_w, JET_S * dz)
    if r > 4.0 * half:  # the test first: most pairs of a large formation end here
        return 0.0
    area_upper = 4.0 * math.pi * radius_upper * radius_upper
    v_w = 2.0 * math.sqrt(thrust_upper / (2.0 * AIR_DENSITY * area_upper))
    u_c = v_w * min(1.0, JET_B * 2.0 * r_w / dz)
    u = u_c * math.exp(-LN2 * (r / half) ** 2)
    area_lower = 4.0 * math.pi * radius_lower * radius_lower
    return 0.5 * AIR_DENSITY * PLATE_CD * area_lower * u * u
