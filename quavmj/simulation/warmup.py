"""Compile (or load from the cache) a run's step kernels before the timed loop, and say so.

The first run after installing compiles the step loop with numba for tens of seconds. Done inside
the loop, that time sat in ``wall_s`` and ``real_time_factor`` with the progress bar at 0 % and no
word. :func:`warm_up` compiles the loop's functions for the run's argument types before the runner
starts its clock, so ``compile_s`` (the compile, or the load of a cached build) is reported apart
from the stepping; :func:`announce` prints one line on stderr when numba really compiles (a cache
load prints nothing), once per process, with the duration the last compile took on this machine.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from numba.core import event

__all__ = ["announce", "warm_up", "estimate_s", "DEFAULT_ESTIMATE_S"]

#: What a first compile costs when this machine has never measured one (2-core VM: 30-70 s).
DEFAULT_ESTIMATE_S = 60.0
_RECORD = "compile_s.json"  # in the cache folder of this source version: the last compile's duration

_lock = threading.Lock()
_announced = False


def _record_path() -> Path | None:
    folder = os.environ.get("NUMBA_CACHE_DIR")
    return Path(folder) / _RECORD if folder else None


def estimate_s() -> float:
    """How long a compile took the last time on this machine (the default if never measured)."""
    path = _record_path()
    try:
        return float(json.loads(path.read_text())["compile_s"]) if path else DEFAULT_ESTIMATE_S
    except (OSError, ValueError, KeyError, TypeError):
        return DEFAULT_ESTIMATE_S


def _remember(seconds: float) -> None:
    path = _record_path()
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps({"compile_s": round(seconds, 1)}) + "\n")
        os.replace(tmp, path)
    except OSError:  # a read-only cache: the next estimate is the default, nothing else changes
        pass


class _Notice(event.Listener):
    """Prints the line at the start of the first real compile; records whether one happened and
    the seconds spent compiling (nested compiles, a kernel compiling the kernels it calls, counted once)."""

    def __init__(self, stream) -> None:
        self.stream = stream
        self.compiled = False
        self.seconds = 0.0
        self._depth = 0
        self._since = 0.0

    def on_start(self, ev) -> None:
        global _announced
        self.compiled = True
        if self._depth == 0:
            self._since = time.perf_counter()
        self._depth += 1
        with _lock:
            if _announced:
                return
            _announced = True
        print(f"quavmj: compiling the step kernels (once; about {estimate_s():.0f} s)", file=self.stream, flush=True)

    def on_end(self, ev) -> None:
        self._depth = max(0, self._depth - 1)
        if self._depth == 0:
            self.seconds += time.perf_counter() - self._since


@contextlib.contextmanager
def announce(stream=None) -> Iterator[_Notice]:
    """Within the block, the first numba compile of the process prints one line on ``stream``."""
    notice = _Notice(sys.stderr if stream is None else stream)
    with event.install_listener("numba:compile", notice):
        yield notice


def warm_up(calls: Sequence[tuple[Callable, tuple[Any, ...]]], earlier_s: float = 0.0) -> float:
    """Compile each ``(function, arguments)`` for the types of its arguments; the seconds it took.

    A function that is not a numba dispatcher is skipped. The seconds include loading a cached
    build; when numba really compiled, they plus ``earlier_s`` (what the run compiled before, e.g.
    a controller's kernel in its ``reset``) are remembered as the next first-run estimate.
    """
    start = time.perf_counter()
    with announce() as notice:
        for fn, args in calls:
            compile_ = getattr(fn, "compile", None)
            typeof = getattr(fn, "typeof_pyval", None)
            if compile_ is None or typeof is None:
                continue
            compile_(tuple(typeof(a) for a in args))
    seconds = time.perf_counter() - start
    if notice.compiled or earlier_s >= 1.0:
        _remember(seconds + earlier_s)
    return seconds
