"""Which rows of a series a recording logs, and the checks a series passes before any is written.

Pure numpy, no rerun: the :class:`~quavmj.outputs.rerun.recorder.Recorder` asks these which rows to
send (decimated, changed, last) and where a diverged run ends.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

__all__ = ["logged_rows", "held_rows", "changes", "check_shapes", "check_time", "first_bad_row", "with_last"]

#: State arrays whose first non-finite row ends the recording (a diverged run).
STATE_KEYS = ("t", "pos", "quat", "vel", "euler", "omega", "leader", "ref_pos")
#: Per-run (not per-row) arrays a series may carry: the network's link ends, (E,).
STATIC_KEYS = ("link_from", "link_to")


def logged_rows(T: int, decimation: int) -> NDArray[np.int64]:
    """Rows of the continuous signals: every ``decimation``-th row, and always the last one."""
    rows = np.arange(0, T, decimation, dtype=np.int64)
    if T and rows[-1] != T - 1:
        rows = np.append(rows, T - 1)
    return rows


def held_rows(values: NDArray) -> NDArray[np.int64]:
    """Rows where a held (piecewise-constant) signal changes, plus the first and the last row.

    With step interpolation these rows draw the exact staircase of a zero-order-hold command.
    """
    return np.flatnonzero(changes(np.asarray(values).reshape(len(values), 1, -1))[:, 0])


def changes(values: NDArray, last: bool = True) -> NDArray[np.bool_]:
    """(T, N) mask of the rows where agent n's (T, N, ...) signal differs from the row before.

    The first row (and, if ``last``, the last row) counts as a change, so that a staircase
    starts and ends with its window.
    """
    v = values.reshape(values.shape[0], values.shape[1], -1)
    change = np.empty(v.shape[:2], dtype=bool)
    change[0] = True
    np.not_equal(v[1:, :, 0], v[:-1, :, 0], out=change[1:])
    for j in range(1, v.shape[2]):  # an OR per component: numpy's any() over a short axis is slow
        change[1:] |= v[1:, :, j] != v[:-1, :, j]
    if last:
        change[-1] = True
    return change


def check_shapes(series: Mapping[str, NDArray]) -> tuple[dict[str, NDArray], int, int]:
    """Names, dtypes and shapes; returns the arrays, T and N."""
    for key in ("t", "pos", "quat"):
        if key not in series:
            raise ValueError(f"series: missing {key!r} (the recording needs t, pos and quat)")
    out = {k: np.asarray(v) for k, v in series.items()}
    t = out["t"]
    if t.ndim != 1 or len(t) < 1:
        raise ValueError(f"series['t']: expected shape (T,) with T >= 1, got {t.shape}")
    T = len(t)
    pos = out["pos"]
    if pos.ndim != 3 or pos.shape[0] != T or pos.shape[2] != 3:
        raise ValueError(f"series['pos']: expected shape ({T}, N, 3), got {pos.shape}")
    N = pos.shape[1]
    if N < 1:
        raise ValueError("series['pos']: no agent (N = 0)")
    fixed = {"quat": (T, N, 4), "leader": (T, 3), "thrust": (T, N), "trigger_p": (T, N),
             "trigger_att": (T, N)}
    for key, a in out.items():
        if not np.issubdtype(a.dtype, np.number) and a.dtype != bool:
            raise ValueError(f"series[{key!r}]: not numeric (dtype {a.dtype})")
        if key == "t" or key in STATIC_KEYS:
            continue
        if a.ndim == 0 or a.shape[0] != T:
            raise ValueError(f"series[{key!r}]: first axis must be T = {T} (len(t)), got {a.shape}")
        if key in fixed and a.shape != fixed[key]:
            raise ValueError(f"series[{key!r}]: expected shape {fixed[key]}, got {a.shape}")
        if key in ("vel", "euler", "omega", "ref_pos", "torque", "dist_force") or key.startswith(
            ("dist_", "lo_", "hi_")
        ):
            if a.shape != (T, N, 3):
                raise ValueError(f"series[{key!r}]: expected shape {(T, N, 3)}, got {a.shape}")
    return out, T, N


def check_time(t: NDArray, r0: int, before: float) -> None:
    """``t`` (rows r0, r0+1, ...) strictly increasing, and after ``before`` (the previous row)."""
    if t[0] <= before:
        raise ValueError(f"series['t']: not strictly increasing at row {r0} (t = {t[0]!r})")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if len(bad):
        k = int(bad[0]) + 1
        raise ValueError(f"series['t']: not strictly increasing at row {r0 + k} (t = {t[k]!r})")


def first_bad_row(series: Mapping[str, NDArray], T: int) -> int:
    """First row whose state is non-finite (a diverged run), or T."""
    good = np.ones(T, dtype=bool)
    for key in STATE_KEYS:
        if key in series:
            a = series[key].reshape(T, -1)
            for j in range(a.shape[1]):  # column by column: all() over a short axis is slow
                good &= np.isfinite(a[:, j])
    bad = np.flatnonzero(~good)
    return int(bad[0]) if len(bad) else T


def with_last(rows: NDArray, n: int, last: bool) -> NDArray:
    """``rows`` of a window of ``n`` rows, plus its last row when it ends the recording."""
    if last and (not len(rows) or rows[-1] != n - 1):
        rows = np.append(rows, n - 1)
    return rows
