"""A study's rows selected and summarised for the report and its figures: one (axis, controller)'s rows, the rows
at one value, a value's text, a file name from a title."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from quavmj.studies.robustness.verdicts import VALID


def slug(text: str) -> str:
    """A file-name part from a title: alphanumerics kept, the rest ``_``, at most 60 characters."""
    return "".join(c if c.isalnum() else "_" for c in text).strip("_").lower()[:60]


def fmt_value(v: float) -> str:
    """An axis value as the report writes it (4 significant digits)."""
    return f"{v:.4g}"


def axis_rows(rows: Sequence[dict], axis: str, controller: str) -> list[dict]:
    """The rows of one (axis or cross, controller)."""
    return [r for r in rows if r["part"] == axis and r["controller"] == controller]


def rows_at(rows: Sequence[dict], x: float) -> list[dict]:
    """The rows at axis value ``x`` that have a verdict (a failed or rejected run has none)."""
    return [r for r in rows if float(r["x"]) == x and r["status"] in VALID]


def spread(values: list[float]) -> tuple[float, float, float]:
    """10th, 50th and 90th percentiles (NaN for no values)."""
    if not values:
        return math.nan, math.nan, math.nan
    p10, p50, p90 = np.percentile(values, [10, 50, 90])
    return float(p10), float(p50), float(p90)


