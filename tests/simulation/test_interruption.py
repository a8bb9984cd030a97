"""A run stopped at any instant leaves its directory marked and re-runnable by the same command
(issue 38, item 3).

Before: SIGTERM while ``timeseries.npz`` was written exited 130 leaving a complete npz, no
``summary.json`` and no lock file, and the same command then failed with "directory exists (use
--force …)". Now such a directory holds either a summary (``interrupted`` when the loop was
stopped) or nothing but the lock file, and the same command runs again there without ``--force``.
"""

from __future__ import annotations

import json
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import quavmj.cli
import quavmj.simulation.writing as writing
from quavmj.outputs.rundir.lock import LOCK_NAME
from quavmj.processes.stop_signals import SignalInterrupt

SHORT = ["--quiet", "--duration", "0.3"]


def _names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def _cli(argv: list[str], capfd) -> tuple[int, str]:
    code = quavmj.cli.main(argv)
    return code, capfd.readouterr().err


@pytest.mark.parametrize("when", ["after", "during"])
def test_sigterm_while_the_npz_is_written_leaves_a_marked_rerunnable_directory(when, tmp_path, monkeypatch, capfd):
    real = writing.write_npz_atomic

    def then_sigterm(path, arrays):  # the signal arrives as the npz is (or has just been) written
        if when == "after":
            real(path, arrays)
        raise SignalInterrupt(signal.SIGTERM)

    monkeypatch.setattr(writing, "write_npz_atomic", then_sigterm)
    out = tmp_path / "run"
    code, err = _cli(["run", "--out", str(out), *SHORT], capfd)
    assert code == 130 and err.strip().splitlines()[-1] == "quavmj: interrupted by SIGTERM"
    assert _names(out) == [LOCK_NAME]  # no unmarked npz; the lock file marks a stopped run
    monkeypatch.setattr(writing, "write_npz_atomic", real)
    code, err = _cli(["run", "--out", str(out), *SHORT], capfd)  # the same command, no --force
    assert code == 0, err
    assert _names(out) == ["scenario.toml", "summary.json", "timeseries.npz"]


def test_a_full_disk_at_the_summary_leaves_the_directory_rerunnable(tmp_path, monkeypatch, capfd):
    import errno
    import os

    real = writing.write_atomic

    def full_at_summary(path, data):
        if Path(path).name == "summary.json":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real(path, data)

    monkeypatch.setattr(writing, "write_atomic", full_at_summary)
    out = tmp_path / "run"
    code, err = _cli(["run", "--out", str(out), *SHORT], capfd)
    assert code == 1 and "No space left on device" in err
    assert _names(out) == [LOCK_NAME]
    monkeypatch.setattr(writing, "write_atomic", real)
    code, err = _cli(["run", "--out", str(out), *SHORT], capfd)
    assert code == 0, err


def test_an_interrupted_runs_directory_is_rerun_without_force(tmp_path, capfd):
    out = tmp_path / "run"
    out.mkdir()
    (out / "scenario.toml").write_text("")
    (out / "timeseries.npz").write_bytes(b"partial")
    (out / "summary.json").write_text(json.dumps({"status": "interrupted"}))
    code, err = _cli(["run", "--out", str(out), *SHORT], capfd)
    assert code == 0, err
    assert json.loads((out / "summary.json").read_text())["status"] == "ok"


@pytest.mark.parametrize("status", ["ok", "diverged", "violated"])
def test_a_finished_runs_directory_still_needs_force(status, tmp_path, capfd):
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text(json.dumps({"status": status}))
    code, err = _cli(["run", "--out", str(out), *SHORT], capfd)
    assert code == 2 and err == f"quavmj: error: --out {out}: directory exists (use --force to write into it)\n"


def test_an_interrupted_summary_beside_a_users_file_still_needs_force(tmp_path, capfd):
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text(json.dumps({"status": "interrupted"}))
    (out / "notes.txt").write_text("mine")
    code, _ = _cli(["run", "--out", str(out), *SHORT], capfd)
    assert code == 2


@pytest.mark.slow  # a dozen runs in fresh processes
def test_sigterm_at_any_instant_leaves_a_marked_directory_that_the_same_command_reruns(tmp_path):
    """SIGTERM at random instants from start-up to the last file: the directory holds a summary and
    complete files, or only the lock file, or nothing; the same command then exits 0."""
    rng = random.Random(38)
    cmd = [sys.executable, "-m", "quavmj.cli", "run", "--quiet", "--duration", "4", "--set", "output.log_every=1"]
    for i in range(10):
        out = tmp_path / f"run{i}"
        proc = subprocess.Popen([*cmd, "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(rng.uniform(0.5, 12.0))
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=300)
        assert proc.returncode in (0, 130), err
        if out.exists():
            names = _names(out)
            if "summary.json" in names:
                assert names == ["scenario.toml", "summary.json", "timeseries.npz"], names
                status = json.loads((out / "summary.json").read_text())["status"]
                assert status == ("ok" if proc.returncode == 0 else "interrupted")
            else:
                assert names == [LOCK_NAME], names
        again = subprocess.run([*cmd, "--out", str(out)], capture_output=True, text=True, timeout=300)
        if proc.returncode == 0:
            assert again.returncode == 2  # a finished run is not overwritten without --force
        else:
            assert again.returncode == 0, again.stderr
