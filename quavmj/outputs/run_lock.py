"""One run per directory: a lock file held for the whole run, and what an earlier run left.

Why: two runs into one directory used to mix their files (one run's ``scenario.toml`` beside the
other's npz), and ``--force`` kept an earlier run's ``recording.rrd`` beside new results. A run
now holds ``fcntl.flock`` on ``DIR/.quavmj-run.lock`` (the kernel drops it when the process dies,
however it dies); a second run exits 2 naming the holder's pid. Once the lock is held, the
earlier run's outputs (and the temporary files of one that was killed while writing) are removed
before anything new is written.

A directory holding only a killed run's leftovers (the lock file, no ``summary.json``, nothing but
run outputs and their temporary files) is re-used without ``--force``: nothing finished is lost.
The lock file is removed when the run ends; a killed run leaves it, which is how its leftovers
are told from a user's directory.
"""

from __future__ import annotations

import errno
import fcntl
import os
import re
import time
from pathlib import Path

from quavmj.outputs.files import OutputDirError, check_out_dir

__all__ = ["LOCK_NAME", "RUN_OUTPUTS", "RunDirLocked", "RunLock", "check_run_dir", "holder", "open_run_dir"]

LOCK_NAME = ".quavmj-run.lock"
#: Every file a run writes under its final name (docs/run-directory.md).
RUN_OUTPUTS = ("scenario.toml", "timeseries.npz", "summary.json", "recording.rrd", "run.mcap")
#: The temporary files of those outputs (quavmj.outputs.files, quavmj.outputs.recording).
_TEMP = re.compile(r"^\.(" + "|".join(re.escape(n) for n in RUN_OUTPUTS) + r")\..+\.tmp$")
#: How long a run waits for a lock another process may be probing (check_run_dir) at that instant.
_PROBE_WAIT_S = 0.25


class RunDirLocked(OutputDirError):
    """Another process is running into the directory."""


def _read_pid(fd: int) -> str:
    try:
        text = os.pread(fd, 32, 0).decode(errors="replace").strip()
    except OSError:
        return ""
    return text if text.isdigit() else ""


def _locked_message(path: Path, pid: str) -> str:
    who = f"pid {pid}" if pid else "a process whose pid is not known yet"
    return f"--out {path}: in use by another quavmj run ({who}); wait for it or choose another --out"


def holder(path: str | Path) -> str | None:
    """The pid (a string, possibly empty) of the process holding ``path``'s run lock, else None.

    A probe only: nothing is created or written.
    """
    lock = Path(path) / LOCK_NAME
    try:
        fd = os.open(lock, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return _read_pid(fd)
        fcntl.flock(fd, fcntl.LOCK_UN)
        return None
    finally:
        os.close(fd)


def _leftovers(path: Path) -> list[Path]:
    """The run outputs and their temporary files in ``path``."""
    return [p for p in path.iterdir() if p.name in RUN_OUTPUTS or _TEMP.match(p.name)]


def killed_run_only(path: Path) -> bool:
    """``path`` holds what a killed run left and nothing else: its lock file, no summary."""
    try:
        names = {p.name for p in path.iterdir()}
    except OSError:
        return False
    if LOCK_NAME not in names or "summary.json" in names:
        return False
    return all(n == LOCK_NAME or n in RUN_OUTPUTS or _TEMP.match(n) for n in names)


def check_run_dir(path: str | Path, force: bool = False) -> Path:
    """:func:`~quavmj.outputs.files.check_out_dir` for a run: also refuses a directory another run
    holds, and accepts a killed run's leftovers without ``force``. No side effects."""
    path = Path(path)
    if path.is_dir():
        pid = holder(path)
        if pid is not None:
            raise RunDirLocked(_locked_message(path, pid))
        if not force and killed_run_only(path):
            force = True
    return check_out_dir(path, force)


class RunLock:
    """The run lock on ``DIR/.quavmj-run.lock``, held until :meth:`release` (or process death)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.file = self.path / LOCK_NAME
        self._fd: int | None = self._acquire()

    def _acquire(self) -> int:
        deadline = time.monotonic() + _PROBE_WAIT_S
        while True:
            try:
                fd = os.open(self.file, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as err:
                raise OutputDirError(f"--out {self.path}: cannot create its lock file ({err.strerror or err})") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                pid = _read_pid(fd)
                os.close(fd)
                if pid or time.monotonic() > deadline:
                    raise RunDirLocked(_locked_message(self.path, pid)) from None
                time.sleep(0.02)  # held without a pid: being probed, or just taken
                continue
            try:  # the holder before us may have removed the file after we opened it: lock the new one
                same = os.stat(self.file).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            return fd

    def clear_earlier_run(self) -> list[Path]:
        """Remove every output of an earlier run and their temporary files; returns them."""
        removed = []
        for p in _leftovers(self.path):
            try:
                p.unlink()
                removed.append(p)
            except IsADirectoryError:
                raise OutputDirError(f"--out {self.path}: {p.name} is a directory, not a run output") from None
            except FileNotFoundError:
                pass
        return removed

    def release(self) -> None:
        """Remove the lock file, then drop the lock (the order keeps a waiting run correct)."""
        if self._fd is None:
            return
        try:
            self.file.unlink()
        except OSError as err:
            if err.errno != errno.ENOENT:
                pass  # a lock file left behind is harmless: the next run takes it over
        os.close(self._fd)
        self._fd = None

    def __enter__(self) -> "RunLock":
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def open_run_dir(path: str | Path, force: bool = False) -> RunLock:
    """Create ``path`` if needed, lock it and clear what an earlier run left; the held lock.

    ``force`` as for :func:`check_run_dir`; checked again here, under the lock, since another run
    may have finished into the directory since.
    """
    path = check_run_dir(path, force)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputDirError(f"--out {path}: cannot create ({err.strerror or err})") from None
    lock = RunLock(path)
    try:
        if not force and (path / "summary.json").exists() and not killed_run_only(path):
            raise OutputDirError(f"--out {path}: directory exists (use --force to write into it)")
        lock.clear_earlier_run()
    except BaseException:
        lock.release()
        raise
    return lock
