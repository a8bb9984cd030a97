"""A :class:`~quavmj.outputs.rerun.recorder.Recorder` fed from a background thread while the loop steps.

The compiled loop releases the GIL (``nogil``) for each 1000-step chunk (~25 ms at N = 4), so
on the second core the rows already simulated can be recorded while the next rows are. The two
threads take turns at the GIL: the stepping thread needs it between chunks (to precompute the
next chunk's disturbances), and a thread that holds the GIL makes every one of those re-entries
wait for Python's switch interval (5 ms): measured, a Python thread busy beside the paper run
made it 2.9x slower, a thread busy without the GIL not slower at all. So the writer works only
while a chunk is inside compiled code, in pieces of one agent's entities, and stops for the
chunk's end with a margin (:meth:`BackgroundRecorder.stepping`); after the run it writes what is
left without pause (:meth:`BackgroundRecorder.finish`).

It takes all the rows that are ready whenever it writes, at least ``min_rows`` at a time (a
quarter of a run of known length, :data:`WINDOWS`): each window costs a chunk of the file per
entity (~0.1 ms of rerun's encoding and ~2.8 KB each, ~130 entities at N = 4) whatever its
length, so windows are few and long; the last quarter is written after the loop, with rerun's
footer. Measured on the paper run (40 s, 4000 logged rows; 2 cores, another job running),
7 paired runs: the recording added 21.9 % to the stepping written all after the loop (what a
``min_rows`` above the run's rows does: the shipped 8000 did, once the log became every 10th
step), 9.6 % in two windows, 7.1 % in four (the stepping 1.4 % slower, 64 ms after the loop),
8.0 % with every chunk of the last quarter a window of its own (and 18 MB instead of 16).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

from quavmj.outputs.rerun.recorder import Recorder, Source

__all__ = ["BackgroundRecorder"]

#: Share of a chunk's stepping time the writer may use (the rest is margin for its last piece),
#: and within ``min_rows`` of the run's end: whatever the writer has not caught up with when the
#: loop ends is added to the run's wall time.
BUDGET, END_BUDGET = 0.4, 0.9
#: A run of known length is written in this many windows, all but the last while the loop steps.
WINDOWS = 4
#: A writer whose file has not grown for this long while its filesystem is full is given up: rerun's
#: ``save()`` and ``disconnect()`` never return when a write fails for a full disk (found with a
#: small tmpfs), so joining it would hang the run for ever.
STALL_S = 5.0


class BackgroundRecorder:
    """Writes ``recorder`` from ``source`` in a thread. The stepping thread calls
    :meth:`stepping` before each compiled chunk and :meth:`feed` after it, then :meth:`finish`
    (or :meth:`abort` if the run raised). Without :meth:`stepping` calls (a loop that holds the
    GIL) everything is written in :meth:`finish`."""

    def __init__(self, recorder: Recorder, source: Source, total_rows: int | None = None,
                 min_rows: int | None = None) -> None:
        self.recorder = recorder
        self._source = source
        if min_rows is None:
            min_rows = -(-total_rows // WINDOWS) if total_rows else 8000
        self._min_rows = max(2, int(min_rows))
        self._total = total_rows  # within min_rows of it, the writer may use END_BUDGET of a chunk
        self._ready = 0
        self._final = self._stop = False
        self._until = 0.0  # perf_counter time until which the writer may hold the GIL
        self._chunk_start: float | None = None
        self._chunk_s = 0.0  # how long the last compiled chunk took
        self._error: BaseException | None = None
        self._cv = threading.Condition()
        self._thread = threading.Thread(target=self._work, name="quavmj-recorder", daemon=True)
        self._thread.start()

    def stepping(self) -> None:
        """A compiled chunk starts now: the writer may run for a share of the last chunk's time."""
        with self._cv:
            now = time.perf_counter()
            share = END_BUDGET if self._near_end() else BUDGET
            self._chunk_start, self._until = now, now + share * self._chunk_s
            self._cv.notify()

    def feed(self, rows: int) -> None:
        """The chunk ended; rows ``[0, rows)`` of the source are final and may be written."""
        with self._cv:
            if self._chunk_start is not None:
                self._chunk_s = time.perf_counter() - self._chunk_start
            self._ready, self._until, self._chunk_start = rows, 0.0, None
            self._cv.notify()

    def finish(self, rows: int, source: Source | None = None) -> Path:
        """The run ended after ``rows`` rows: write what is left, close the file, return its path.

        ``source`` replaces the source for what is left (the same rows, e.g. the run's assembled
        series, so that they are not assembled twice). Raises whatever the writing raised (the
        file is then not created).
        """
        with self._cv:
            if source is not None:
                self._source = source
            self._ready, self._final = rows, True
            self._cv.notify()
        self._join()
        if self._error is not None:
            raise self._error
        return self.recorder.path

    def abort(self) -> None:
        """Stop without a file (the run raised)."""
        with self._cv:
            self._stop = True
            self._cv.notify()
        try:
            self._join()
        except OSError:  # a writer hung on a full disk: its partial file is dropped, nothing to report
            pass

    def _join(self) -> None:
        """Wait for the writer; a writer stalled on a full disk (:data:`STALL_S`) raises
        :class:`~quavmj.outputs.rundir.files.OutputWriteError` (ENOSPC). The thread is a daemon: left
        blocked in rerun, it does not keep the process alive."""
        size, since = -1, time.monotonic()
        while self._thread.is_alive():
            self._thread.join(0.25)
            now, grown = time.monotonic(), self.recorder.written_bytes()
            if grown != size:
                size, since = grown, now
            elif now - since > STALL_S and self.recorder.disk_full():
                raise self.recorder.stalled_on_full_disk()

    def _window_ready(self) -> bool:
        """At least ``min_rows`` are ready. (A window costs about as much whatever its length,
        so the rows of the last ``min_rows`` wait for :meth:`finish`, and a run shorter than
        ``min_rows`` is written in one window, after the loop.)"""
        return self._ready - self.recorder.next_row >= self._min_rows

    def _near_end(self) -> bool:
        return (self._total is not None and self._total - self._ready < self._min_rows
                and self.recorder.windows > 0)

    def _turn(self) -> bool:
        """Wait (GIL released) until a chunk is stepping or the run is over; False to stop."""
        with self._cv:
            self._cv.wait_for(lambda: self._stop or self._final or time.perf_counter() < self._until)
            return not self._stop

    def _work(self) -> None:
        rec = self.recorder
        try:
            while True:
                with self._cv:
                    self._cv.wait_for(lambda: self._stop or self._final or self._window_ready())
                    ready, final = self._ready, self._final
                pieces = rec.steps(self._source, ready, final)
                while self._turn():
                    if next(pieces, StopIteration) is StopIteration:
                        break
                else:  # stopped
                    rec.abort()
                    return
                if final:
                    rec.close()
                    return
        except BaseException as err:  # re-raised by finish()
            self._error = err
            rec.abort()
