"""Pool workers end with the process that started them, however it ends (even ``kill -9``).

Why: after ``kill -9`` of a sweep's main process its pool workers (~290 MB each) and the
multiprocessing resource tracker lived on for good, holding the sweep's stdout/stderr open and
blocking whatever waited on them. A worker now asks Linux for SIGKILL when its parent dies
(``prctl(PR_SET_PDEATHSIG)``), and on every platform a daemon thread polls the parent's pid
once a second and exits when it changes (the watchdog also covers the instant between the spawn
and the ``prctl``). The resource tracker exits by itself once every process holding its pipe has.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading

__all__ = ["end_with_parent", "WATCH_S"]

#: Seconds between the watchdog's looks at the parent's pid.
WATCH_S = 1.0
_PR_SET_PDEATHSIG = 1


def _pdeathsig(signum: int) -> bool:
    """``prctl(PR_SET_PDEATHSIG, signum)`` on Linux; whether it took."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, signum, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch(parent: int) -> None:
    while True:
        if os.getppid() != parent:
            os._exit(1)  # no cleanup to do: the parent that would collect our result is gone
        threading.Event().wait(WATCH_S)


def end_with_parent(parent: int | None = None) -> None:
    """Make this process end when ``parent`` (default: its parent now) does; call it first thing
    in a worker (a pool initializer)."""
    parent = os.getppid() if parent is None else parent
    _pdeathsig(signal.SIGKILL)
    if os.getppid() != parent:  # died before the prctl took
        os._exit(1)
    threading.Thread(target=_watch, args=(parent,), name="quavmj-parent-watch", daemon=True).start()
