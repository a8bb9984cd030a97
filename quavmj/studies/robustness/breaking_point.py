"""Where a controller breaks along an axis: hold fractions per value, the bracket, the next value
to bisect at, and a confidence statement from the seed count. Pure functions of the study's rows.

Definitions (docs/studies/robustness.md):

* a run **holds** a verdict (its constraints, its tracking, its stability) when its row says so
  (``holds_<verdict>``, computed once by :mod:`quavmj.studies.robustness.verdicts` from the run's
  metrics); each verdict has its own breaking point;
* a value **holds** when at least ``hold_fraction`` of its valid runs hold (a run that raised or a
  value the scenario rejected has no verdict: it counts neither way);
* the **breaking point** is the largest tested value ``lo`` such that every tested value up to it
  holds; ``hi`` is the first tested value above it that does not. With every value holding it is
  *beyond the range*; with the first failing, *below the range*. A value above ``hi`` that holds
  again is reported (``non_monotone``), never silently used;
* bisection tests a value between ``lo`` and ``hi`` (the geometric mean on a log axis) until
  ``hi - lo <= precision * lo`` or the axis's quantum is reached.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

from scipy.stats import beta

__all__ = ["Level", "Bracket", "levels", "bracket", "converged", "next_value", "lower_bound", "upper_bound", "interval"]

#: One-sided confidence of the statements made about a hold fraction.
CONFIDENCE = 0.95


@dataclass(frozen=True)
class Level:
    """One tested value of an axis for one controller: ``held`` of ``n`` valid runs held."""

    value: float
    n: int
    held: int

    def holds(self, fraction: float) -> bool:
        """Whether at least ``fraction`` of the valid runs held (with a 1e-9 slack for the float product)."""
        return self.n > 0 and self.held >= fraction * self.n - 1e-9


@dataclass(frozen=True)
class Bracket:
    """The breaking point's bracket: ``lo`` holds (None: below the range), ``hi`` fails (None: beyond)."""

    lo: Level | None
    hi: Level | None
    non_monotone: bool  # a value above ``hi`` holds again

    @property
    def where(self) -> str:
        """Where the breaking point lies: ``below`` the tested range, ``within`` it, or ``beyond`` it."""
        if self.hi is None:
            return "beyond"
        return "below" if self.lo is None else "within"


def levels(rows: Iterable[dict], verdict: str = "holds_constraints") -> list[Level]:
    """The tested values of ``rows`` (each with ``x`` and the ``verdict`` column), sorted, with how
    many valid runs each has and how many of them hold ``verdict``."""
    counts: dict[float, list[int]] = {}
    for r in rows:
        held = r.get(verdict)
        if held is None:
            continue  # failed (raised), rejected or not run yet: no verdict
        c = counts.setdefault(float(r["x"]), [0, 0])
        c[0] += 1
        c[1] += bool(held)
    return [Level(v, n, h) for v, (n, h) in sorted(counts.items())]


def bracket(lv: Sequence[Level], fraction: float) -> Bracket:
    """The first failing value going up and the last holding value below it."""
    lo = None
    for i, level in enumerate(lv):
        if not level.holds(fraction):
            again = any(x.holds(fraction) for x in lv[i + 1 :])
            return Bracket(lo, level, again)
        lo = level
    return Bracket(lo, None, False)


def converged(lo: float, hi: float, precision: float, quantum: float) -> bool:
    """The bracket is as narrow as asked: within ``precision`` of ``lo``, or one quantum wide."""
    if quantum > 0 and hi - lo <= quantum * (1 + 1e-9):
        return True
    return lo > 0 and hi - lo <= precision * lo * (1 + 1e-9)


def next_value(lo: float, hi: float, *, spacing: str, precision: float, quantum: float,
               integer: bool = False) -> float | None:
    """The value to test next between ``lo`` (holds) and ``hi`` (fails), or None when converged."""
    if converged(lo, hi, precision, quantum):
        return None
    mid = math.sqrt(lo * hi) if spacing == "log" and lo > 0 else 0.5 * (lo + hi)
    if quantum > 0:
        q = round(mid / quantum) * quantum
        for cand in (q, q + quantum, q - quantum):
            cand = round(cand, 12)
            if lo < cand < hi:
                mid = cand
                break
        else:
            return None
    if integer:
        mid = float(int(mid))
    return mid if lo < mid < hi else None


def lower_bound(held: int, n: int, confidence: float = CONFIDENCE) -> float:
    """One-sided Clopper-Pearson lower bound on the hold probability from ``held`` of ``n``."""
    if n == 0 or held == 0:
        return 0.0
    return float(beta.ppf(1 - confidence, held, n - held + 1))


def upper_bound(held: int, n: int, confidence: float = CONFIDENCE) -> float:
    """One-sided Clopper-Pearson upper bound on the hold probability from ``held`` of ``n``."""
    if n == 0 or held == n:
        return 1.0
    return float(beta.ppf(confidence, held + 1, n - held))


def interval(held: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Two-sided Clopper-Pearson interval on the hold probability from ``held`` of ``n``
    (``confidence`` overall: each tail ``(1 - confidence) / 2``); ``(0, 1)`` with no runs."""
    if n == 0:
        return 0.0, 1.0
    a = (1 - confidence) / 2
    lo = 0.0 if held == 0 else float(beta.ppf(a, held, n - held + 1))
    hi = 1.0 if held == n else float(beta.ppf(1 - a, held + 1, n - held))
    return lo, hi
