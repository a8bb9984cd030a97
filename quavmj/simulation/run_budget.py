"""The memory a run will need, estimated before anything large is allocated, and the refusal of a
run that would not fit.

Why: ``duration = 1e9`` ended in a ``MemoryError`` traceback and ``duration = 3000`` grew to 3 GB
and was killed; the log is allocated up front (faulted in lazily, so the kernel only notices
late). What a run holds, per agent (``quavmj.simulation.buffers.make_log``,
``quavmj.simulation.measure_stage``): every logged row (``output.log_every``) 26 float64 of
state, commands and disturbances, one flag, the controller's signals and one float64 per loop;
the series assembled from the log when the files are written (about as large again, plus ~40
float64 of bounds, references and estimates); at every physics step the measure stage's tracking
error (float64) and one flag per loop. The recording streams to disk and is not counted.

The run is refused (exit 2, before anything is written) when the estimate exceeds the memory
available now (``MemAvailable``) or the cap ``QUAVMJ_MEMORY_LIMIT`` (bytes, or with a K/M/G
suffix), with the estimate and the ways out: log fewer rows or simulate less.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from quavmj.config.scenario import Scenario
from quavmj.config.schema import ConfigError

__all__ = ["Budget", "estimate", "check", "memory_limit", "LIMIT_ENV", "scene_build_note"]

LIMIT_ENV = "QUAVMJ_MEMORY_LIMIT"
#: float64 per agent and logged row in the log (pos 3, vel 3, quat 4, euler 3, omega 3, thrust 1,
#: torque 3, dist_true_p 3, dist_true_att 3), and what the written series adds beyond a copy.
LOG_FLOATS, SERIES_EXTRA_FLOATS = 26, 40


#: Building the MuJoCo scene, per agent (measured on the 2-core VM, loaded: 46 ms at N = 100,
#: 38 ms at N = 400; the audit saw ~20 ms); a run of at least LARGE_N agents says so first.
SCENE_S_PER_AGENT, LARGE_N = 0.04, 500


def scene_build_note(n: int) -> str:
    """What to tell the user before a scene of ``n`` agents is built (empty below LARGE_N)."""
    if n < LARGE_N:
        return ""
    s = SCENE_S_PER_AGENT * n
    when = f"{s / 60:.0f} min" if s >= 120 else f"{s:.0f} s"
    return (f"N = {n} agents: building the scene takes about {when} here ({SCENE_S_PER_AGENT * 1e3:.0f} ms per agent), "
            "before the first step")


@dataclass(frozen=True)
class Budget:
    """Bytes a run needs: the log and its series (per logged row) and the per-step arrays."""

    log: int
    series: int
    per_step: int

    @property
    def total(self) -> int:
        return self.log + self.series + self.per_step


def estimate(sc: Scenario, n_signals: int, n_loops: int) -> Budget:
    """The memory of ``sc``'s run with a controller of ``n_signals`` signals and ``n_loops`` loops."""
    n, steps = sc.n, sc.steps
    rows = -(-steps // sc.output.log_every)
    row = n * (8 * (LOG_FLOATS + n_signals + n_loops) + 1)
    series = rows * (row + n * 8 * SERIES_EXTRA_FLOATS)
    per_step = steps * (n * (8 + n_loops) + 8 + 3 * 3 * 8)  # + t and the leader's pos, vel, acc
    return Budget(rows * row, series, per_step)


def _parse_size(text: str) -> int:
    text = text.strip().upper().removesuffix("B")
    scale = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}.get(text[-1:], 1)
    number = text[:-1] if scale > 1 else text
    try:
        value = float(number)
    except ValueError:
        raise ConfigError(LIMIT_ENV, f"expected bytes, optionally with K, M, G or T, got {text!r}") from None
    if not value > 0:
        raise ConfigError(LIMIT_ENV, f"must be > 0, got {text!r}")
    return int(value * scale)


def _available() -> int | None:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def memory_limit() -> tuple[int, str] | None:
    """The smaller of the configured cap and the available memory, and what it is; None if unknown."""
    limits = []
    if os.environ.get(LIMIT_ENV):
        limits.append((_parse_size(os.environ[LIMIT_ENV]), f"the cap {LIMIT_ENV}"))
    available = _available()
    if available is not None:
        limits.append((available, "the memory available"))
    return min(limits) if limits else None


def _gb(n: int) -> str:
    return f"{n / 1e9:.2f} GB" if n >= 10**7 else f"{n / 1e6:.2f} MB"


def check(sc: Scenario, n_signals: int, n_loops: int) -> Budget:
    """:func:`estimate`, refused with a ConfigError (one line: the estimate, the limit, the way out)
    when it exceeds :func:`memory_limit`."""
    budget = estimate(sc, n_signals, n_loops)
    limit = memory_limit()
    if limit is not None and budget.total > limit[0]:
        per_step_share = budget.per_step / budget.total
        fewer = ("" if per_step_share > 0.5 else
                 f"log fewer rows (output.log_every = {sc.output.log_every * 10}) or ")
        raise ConfigError("duration", (
            f"this run needs about {_gb(budget.total)} of memory ({_gb(budget.log + budget.series)} for its log of "
            f"{-(-sc.steps // sc.output.log_every)} rows x {sc.n} agents, {_gb(budget.per_step)} for "
            f"{sc.steps} steps), more than {limit[1]} ({_gb(limit[0])}): {fewer}simulate less"))
    return budget
