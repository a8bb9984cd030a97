"""The measure stage: the summary's metrics taken at every physics step, whatever is logged.

``output.log_every`` thins what ``timeseries.npz`` keeps (the paper scenario logs every 10th
step); the metrics of ``summary.json`` must not depend on it. So this stage, in every run, keeps
at full rate:

* the tracking error ``|p_i - y_i^d|`` [m] of every step, ``(steps, N)`` (a run that ends early
  takes its metrics over its second half, known only at the end: the window is cut afterwards);
* per agent and constraint group (``p1`` position, ``p2`` velocity, ``att1`` Euler angles,
  ``att2`` body rates; controllers/README.md §3) the tightest margin ``min(hi - x, x - lo)`` over
  axes and time, and the first step it is negative;
* every transmission of every controller loop: ``(steps, N, loops)`` flags (``transmit_<loop>``
  in the npz, one row per physics step), from which the inter-event times are exact.

The bounds are evaluated in the step by the controller package's own kernel
(``evaluate_bounds``), the formula the TBLF backstepping uses.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from quavmj.controllers.constraints import evaluate_bounds
from quavmj.simulation.compose import build_constraints

__all__ = ["MeasureState", "make", "measure", "events"]

#: Constraint groups in the order of the kernel's ``(N, 4)`` arrays (controllers/README.md §3).
GROUPS = ("p1", "p2", "att1", "att2")


class MeasureState(NamedTuple):
    """The full-rate metrics of ``summary.json``: tracking error, constraint margins and transmissions at
    every step."""

    cons: np.ndarray  # (4, 2, 6, N, 3) packed bounds (quavmj.controllers.constraints.StateConstraints.pack)
    bounds: np.ndarray  # (4, 2, 2, N, 3) b(t), b'(t) of this step (scratch)
    track_err: np.ndarray  # (steps, N) m, |p - y^d| of every step
    min_margin: np.ndarray  # (N, 4) the tightest margin so far per group (m, m/s, rad, rad/s)
    first_bad: np.ndarray  # (N, 4) int64, the first step with a negative margin, -1 if none
    transmit: np.ndarray  # (steps, N, loops) bool, the loop transmitted at that step


def make(run) -> MeasureState:
    """The stage's state: the scenario's packed constraints and full-rate arrays of ``steps`` rows."""
    sc = run.sc
    n = sc.n
    loops = len(tuple(getattr(run.controller, "loops", ())))
    cons = np.ascontiguousarray(build_constraints(sc).pack(n))
    return MeasureState(cons, np.zeros((4, 2, 2, n, 3)), np.zeros((sc.steps, n)), np.full((n, 4), np.inf),
                        np.full((n, 4), -1, np.int64), np.zeros((sc.steps, n, loops), np.bool_))


@numba.njit(cache=True)
def _margin(x, lo, hi, i, leader, shifted):
    """min over axes of ``min(hi - x, x - lo)`` for agent ``i``; ``shifted``: the bounds are
    relative to the leader (group p1), as ``StateConstraints.evaluate`` adds it."""
    m = np.inf
    for c in range(3):
        if shifted:
            up = (hi[i, c] + leader[c]) - x[i, c]
            dn = x[i, c] - (lo[i, c] + leader[c])
        else:
            up = hi[i, c] - x[i, c]
            dn = x[i, c] - lo[i, c]
        m = min(m, min(up, dn))
    return m


@numba.njit(cache=True, inline="always")
def measure(k, w, st):
    """Tracking error, constraint margins and transmissions of step ``k`` (the state it starts from)."""
    pos, leader, off = w.pos, w.leader_pos[k], w.offsets
    n = pos.shape[0]
    for i in range(n):
        d0 = pos[i, 0] - (leader[0] + off[i, 0])
        d1 = pos[i, 1] - (leader[1] + off[i, 1])
        d2 = pos[i, 2] - (leader[2] + off[i, 2])
        st.track_err[k, i] = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    evaluate_bounds(st.cons, k * w.h, st.bounds)
    b = st.bounds  # [group, side (0 upper, 1 lower), 0 = value]
    for i in range(n):
        for g in range(4):
            if g == 0:
                m = _margin(pos, b[0, 1, 0], b[0, 0, 0], i, leader, True)
            elif g == 1:
                m = _margin(w.vel, b[1, 1, 0], b[1, 0, 0], i, leader, False)
            elif g == 2:
                m = _margin(w.euler, b[2, 1, 0], b[2, 0, 0], i, leader, False)
            else:
                m = _margin(w.omega, b[3, 1, 0], b[3, 0, 0], i, leader, False)
            if m < st.min_margin[i, g]:
                st.min_margin[i, g] = m
            if m < 0.0 and st.first_bad[i, g] < 0:
                st.first_bad[i, g] = k
    if k % w.control_every == 0:
        tr = w.transmitted
        for i in range(n):
            for j in range(tr.shape[1]):
                st.transmit[k, i, j] = tr[i, j] > 0.5
    return 0


def events(run, st: MeasureState, k_end: int) -> dict[str, np.ndarray]:
    """The full-rate arrays of the npz: ``transmit_<loop>`` ``(k_end, N)`` bool, row k = step k."""
    loops = tuple(getattr(run.controller, "loops", ()))
    return {f"transmit_{loop}": np.ascontiguousarray(st.transmit[:k_end, :, j]) for j, loop in enumerate(loops)}
