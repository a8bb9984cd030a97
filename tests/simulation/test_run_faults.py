"""Faults a user's machine produces: a full disk, a second run into a directory, a killed run's
leftovers, SIGTERM/SIGHUP, a bug of quavmj's. Each ends in one line and a documented exit status,
with nothing incomplete under a final name and no temporary file left (issue 20)."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import LockHolder

import quavmj.cli

SHORT = ("--quiet", "--duration", "0.3")


def _cli(argv: list[str], capfd) -> tuple[int, str]:
    code = quavmj.cli.main(argv)
    return code, capfd.readouterr().err


def _names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def _quavmj(*args: str, cwd: Path, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "quavmj.cli", *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


# -- a full disk ------------------------------------------------------------------------------


def test_a_full_disk_while_writing_the_npz_is_one_line_exit_1_and_leaves_no_file(tmp_path, monkeypatch, capfd):
    def no_space(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(np.lib.format, "write_array", no_space)
    out = tmp_path / "run"
    code, err = _cli(["run", "--out", str(out), *SHORT], capfd)
    assert code == 1
    last = err.strip().splitlines()[-1]
    assert last.startswith(f"quavmj: error: cannot write {out}/timeseries.npz: No space left on device (it needs about ")
    assert "Traceback" not in err
    # no npz, no summary, no temporary file; the lock file marks it re-runnable (issue 38: a lone
    # scenario.toml left the same command refused with "directory exists")
    assert _names(out) == [".quavmj-run.lock"]


FSIZE_LIMITED = textwrap.dedent("""
    import resource, signal, sys
    import quavmj.cli, quavmj.simulation.runner as runner

    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG instead
    warm_up = runner._warm_up

    def then_the_disk_fills(*args, **kwargs):  # once the kernels are loaded (their cache is not limited)
        seconds = warm_up(*args, **kwargs)
        resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[1]), int(sys.argv[1])))
        return seconds

    runner._warm_up = then_the_disk_fills
    sys.exit(quavmj.cli.main(sys.argv[2:]))
""")


def test_a_recording_cut_by_a_full_disk_is_removed_and_said_in_one_line(tmp_path):
    """rerun only logs a failed write: the truncated file (no footer) used to be published."""
    out = tmp_path / "run"
    # the 0.3 s run: npz ~0.1 MB, recording ~2.5 MB; the disk fills near its end. (Filled while rerun
    # writes its blueprint, in `save`, rerun 0.41 hangs: a bug of its own, not worked around here.)
    limit = 2_400_000
    proc = subprocess.run([sys.executable, "-c", FSIZE_LIMITED, str(limit), "run", "--out", str(out), "--record",
                           *SHORT], capture_output=True, text=True, cwd=tmp_path, timeout=900)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("quavmj: error: recording.rrd not written (cannot write"), proc.stderr
    assert f"the run's other files are in {out}" in last
    assert _names(out) == ["scenario.toml", "summary.json", "timeseries.npz"]


# -- one run per directory --------------------------------------------------------------------



def test_a_second_run_into_a_locked_directory_exits_2_naming_the_holder(tmp_path, capfd):
    out = tmp_path / "run"
    out.mkdir()
    with LockHolder(out) as pid:
        code, err = _cli(["run", "--out", str(out), "--force", *SHORT], capfd)
    assert code == 2
    assert err == (f"quavmj: error: --out {out}: in use by another quavmj run (pid {pid}); "
                   "wait for it or choose another --out\n")
    assert _names(out) == [".quavmj-run.lock"]


def test_force_removes_every_output_of_the_earlier_run(tmp_path, capfd):
    out = tmp_path / "run"
    out.mkdir()
    stale = {"recording.rrd": b"an earlier run's recording", "summary.json": b"{}", "timeseries.npz": b"old",
             ".timeseries.npz.123.tmp": b"x" * 1000, ".summary.json.abc.tmp": b"{", "notes.txt": b"mine"}
    for name, data in stale.items():
        (out / name).write_bytes(data)
    code, err = _cli(["run", "--out", str(out), "--force", *SHORT], capfd)
    assert code == 0, err
    assert _names(out) == ["notes.txt", "scenario.toml", "summary.json", "timeseries.npz"]
    assert json.loads((out / "summary.json").read_text())["status"] == "ok"


def test_a_killed_runs_leftovers_are_reused_without_force(tmp_path, capfd):
    """kill -9 while stepping left a directory that blocked the same command ("directory exists")."""
    out = tmp_path / "run"
    proc = _quavmj("run", "--out", str(out), "--quiet", "--duration", "60", cwd=tmp_path)
    try:
        _wait_for(lambda: (out / ".quavmj-run.lock").exists(), proc)
    finally:
        proc.kill()
        proc.communicate()
    assert ".quavmj-run.lock" in _names(out)
    (out / ".timeseries.npz.4242.tmp").write_bytes(b"x" * 1000)  # as if killed while writing
    code, err = _cli(["run", "--out", str(out), *SHORT], capfd)
    assert code == 0, err
    assert _names(out) == ["scenario.toml", "summary.json", "timeseries.npz"]


def test_a_directory_with_a_finished_run_still_needs_force(tmp_path, capfd):
    out = tmp_path / "run"
    out.mkdir()
    (out / ".quavmj-run.lock").write_text("")
    (out / "summary.json").write_text("{}")
    code, err = _cli(["run", "--out", str(out), *SHORT], capfd)
    assert code == 2
    assert err == f"quavmj: error: --out {out}: directory exists (use --force to write into it)\n"


# -- SIGTERM and SIGHUP -----------------------------------------------------------------------


def _wait_for(ready, proc: subprocess.Popen, timeout: float = 900.0) -> None:
    deadline = time.monotonic() + timeout
    while not ready():
        if proc.poll() is not None:
            raise AssertionError(f"exited {proc.returncode}: {proc.stderr.read() if proc.stderr else ''}")
        if time.monotonic() > deadline:
            raise AssertionError("timed out")
        time.sleep(0.05)


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_a_stop_signal_ends_a_run_like_ctrl_c(signum, tmp_path):
    out = tmp_path / "run"
    proc = _quavmj("run", "--out", str(out), "--quiet", "--duration", "60", cwd=tmp_path)
    _wait_for(lambda: (out / ".quavmj-run.lock").exists(), proc)  # taken when stepping starts
    time.sleep(1.0)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert "(partial results written)" in err.splitlines()[-1]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert 0 < summary["sim_s"] < 60
    assert _names(out) == ["scenario.toml", "summary.json", "timeseries.npz"]


# -- quavmj's own bugs are not the user's bad input -------------------------------------------


@pytest.mark.parametrize("error", [RuntimeError("boom"), ValueError("an internal check")], ids=["RuntimeError", "ValueError"])
def test_an_unexpected_exception_exits_1_as_an_internal_error_with_its_traceback_saved(error, tmp_path, monkeypatch, capfd):
    import quavmj.simulation.runner

    def broken(*args, **kwargs):
        raise error

    monkeypatch.setattr(quavmj.simulation.runner, "run", broken)
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    code, err = _cli(["run", "--out", str(tmp_path / "run"), *SHORT], capfd)
    assert code == 1
    line = err.strip().splitlines()[-1]
    assert line.startswith(f"quavmj: internal error: {type(error).__name__}: {error} (traceback in {tmp_path}/")
    saved = Path(line.split("(traceback in ")[1].split(")")[0])
    assert "Traceback" in saved.read_text() and str(error) in saved.read_text()
    assert "Traceback" not in err


# -- memory, before work ----------------------------------------------------------------------


def test_a_run_over_the_configured_memory_cap_is_refused_before_anything_is_written(tmp_path, monkeypatch, capfd):
    monkeypatch.setenv("QUAVMJ_MEMORY_LIMIT", "1M")
    out = tmp_path / "run"
    code, err = _cli(["run", "--out", str(out), "--quiet", "--duration", "2"], capfd)
    assert code == 2
    assert err == ("quavmj: error: duration: this run needs about 1.73 MB of memory (1.49 MB for its log of 200 rows x 4 "
                   "agents, 0.24 MB for 2000 steps), more than the cap QUAVMJ_MEMORY_LIMIT (1.05 MB): log fewer rows "
                   "(output.log_every = 100) or simulate less\n")
    assert not out.exists()


def test_a_run_larger_than_the_machine_is_refused_not_a_memory_error(tmp_path, capfd):
    code, err = _cli(["run", "--out", str(tmp_path / "run"), "--quiet", "--duration", "1e9"], capfd)
    assert code == 2
    assert err.startswith("quavmj: error: duration: this run needs about 863200.00 GB of memory") and err.count("\n") == 1
    assert "more than the memory available" in err
    assert not (tmp_path / "run").exists()


def test_a_large_formation_is_announced_before_its_scene_builds(tmp_path, monkeypatch, capfd):
    """N = 100000 used to sit silent for minutes building the scene."""
    import quavmj.simulation.runner
    from quavmj.bench.rows import scenario_for
    from quavmj.config.scenario import dump_scenario, load_scenario

    (tmp_path / "big.toml").write_text(dump_scenario(load_scenario(scenario_for(600, 0.01))))

    def stop(*args, **kwargs):  # the note must come before the run starts
        raise KeyboardInterrupt

    monkeypatch.setattr(quavmj.simulation.runner, "run", stop)
    code, err = _cli(["run", str(tmp_path / "big.toml"), "--out", str(tmp_path / "run"), "--quiet"], capfd)
    assert code == 130
    assert err.splitlines()[0] == ("quavmj: N = 600 agents: building the scene takes about 24 s here (40 ms per agent), "
                                   "before the first step")


def test_a_large_scene_shows_its_progress_while_it_builds(monkeypatch):
    """The progress display says how far the scene is while it builds (LARGE_N lowered to 4 here)."""
    from quavmj.physics import scene
    from quavmj.simulation import run_budget

    monkeypatch.setattr(run_budget, "LARGE_N", 4)
    monkeypatch.setattr(scene, "_COMPILED", {})  # composed here, not taken from an earlier test's build
    said: list[str] = []
    quavmj.run("paper", overrides={"duration": 0.01}, phase=said.append)
    building = [s for s in said if s.startswith("building the scene")]
    assert building == [f"building the scene: {i}/4 agents ({25 * i} %)" for i in (1, 2, 3)]
    assert said[len(building)] == "compiling the MuJoCo model of 4 agents …"
    said.clear()
    quavmj.run("paper", overrides={"duration": 0.01}, phase=said.append)  # built before: nothing to wait for
    assert not [s for s in said if "scene" in s or "MuJoCo model" in s]
    said.clear()
    monkeypatch.setattr(run_budget, "LARGE_N", 5)  # below it: nothing said before the loop
    quavmj.run("paper", overrides={"duration": 0.01}, phase=said.append)
    assert not [s for s in said if "scene" in s or "MuJoCo model" in s]
