"""State constraints of README §3: time-varying upper and lower bounds per agent and axis.

Each bound is ``b(t) = const + sin_amp·sin(sin_freq·t + sin_phase) + exp_amp·exp(−exp_rate·t)``
with its analytic derivative. Groups: ``p1`` position (relative to the leader:
π̄^{p1} = y₀(t) + upper(t)), ``p2`` velocity, ``att1`` Euler angles, ``att2`` body rates.
The controller evaluates them per step (``bound_value``, compiled); the runner evaluates
them post hoc for margins (``StateConstraints.evaluate``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Sequence, Union

import numpy as np
from numba import njit

__all__ = [
    "GROUPS",
    "AXES",
    "Bound",
    "ConstraintGroup",
    "StateConstraints",
    "bound_value",
    "evaluate_bounds",
    "PAPER_HALF_WIDTH",
]

GROUPS = ("p1", "p2", "att1", "att2")
AXES = {"p1": ("x", "y", "z"), "p2": ("vx", "vy", "vz"), "att1": ("roll", "pitch", "yaw"),
        "att2": ("p", "q", "r")}
_FIELDS = ("const", "sin_amp", "sin_freq", "sin_phase", "exp_amp", "exp_rate")

#: Half widths of the paper's position boxes around y_i^d (README §3): |x−x^d|,|y−y^d| < 4, |z−z^d| < 2.
PAPER_HALF_WIDTH = (4.0, 4.0, 2.0)

Num = Union[float, Sequence[float], Sequence[Sequence[float]]]


def _broadcast(name: str, value, n: int) -> np.ndarray:
    """Scalar, per-axis (3,), per-agent (N,) or (N,3) → (N,3) float; ValueError naming agent."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        out = np.full((n, 3), float(a))
    elif a.shape == (3,):
        out = np.broadcast_to(a, (n, 3)).copy()
    elif a.shape == (n,):
        out = np.repeat(a[:, None], 3, axis=1)
    elif a.shape == (n, 3):
        out = a.copy()
    else:
        raise ValueError(f"{name}: shape {a.shape} does not broadcast to ({n}, 3)")
    bad = ~np.isfinite(out)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise ValueError(f"{name}: non-finite value for agent {i}, axis {j}")
    return out


@dataclass(frozen=True)
class Bound:
    """One bound ``b(t) = const + sin_amp·sin(sin_freq·t + sin_phase) + exp_amp·exp(−exp_rate·t)``.

    Each field is a scalar, a per-axis 3-list, a per-agent N-list or an (N,3) nested list.
    """

    const: Num = 0.0
    sin_amp: Num = 0.0
    sin_freq: Num = 0.0
    sin_phase: Num = 0.0
    exp_amp: Num = 0.0
    exp_rate: Num = 0.0

    def pack(self, n: int, name: str = "bound") -> np.ndarray:
        """The six coefficient arrays as one ``(6, N, 3)`` float array."""
        return np.stack([_broadcast(f"{name}.{f}", getattr(self, f), n) for f in _FIELDS])

    def value(self, t: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """b(t), ḃ(t) for times ``(K,)`` → ``(K, N, 3)`` each."""
        c = self.pack(n)
        return _eval_np(c, np.asarray(t, dtype=float))


@dataclass(frozen=True)
class ConstraintGroup:
    """Upper and lower bound of one constrained state group."""

    upper: Bound = field(default_factory=Bound)
    lower: Bound = field(default_factory=Bound)


def _eval_np(c: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    tt = t[:, None, None]
    arg = c[2] * tt + c[3]
    ex = np.exp(-c[5] * tt)
    b = c[0] + c[1] * np.sin(arg) + c[4] * ex
    bd = c[1] * c[2] * np.cos(arg) - c[4] * c[5] * ex
    return b, bd


def _sym(upper: Bound) -> ConstraintGroup:
    neg = {f: (0.0 - np.asarray(getattr(upper, f), float)).tolist()  # 0.0 - x: no -0.0 in files
           for f in ("const", "sin_amp", "exp_amp")}
    return ConstraintGroup(upper=upper, lower=dataclasses.replace(upper, **neg))


@dataclass(frozen=True)
class StateConstraints:
    """The four constraint groups of README §3 (p1 relative to the leader y₀)."""

    p1: ConstraintGroup
    p2: ConstraintGroup
    att1: ConstraintGroup
    att2: ConstraintGroup

    @classmethod
    def paper(cls, offsets) -> "StateConstraints":
        """README §3: boxes ±(4,4,2) around y_i^d = y₀ + χ_i, |v| < 4 + sin 0.4t,
        |φ|,|θ| < π/6, |ψ| < π, |Ω| < 4 + 10e^{−t}."""
        chi = np.asarray(offsets, dtype=float)
        if chi.ndim != 2 or chi.shape[1] != 3:
            raise ValueError(f"offsets: shape {chi.shape}, expected (N, 3)")
        hw = np.asarray(PAPER_HALF_WIDTH)
        p1 = ConstraintGroup(upper=Bound(const=(chi + hw).tolist()), lower=Bound(const=(chi - hw).tolist()))
        p2 = _sym(Bound(const=4.0, sin_amp=1.0, sin_freq=0.4))
        att1 = _sym(Bound(const=(np.pi / 6, np.pi / 6, np.pi)))
        att2 = _sym(Bound(const=4.0, exp_amp=10.0, exp_rate=1.0))
        return cls(p1=p1, p2=p2, att1=att1, att2=att2)

    def pack(self, n: int, name: str = "constraints") -> np.ndarray:
        """All coefficients as one ``(4 groups, 2 [upper, lower], 6, N, 3)`` array for the kernel."""
        out = np.empty((4, 2, 6, n, 3))
        for gi, g in enumerate(GROUPS):
            grp = getattr(self, g)
            out[gi, 0] = grp.upper.pack(n, f"{name}.{g}.upper")
            out[gi, 1] = grp.lower.pack(n, f"{name}.{g}.lower")
        return out

    def evaluate(self, t, leader, n: int | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Absolute bounds over time: ``{group: (lo (K,N,3), hi (K,N,3))}``.

        Args:
            t: times ``(K,)``; leader: leader positions y₀ ``(K, 3)`` (added to p1 only).
            n: number of agents (default: inferred from the p1 upper constants).
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        leader = np.asarray(leader, dtype=float).reshape(t.shape[0], 3)
        if n is None:
            n = np.atleast_2d(np.asarray(self.p1.upper.const, float)).shape[0]
        c = self.pack(n)
        out = {}
        for gi, g in enumerate(GROUPS):
            hi, _ = _eval_np(c[gi, 0], t)
            lo, _ = _eval_np(c[gi, 1], t)
            if g == "p1":
                hi = hi + leader[:, None, :]
                lo = lo + leader[:, None, :]
            out[g] = (lo, hi)
        return out


@njit(cache=True)
def bound_value(cons: np.ndarray, group: int, side: int, t: float):
    """Kernel form: b(t), ḃ(t) ``(N, 3)`` for ``group`` (0 p1 … 3 att2) and ``side`` (0 upper, 1 lower).

    p1 values are relative to the leader (U_i, L_i of README §3).
    """
    c = cons[group, side]
    arg = c[2] * t + c[3]
    ex = np.exp(-c[5] * t)
    b = c[0] + c[1] * np.sin(arg) + c[4] * ex
    bd = c[1] * c[2] * np.cos(arg) - c[4] * c[5] * ex
    return b, bd


@njit(cache=True)
def evaluate_bounds(cons: np.ndarray, t: float, out: np.ndarray) -> None:
    """Kernel form for all groups at once: ``out[group, side] = (b(t), ḃ(t))``, ``(4, 2, 2, N, 3)``.

    One scalar loop; a sinusoid or exponential with zero amplitude is skipped, so the paper's
    bounds cost 72 transcendental calls per step at N = 4 instead of 288, and 4 with the reuse
    below (independent of N).
    """
    n = cons.shape[3]
    # Agents and axes usually share a frequency/phase or a rate: reuse the last sin/cos/exp
    # when its argument is equal (same value, so the same result; 9 µs → <1 µs per step at N = 64).
    last_w = last_ph = last_r = np.nan
    sn = cs = ex1 = 0.0
    for g in range(cons.shape[0]):
        for side in range(2):
            for i in range(n):
                for c in range(3):
                    b = cons[g, side, 0, i, c]
                    bd = 0.0
                    amp = cons[g, side, 1, i, c]
                    if amp != 0.0:
                        w = cons[g, side, 2, i, c]
                        ph = cons[g, side, 3, i, c]
                        if not (w == last_w and ph == last_ph):
                            arg = w * t + ph
                            sn = np.sin(arg)
                            cs = np.cos(arg)
                            last_w, last_ph = w, ph
                        b += amp * sn
                        bd += amp * w * cs
                    amp = cons[g, side, 4, i, c]
                    if amp != 0.0:
                        r = cons[g, side, 5, i, c]
                        if r != last_r:
                            ex1 = np.exp(-r * t)
                            last_r = r
                        ex = amp * ex1
                        b += ex
                        bd -= r * ex
                    out[g, side, 0, i, c] = b
                    out[g, side, 1, i, c] = bd
