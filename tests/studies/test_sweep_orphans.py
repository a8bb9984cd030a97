"""``kill -9`` of a sweep's main process leaves no worker behind (issue 20, item 2).

Slow: two worker processes must start (spawn, import, load the kernels) and step before the kill.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

psutil = pytest.importorskip("psutil")

SWEEP = """
name = "orphans"
base = "paper"
duration = 30.0
metrics = ["max_track_err.max"]

[[grid]]
path = "controller.filters.eta_p"
values = [0.02, 0.03, 0.04, 0.05]
"""


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["local", "ray"])
def test_killing_a_sweeps_main_process_ends_its_workers(tmp_path, backend):
    """Local pool: the workers' parent-death signal and watchdog; Ray: the local cluster ``ray.init``
    starts shares the driver's fate (GCS, raylet and its workers end with it)."""
    if backend == "ray":
        pytest.importorskip("ray", reason="the Ray backend needs the ray extra: pip install -e '.[ray]'")
    (tmp_path / "sweep.toml").write_text(SWEEP)
    out = tmp_path / "out"
    # the run's temporary files (Ray's session folder) go here: a short path, as Ray's unix sockets need
    tmp = Path(tempfile.mkdtemp(prefix="qv-"))
    main = subprocess.Popen([sys.executable, "-m", "quavmj.cli", "sweep", str(tmp_path / "sweep.toml"), "--out",
                             str(out), "--quiet", "--workers", "2", "--keep-runs", "--backend", backend], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, "TMPDIR": str(tmp)})
    family: list = []
    try:
        deadline = time.monotonic() + 900
        while len(list(out.glob("runs/*/.quavmj-run.lock"))) < 2:  # both workers are stepping a run
            assert main.poll() is None, f"the sweep exited {main.returncode}"
            assert time.monotonic() < deadline, "timed out waiting for the workers"
            time.sleep(0.2)
        family = psutil.Process(main.pid).children(recursive=True)
        assert len(family) >= 2
        main.send_signal(signal.SIGKILL)
        main.wait()
        gone, alive = psutil.wait_procs(family, timeout=10)
        assert alive == [], [(p.pid, p.cmdline()[:3]) for p in alive]
        if backend == "ray":  # its session folder, which the killed driver could not remove, is gone too
            deadline = time.monotonic() + 5
            while list(tmp.glob("quavmj-ray-*")) and time.monotonic() < deadline:
                time.sleep(0.2)
            assert not list(tmp.glob("quavmj-ray-*"))
    finally:  # whatever is left (orphans are no longer our children: kill them by the pids seen)
        shutil.rmtree(tmp, ignore_errors=True)
        if main.poll() is None:
            main.kill()
            main.wait()
        for p in family + psutil.Process().children(recursive=True):
            try:
                p.kill()
            except psutil.NoSuchProcess:
                pass
