"""The state over the command link's known fixed delay (README §16.4).

A command computed at t_k reaches the actuator at t_k + D h. What acts until then is known: the
D commands already sent (kept in a ring buffer) through the lag model. The predictor integrates
the plant model (1) with those commands and the observers' disturbance estimates D̂ held, from
the measured state at t_k, and returns the state at t_k + D h on which the laws are evaluated
(a state predictor over a known input delay: Smith 1957; Krstić 2009, *Delay Compensation for
Nonlinear, Adaptive, and PDE Systems*, ch. 2, here on the sampled model). It also returns the
actuator's wrench at t_k + D h, from which the lag inversion starts.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quavmj.controllers.attitude import gyro_term3
from quavmj.controllers.kinematics import h_apply3, thrust_axis3

__all__ = ["lag_advance1", "predict_agent"]


@njit(cache=True, inline="always")
def lag_advance1(w, c, decay, mean):
    """One exact step of ẇ = (c − w)/τ with c held: ``(w at the step's end, the step's mean)``."""
    return c + (w - c) * decay, c + (w - c) * mean


@njit(cache=True, inline="always")
def predict_agent(i, k, D, pos, vel, euler, omega, d_p, d_a, buf, wa, decay, mean, mass, j0, j1, j2, g, h,
                  pred, wpred):
    """Agent i's (p, v, Σ, Ω) and actuator wrench after D steps into ``pred[:, i]``, ``wpred[i]``.

    ``buf (D+1,N,4)``: the command sent at step m in slot m mod (D+1) (those of steps k−D … k−1
    act over steps k … k+D−1). ``d_p``, ``d_a``: the observers' D̂ of agent i (3-tuples)."""
    p0, p1, p2 = pos[i, 0], pos[i, 1], pos[i, 2]
    v0, v1, v2 = vel[i, 0], vel[i, 1], vel[i, 2]
    s0, s1, s2 = euler[i, 0], euler[i, 1], euler[i, 2]
    w0, w1, w2 = omega[i, 0], omega[i, 1], omega[i, 2]
    a0, a1, a2, a3 = wa[i, 0], wa[i, 1], wa[i, 2], wa[i, 3]
    for j in range(D):
        slot = (k - D + j) % (D + 1)
        a0, m0 = lag_advance1(a0, buf[slot, i, 0], decay, mean)
        a1, m1 = lag_advance1(a1, buf[slot, i, 1], decay, mean)
        a2, m2 = lag_advance1(a2, buf[slot, i, 2], decay, mean)
        a3, m3 = lag_advance1(a3, buf[slot, i, 3], decay, mean)
        cphi, sphi, cth, sth = np.cos(s0), np.sin(s0), np.cos(s1), np.sin(s1)
        cpsi, spsi = np.cos(s2), np.sin(s2)
        ax = thrust_axis3(cphi, sphi, cth, sth, cpsi, spsi)
        fm = m0 / mass
        v0n = v0 + h * (fm * ax[0] + d_p[0])
        v1n = v1 + h * (fm * ax[1] + d_p[1])
        v2n = v2 + h * (fm * ax[2] - g + d_p[2])
        p0 += 0.5 * h * (v0 + v0n)
        p1 += 0.5 * h * (v1 + v1n)
        p2 += 0.5 * h * (v2 + v2n)
        v0, v1, v2 = v0n, v1n, v2n
        f = gyro_term3(w0, w1, w2, j0, j1, j2)
        w0n = w0 + h * (m1 / j0 + f[0] + d_a[0])
        w1n = w1 + h * (m2 / j1 + f[1] + d_a[1])
        w2n = w2 + h * (m3 / j2 + f[2] + d_a[2])
        sd = h_apply3(cphi, sphi, cth, sth / cth, 0.5 * (w0 + w0n), 0.5 * (w1 + w1n), 0.5 * (w2 + w2n))
        s0 += h * sd[0]
        s1 += h * sd[1]
        s2 += h * sd[2]
        w0, w1, w2 = w0n, w1n, w2n
    pred[0, i, 0], pred[0, i, 1], pred[0, i, 2] = p0, p1, p2
    pred[1, i, 0], pred[1, i, 1], pred[1, i, 2] = v0, v1, v2
    pred[2, i, 0], pred[2, i, 1], pred[2, i, 2] = s0, s1, s2
    pred[3, i, 0], pred[3, i, 1], pred[3, i, 2] = w0, w1, w2
    wpred[i, 0], wpred[i, 1], wpred[i, 2], wpred[i, 3] = a0, a1, a2, a3
