"""Where sweep runs execute: a local process pool (default) or Ray (``quavmj[ray]``).

Both call the same module-level :func:`run_row` on a fully resolved scenario table,
so a row depends only on the scenario, never on the backend. Each backend is an
iterator of finished rows in completion order; the sweep writes each row to its
journal before asking for the next, so a crash or a killed worker loses no
finished row. ``close(cancel=True)`` drops what has not started (Ctrl-C).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing as mp
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from quavmj.config.schema import ConfigError
from quavmj.outputs.rundir.files import disk_full
from quavmj.processes import ray_reaper

__all__ = ["run_row", "LocalBackend", "RayBackend", "make_backend", "BACKENDS"]

BACKENDS = ("local", "ray")


def run_row(scenario: dict, key: str, keep_dir: str | None,
            metrics_of: Callable[[dict, int], dict[str, Any]]) -> dict[str, Any]:
    """Run one resolved scenario and return its row (never raises for a failing run).

    Builds its own model in the worker. ``status`` is the run's (ok / diverged / violated) or
    ``failed`` with the exception's one-line message when the run raised. ``metrics_of(summary, n)``:
    the caller's columns from the run's summary (a module-level function, so that it pickles to a
    worker by name): a sweep's per-agent metrics, the robustness atlas's run-level ones.
    """
    from quavmj.config.scenario import parse_scenario
    from quavmj.simulation.runner import run

    start = time.perf_counter()
    try:
        sc = parse_scenario(scenario)
        result = run(sc, out_dir=keep_dir, force=True)
    except Exception as err:  # noqa: BLE001 - a failing run is a row, the sweep goes on
        text = str(err).splitlines()[0] if str(err) else ""
        if keep_dir is not None and Path(keep_dir).is_dir() and not any(Path(keep_dir).iterdir()):
            Path(keep_dir).rmdir()  # no half-made run directory for a run that raised
        row = {"key": key, "status": "failed", "message": f"{type(err).__name__}: {text}",
               "metrics": {}, "worker_wall_s": time.perf_counter() - start}
        if disk_full(err):  # the machine's, not the run's: the sweep stops and a re-run redoes this run
            row["environment"] = text
        return row
    return {"key": key, "status": result.status, "message": result.message,
            "metrics": metrics_of(result.summary, sc.n), "worker_wall_s": time.perf_counter() - start}


def _init_worker(parent: int) -> None:
    """Pool workers leave Ctrl-C to the parent, which cancels cleanly and keeps the rows, and end
    when the parent does, however it ends (quavmj.processes.lifetime)."""
    from quavmj.processes.lifetime import end_with_parent

    end_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


Task = tuple  # (scenario table, key, keep_dir, metrics_of): run_row's arguments


class LocalBackend:
    """``concurrent.futures.ProcessPoolExecutor`` (spawn) over ``workers`` processes.

    A worker that dies (killed, segfault) breaks the pool: the pool is rebuilt and the
    runs that were in flight are retried once; a run that kills its worker twice becomes
    a ``failed`` row.
    """

    name = "local"

    def __init__(self, workers: int | None = None):
        self.workers = max(1, workers or os.cpu_count() or 1)
        self._ctx = mp.get_context("spawn")
        self._pool: cf.ProcessPoolExecutor | None = None

    def _new_pool(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(self.workers, mp_context=self._ctx, initializer=_init_worker,
                                      initargs=(os.getpid(),))

    def run(self, tasks: Sequence[Task]) -> Iterator[dict]:
        """Run ``tasks``; may be called again (a study's rounds), on the same worker processes."""
        pending = list(tasks)
        attempts: dict[str, int] = {}
        while pending:
            if self._pool is None:
                self._pool = self._new_pool()
            futures = {self._pool.submit(run_row, *t): t for t in pending}
            pending = []
            broken = False
            for fut in cf.as_completed(futures):
                task = futures[fut]
                try:
                    yield fut.result()
                except cf.process.BrokenProcessPool:
                    broken = True
                    attempts[task[1]] = attempts.get(task[1], 0) + 1
                    if attempts[task[1]] >= 2:
                        yield {"key": task[1], "status": "failed", "message": "worker process died (twice)", "metrics": {}}
                    else:
                        pending.append(task)
            if not broken:
                break
            self._pool.shutdown(wait=True)  # a broken pool takes no more tasks: a new one for the retries
            self._pool = None

    def close(self, cancel: bool = False) -> None:
        """Shut the pool down; ``cancel``: drop what has not started and end the workers at once
        (a worker compiling a pipeline variant would otherwise hold the caller for up to minutes)."""
        if self._pool is not None:
            procs = list((getattr(self._pool, "_processes", None) or {}).values()) if cancel else []
            self._pool.shutdown(wait=not cancel, cancel_futures=cancel)
            for p in procs:
                p.terminate()
            for p in procs:
                p.join(timeout=5.0)
            self._pool = None


def _project_wheel(tmp: Path) -> str | None:
    """Build a wheel of this checkout (editable installs) so Ray can ship the code to a cluster."""
    root = Path(__file__).resolve().parent.parent
    if not (root / "pyproject.toml").exists():
        return None
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(tmp), str(root)],
                   check=True, capture_output=True)
    wheels = sorted(tmp.glob("quavmj-*.whl"))
    return str(wheels[-1]) if wheels else None


#: Where a local Ray started by ``quavmj sweep --backend ray`` (no ``--address``) listens.
LOCAL_RAY_HOST = "127.0.0.1"


class RayBackend:
    """Ray tasks (``num_cpus=1`` each).

    ``address=None`` starts a local Ray (``num_cpus=workers``, no dashboard) and shuts it down
    at the end. With an address (``"auto"``, ``"HOST:6379"``, ``"ray://HOST:10001"``) the code
    goes to the cluster as Ray's docs recommend for a development package: a wheel of this
    package in ``runtime_env["py_modules"]`` (its dependencies - mujoco, numba, ... - must be
    installed on the nodes, e.g. in the cluster image); pass ``runtime_env`` to override.
    """

    name = "ray"

    def __init__(self, workers: int | None = None, address: str | None = None, runtime_env: dict | None = None):
        try:
            import ray
        except ImportError:
            raise ConfigError("--backend ray", "ray is not installed (pip install 'quavmj[ray]')") from None
        self.ray = ray
        self._started = False
        self._refs: list = []
        self.startup_s = 0.0
        start = time.perf_counter()
        try:
            self._init(workers, address, runtime_env)
        except Exception as err:  # noqa: BLE001  (Ray's start-up failures are plain Exceptions: the machine's, not a bug)
            self._started = True  # whatever part of Ray did start is shut down
            with contextlib.suppress(Exception):
                self.close()
            raise ConfigError("--backend ray", _ray_failed(err, address)) from None
        self.startup_s = time.perf_counter() - start
        self._remote = ray.remote(num_cpus=1, max_retries=1)(run_row)

    def _init(self, workers: int | None, address: str | None, runtime_env: dict | None) -> None:
        ray = self.ray
        if ray.is_initialized():
            pass
        elif address:
            env = runtime_env
            if env is None:
                self._tmp = tempfile.TemporaryDirectory(prefix="quavmj-wheel-")
                wheel = _project_wheel(Path(self._tmp.name))
                env = {"py_modules": [wheel]} if wheel else {}
            ray.init(address=address, runtime_env=env or None, log_to_driver=False)
            self._started = True
        else:
            # A local Ray of this machine only: its GCS, raylet and object store on loopback (Ray's
            # default is every interface), its session folders in a private (0700) temp directory.
            self._session = tempfile.TemporaryDirectory(prefix="quavmj-ray-")
            # Ray's agents outlive a killed driver by 60 s: a reaper ends them and removes the session
            self._reaper = ray_reaper.start(self._session.name)
            ray.init(num_cpus=workers or os.cpu_count(), include_dashboard=False, log_to_driver=False,
                     _node_ip_address=LOCAL_RAY_HOST, _temp_dir=self._session.name)
            self._started = True

    def run(self, tasks: Sequence[Task]) -> Iterator[dict]:
        """Submit ``tasks`` as Ray tasks and yield each row as it finishes; a crashed worker or task is a
        ``failed`` row, not an exception."""
        ray = self.ray
        by_ref = {self._remote.remote(*t): t for t in tasks}
        self._refs = list(by_ref)
        waiting = list(by_ref)
        while waiting:
            done, waiting = ray.wait(waiting, num_returns=1)
            self._refs = waiting
            for ref in done:
                try:
                    yield ray.get(ref)
                except (ray.exceptions.WorkerCrashedError, ray.exceptions.RayTaskError) as err:
                    text = str(err).strip().splitlines()
                    yield {"key": by_ref[ref][1], "status": "failed",
                           "message": f"{type(err).__name__}: {text[0] if text else ''}", "metrics": {}}

    def close(self, cancel: bool = False) -> None:
        """Shut down what this backend started (a local Ray, its session folders and reaper, a built wheel);
        ``cancel``: force-cancel the tasks still pending first."""
        if cancel:
            for ref in self._refs:
                self.ray.cancel(ref, force=True)
        self._refs = []
        if self._started:
            self.ray.shutdown()
            self._started = False
        for name in ("_session", "_tmp"):  # Ray's session folders; the wheel built for a cluster
            folder = getattr(self, name, None)
            if folder is not None:
                folder.cleanup()
                setattr(self, name, None)
        ray_reaper.stop(getattr(self, "_reaper", None))
        self._reaper = None


def _ray_failed(err: Exception, address: str | None) -> str:
    """One line saying what did not start and what to do (Ray's start-up timeout and the like)."""
    text = str(err).strip().splitlines()
    why = f"{type(err).__name__}: {text[0]}" if text else type(err).__name__
    if address:
        return (f"could not connect to the Ray cluster at {address} ({why}): check the address and that the cluster "
                "is up (ray status), or use --backend local")
    return (f"a local Ray did not start ({why}): a loaded machine may need a retry; check that its ports are free "
            "and /dev/shm has room, run 'ray stop' for a stale one, or use --backend local")


def make_backend(name: str, workers: int | None = None, address: str | None = None, runtime_env: dict | None = None):
    """The backend called ``name`` (``local`` or ``ray``); ValueError naming the flag for an unknown one or
    an ``--address`` without Ray."""
    if name == "local":
        if address:
            raise ValueError("--address: only for --backend ray")
        return LocalBackend(workers)
    if name == "ray":
        return RayBackend(workers, address, runtime_env)
    raise ValueError(f"--backend: expected one of {', '.join(BACKENDS)}, got {name!r}")
