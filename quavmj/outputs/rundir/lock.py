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

import contextlib
import errno
import fcntl
import fnmatch
import json
import os
import re
import shutil
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from quavmj.outputs.rundir.files import OutputDirError, check_out_dir, write_atomic

__all__ = [
    "LOCK_NAME",
    "RUN_OUTPUTS",
    "STUDY_DIR",
    "SWEEP_DIR",
    "DefinitionDir",
    "RunDirLocked",
    "RunLock",
    "check_run_dir",
    "claim_definition_dir",
    "holder",
    "locked_dir",
    "open_run_dir",
    "release_dir",
]

LOCK_NAME = ".quavmj-run.lock"
#: Every file a run writes under its final name (docs/run-directory.md).
RUN_OUTPUTS = ("scenario.toml", "timeseries.npz", "summary.json", "recording.rrd", "run.mcap", "video.mp4")
#: The temporary files of those outputs (quavmj.outputs.rundir.files, quavmj.outputs.rerun.recorder).
_TEMP = re.compile(r"^\.(" + "|".join(re.escape(n) for n in RUN_OUTPUTS) + r")\..+\.tmp$|^\.video\..+\.mp4$")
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


def _interrupted_summary(path: Path) -> bool:
    """The summary of a run stopped between chunks, or of one whose recording could not be written."""
    try:
        summary = json.loads((path / "summary.json").read_text())
        return summary.get("status") == "interrupted" or bool(summary.get("recording_failed"))
    except (OSError, ValueError, AttributeError):
        return False


def killed_run_only(path: Path) -> bool:
    """``path`` holds what a stopped run left and nothing else: nothing but run outputs, and either
    its lock file without a summary (killed, or stopped while writing) or a summary whose status is
    ``interrupted`` (stopped between chunks). Re-running the same command runs again there."""
    try:
        names = {p.name for p in path.iterdir()}
    except OSError:
        return False
    if not all(n == LOCK_NAME or n in RUN_OUTPUTS or _TEMP.match(n) for n in names):
        return False
    if "summary.json" in names:
        return _interrupted_summary(path)
    return LOCK_NAME in names


def check_run_dir(path: str | Path, force: bool = False) -> Path:
    """:func:`~quavmj.outputs.rundir.files.check_out_dir` for a run: also refuses a directory another run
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

    def abandon(self) -> None:
        """Stop holding the directory without finishing it: what the run wrote is removed and the
        lock file is left as the mark of a stopped run (:func:`killed_run_only`), so the same
        command runs again there. For a run stopped (a signal, a full disk) after its lock was
        taken and before its summary was written."""
        if self._fd is None:
            return
        try:
            self.clear_earlier_run()
        except OSError:
            pass  # a directory that cannot be cleared is still marked by its lock file
        os.close(self._fd)
        self._fd = None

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
    existed = path.exists()
    try:
        path.mkdir(parents=True, exist_ok=True)
        lock = RunLock(path)
    except OSError as err:
        raise OutputDirError(f"--out {path}: cannot create ({err.strerror or err})") from None
    except BaseException:  # stopped before the lock file marks it: leave no empty directory behind
        if not existed:
            with contextlib.suppress(OSError):
                path.rmdir()
        raise
    try:
        if not force and (path / "summary.json").exists() and not killed_run_only(path):
            raise OutputDirError(f"--out {path}: directory exists (use --force to write into it)")
        lock.clear_earlier_run()
    except OutputDirError:
        lock.release()
        raise
    except BaseException:  # stopped while clearing: the lock file marks what is left
        lock.abandon()
        raise
    return lock


# --------------------------------------------------------------------------------------------
# Sweeps, studies and the other commands: one writer per directory, one definition per directory


@dataclass(frozen=True)
class DefinitionDir:
    """A kind of directory that a resumable command fills: its definition file and its outputs.

    ``outputs`` are the file names (``fnmatch`` patterns) the command writes, removed by ``--force``
    with their temporary files; ``run_dirs`` the sub-folder of per-run directories (each removed
    only if it holds nothing but a run's outputs)."""

    what: str  # "sweep", "study"
    marker: str  # its definition file: "sweep.toml"
    outputs: tuple[str, ...]
    run_dirs: str = ""


SWEEP_DIR = DefinitionDir("sweep", "sweep.toml", ("sweep.toml", "rows.jsonl", "results.parquet", "aggregate.csv",
                                                  "aggregate.md", "plot_*.png"), "runs")
STUDY_DIR = DefinitionDir("study", "study.toml", ("study.toml", "rows.jsonl", "results.parquet", "sessions.jsonl",
                                                  "robustness.md", "fig_*.png"))


def _body(text: str) -> str:
    """A definition without its comment lines (the header says how many runs ``--limit`` gave)."""
    return "\n".join(line for line in text.splitlines() if not line.startswith("#")).strip()


def _is_output(kind: DefinitionDir, name: str) -> bool:
    if name.startswith(".") and name.endswith(".tmp"):  # write_atomic's temporary files: .NAME.xxxx.tmp
        name = name[1:].rsplit(".", 2)[0]
    return any(fnmatch.fnmatchcase(name, pattern) for pattern in kind.outputs)


def _clear(kind: DefinitionDir, path: Path) -> None:
    """Remove ``kind``'s outputs from ``path`` (``--force``: the directory starts afresh)."""
    for p in path.iterdir():
        if p.is_file() and _is_output(kind, p.name):
            p.unlink(missing_ok=True)
    runs = path / kind.run_dirs if kind.run_dirs else None
    if runs is not None and runs.is_dir() and not runs.is_symlink():
        for d in runs.iterdir():
            if d.is_dir() and not d.is_symlink() and all(
                    n.name == LOCK_NAME or n.name in RUN_OUTPUTS or _TEMP.match(n.name) for n in d.iterdir()):
                shutil.rmtree(d)
        if not any(runs.iterdir()):
            runs.rmdir()


#: Directories this process holds through claim_definition_dir / locked_dir, by resolved path.
_held: dict[Path, RunLock] = {}


def claim_definition_dir(path: str | Path, kind: DefinitionDir, definition: str, force: bool = False) -> Path:
    """Lock ``path`` for this process and make it ``kind``'s directory of ``definition``; the path.

    Refused (:class:`OutputDirError`, exit 2): a file; a non-empty directory that is not ``kind``'s
    (no definition file); one another process holds (:class:`RunDirLocked`, naming its pid); one
    holding another definition, unless ``force``, which removes ``kind``'s outputs first (the
    directory starts afresh). The same definition resumes. The definition is then written.

    The lock is held until :func:`release_dir` (or the process ends: the kernel drops it, and a
    killed command's lock file is taken over by the next one). Claiming a directory this process
    already holds checks it again and keeps the lock (a study resumed from the same notebook).
    """

    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputDirError(f"--out {path}: exists and is not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputDirError(f"--out {path}: cannot create ({err.strerror or err})") from None
    key = path.resolve()
    lock = _held.get(key)
    fresh = lock is None
    if fresh:
        lock = RunLock(path)
    try:
        marker = path / kind.marker
        others = [p.name for p in path.iterdir() if p.name != LOCK_NAME]
        if others and not marker.exists():
            raise OutputDirError(f"--out {path}: not empty and not a {kind.what} directory (no {kind.marker})")
        if marker.exists() and _body(marker.read_text()) != _body(definition):
            if not force:
                raise OutputDirError(f"--out {path}: holds a different {kind.what} (its {kind.marker} differs): resume "
                                     f"with the same file and options, use --force to start it afresh, or choose "
                                     "another --out")
            _clear(kind, path)
        write_atomic(marker, definition)
    except BaseException:
        if fresh:
            lock.release()
        raise
    _held[key] = lock
    return path


def release_dir(path: str | Path) -> None:
    """Drop this process's lock on ``path`` (taken by :func:`claim_definition_dir`); idempotent."""
    lock = _held.pop(Path(path).resolve(), None)
    if lock is not None:
        lock.release()


@contextlib.contextmanager
def locked_dir(path: str | Path) -> Iterator[Path]:
    """Hold the lock of an existing (or new) directory while a command writes files into it
    (``quavmj render``'s video, ``quavmj reproduce``'s figures): a second writer, or a run
    writing there, is refused with the holder's pid."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputDirError(f"--out {path}: cannot create ({err.strerror or err})") from None
    key = path.resolve()
    if key in _held:  # this process holds it already
        yield path
        return
    lock = RunLock(path)
    _held[key] = lock
    try:
        yield path
    finally:
        _held.pop(key, None)
        lock.release()
