"""Ends the processes of a local Ray that quavmj started once the process that started it is gone.

Why: after ``kill -9`` of a sweep run with ``--backend ray``, Ray's GCS, raylet and the workers end
within a second (they share the driver's fate), but its two agents (``ray::DashboardAgent``,
``ray::RuntimeEnvAgent``) see the raylet die and then wait 60 s trying to report it to the dead GCS
(Ray 2.61: ``publish_error_to_driver(..., 60)``, a fixed timeout). A reaper process started beside
the local cluster watches the driver through a pipe — end of file means the driver is gone, however
it ended — and keeps a list of the driver's descendants that are Ray's (pid and start time, from
``/proc``). When the pipe closes it gives them :data:`GRACE_S`, then kills those still alive (a pid
whose start time changed belongs to another process and is left alone) and removes the session's
temporary directory, which the killed driver could not. Linux only (elsewhere nothing is started).

Only Ray's processes: the driver's other children (multiprocessing's resource tracker, a local pool's
workers, a user's own) are not the reaper's to end. A process is Ray's if it did not exist when the
reaper started and its command line is Ray's: a ``ray::`` process title (workers, agents) or a
program or script under the ``ray`` package (raylet, GCS, dashboard, log monitor).
"""

from __future__ import annotations

import os
import select
import shutil
import signal
import subprocess
import sys
import time

__all__ = ["GRACE_S", "start", "stop", "descendants", "is_ray"]

#: Seconds the driver's descendants get to end by themselves once the driver is gone.
GRACE_S = 2.0
#: Seconds between two looks at the driver's descendants.
LOOK_S = 0.5


def _stat(pid: int) -> tuple[int, int] | None:
    """``(ppid, start time in clock ticks)`` of ``pid``, or None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            fields = f.read().rsplit(b")", 1)[1].split()  # the command name may hold spaces and ")"
    except OSError:
        return None
    return int(fields[1]), int(fields[19])


def _same(pid: int, started: int) -> bool:
    """``pid`` is alive and still the process seen (not a reused pid)."""
    st = _stat(pid)
    return st is not None and st[1] == started


def descendants(root: int) -> dict[int, int]:
    """Every live descendant of ``root``: ``{pid: start time}``."""
    parent_of, start_of = {}, {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            st = _stat(int(name))
            if st is not None:
                parent_of[int(name)], start_of[int(name)] = st
    children: dict[int, list[int]] = {}
    for pid, ppid in parent_of.items():
        children.setdefault(ppid, []).append(pid)
    out, todo = {}, list(children.get(root, []))
    while todo:
        pid = todo.pop()
        out[pid] = start_of[pid]
        todo += children.get(pid, [])
    return out


def is_ray(pid: int) -> bool:
    """``pid``'s command line is one of Ray's processes (see the module's docstring)."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            argv = f.read().split(b"\0")
    except OSError:
        return False
    if argv and argv[0].startswith(b"ray::"):
        return True
    return any(os.sep.encode() + b"ray" + os.sep.encode() in a and b"-packages" in a for a in argv[:3])


def _reap(driver: int, leftover: str | None, before: dict[int, int]) -> None:
    """The reaper's loop: watch stdin (the driver's pipe), then kill what the driver left of Ray and
    remove the directory ``leftover``; ``before``: the driver's descendants when it started the
    reaper (never the reaper's to end)."""
    seen: dict[int, int] = {}
    me = os.getpid()
    while True:
        ready, _, _ = select.select([sys.stdin.buffer], [], [], LOOK_S)
        if ready and not os.read(sys.stdin.fileno(), 4096):
            break  # end of file: the driver closed the pipe or is gone
        if not ready:
            seen.update({p: t for p, t in descendants(driver).items()
                         if p != me and before.get(p) != t and p not in seen and is_ray(p)})
    deadline = time.monotonic() + GRACE_S
    while time.monotonic() < deadline and any(_same(p, t) for p, t in seen.items()):
        time.sleep(0.1)
    for pid, started in seen.items():
        if _same(pid, started):
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
    if leftover:
        shutil.rmtree(leftover, ignore_errors=True)


def start(leftover: str | None = None) -> subprocess.Popen | None:
    """Start a reaper for this process's descendants (call before ``ray.init`` starts a local Ray);
    ``leftover``: a directory to remove once they are gone (the Ray session's)."""
    if not sys.platform.startswith("linux"):
        return None
    before = ",".join(f"{p}:{t}" for p, t in descendants(os.getpid()).items())  # taken here: the reaper starts late
    args = [sys.executable, "-m", "quavmj.processes.ray_reaper", str(os.getpid()), leftover or "", before]
    return subprocess.Popen(args,
                            stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)  # not in the terminal's group: Ctrl-C leaves it to reap


def stop(reaper: subprocess.Popen | None, timeout: float = GRACE_S + 3.0) -> None:
    """After a normal ``ray.shutdown``: close the pipe; the reaper kills what is left and exits."""
    if reaper is None:
        return
    try:
        reaper.stdin.close()
        reaper.wait(timeout)
    except (OSError, subprocess.TimeoutExpired):
        reaper.kill()


if __name__ == "__main__":
    _reap(int(sys.argv[1]), sys.argv[2] or None,
          {int(p): int(t) for p, t in (x.split(":") for x in sys.argv[3].split(",") if x)})
