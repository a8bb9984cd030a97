"""SIGTERM and SIGHUP stop a run the way Ctrl-C does: partial results, status ``interrupted``.

Why: a run stopped by a service manager, ``timeout``, a batch scheduler (SIGTERM) or a closed
terminal (SIGHUP) used to die where it stood, leaving an empty directory or large temporary files.
Turned into ``KeyboardInterrupt`` in the main thread, the signal takes the path Ctrl-C takes: the
loop stops between chunks (``quavmj.simulation.runner``, between chunks), what was computed is written,
and the command exits 130; the same signal a second time ends the process at once. (Python runs
the handler when the main thread is between bytecodes: a process stuck inside native code needs
SIGKILL.) Installed by the CLI only (the Python API leaves the process's signal
handling to its caller) and only in the main process: pool workers are spawned, so they keep the
default handlers that ``Pool.terminate`` relies on.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

__all__ = ["STOP_SIGNALS", "SignalInterrupt", "stop_on_signals"]

#: The signals handled like SIGINT (SIGHUP does not exist on Windows).
STOP_SIGNALS: tuple[signal.Signals, ...] = tuple(
    getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name))


class SignalInterrupt(KeyboardInterrupt):
    """A stop signal arrived; ``signum`` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _raise(signum: int, frame: FrameType | None) -> None:
    # A second one ends the process outright (the default action): a run that does not stop
    # between chunks, or is slow to write its partial results, can still be stopped.
    signal.signal(signum, signal.SIG_DFL)
    raise SignalInterrupt(signum)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """Within the block, :data:`STOP_SIGNALS` raise :class:`SignalInterrupt` (a KeyboardInterrupt)
    in the main thread; the previous handlers are restored after it. Elsewhere than in the main
    thread (where Python cannot install handlers) the block runs unchanged."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _raise) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
