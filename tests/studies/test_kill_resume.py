"""Issue 38, item 7 (what the audit did not conclude, tested now): ``kill -9`` of a sweep then
resume; ``kill -9`` of the vector environment's caller (its workers gone within 5 s); a sweep's
results with 1 and 2 workers identical; a study file with no ``[[axis]]`` exits within 2 s of its
error. The ones that need worker processes stepping are slow-marked; each has a quick counterpart.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from quavmj.outputs.rundir.lock import (
    LOCK_NAME,
    SWEEP_DIR,
    claim_definition_dir,
    holder,
    release_dir,
)
from quavmj.studies.sweep.runner import sweep

SWEEP = 'duration = 0.3\nseeds = [1, 2, 3, 4]\nmetrics = ["min_margin.att1.min", "max_track_err.max"]\n'
TIMING = {"wall_s"}


def _rows(out: Path) -> dict[str, dict]:
    rows = {}
    for line in (out / "rows.jsonl").read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        rows[row["key"]] = {k: v for k, v in row.items() if k not in TIMING}
    return rows


def test_a_sweeps_results_with_one_and_two_workers_are_identical(tmp_path):
    (tmp_path / "s.toml").write_text(SWEEP)
    one = sweep(tmp_path / "s.toml", tmp_path / "one", workers=1, limit=2)
    two = sweep(tmp_path / "s.toml", tmp_path / "two", workers=2, limit=2)
    assert one.executed == two.executed == 2
    assert _rows(tmp_path / "one") == _rows(tmp_path / "two")
    assert (tmp_path / "one" / "aggregate.csv").read_text() == (tmp_path / "two" / "aggregate.csv").read_text()


def test_a_killed_sweeps_directory_is_taken_over(tmp_path):
    """Quick form of the kill -9 case: a stale lock file (its holder dead) and a torn last row."""
    out = tmp_path / "out"
    claim_definition_dir(out, SWEEP_DIR, "seeds = [1]\n")
    release_dir(out)
    (out / LOCK_NAME).write_text("999999\n")  # as a killed sweep leaves it: the file, no lock
    (out / "rows.jsonl").write_text('{"key": "a", "status": "ok"}\n{"key": "b", "sta')
    assert holder(out) is None
    claim_definition_dir(out, SWEEP_DIR, "seeds = [1]\n")
    assert holder(out) == str(os.getpid())
    release_dir(out)


@pytest.mark.slow  # worker processes start and step before the kill
def test_kill_9_of_a_sweep_then_resume_loses_and_duplicates_nothing(tmp_path):
    (tmp_path / "s.toml").write_text(SWEEP)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "quavmj.cli", "sweep", str(tmp_path / "s.toml"), "--out", str(out), "--workers", "1",
           "--quiet", "--keep-runs"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 600
    while not (out / "rows.jsonl").exists() or not (out / "rows.jsonl").read_text().strip():
        assert proc.poll() is None and time.monotonic() < deadline, f"the sweep exited {proc.returncode}"
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = _rows(out)
    assert 1 <= len(done) < 4
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    rows = _rows(out)
    assert len((out / "rows.jsonl").read_text().splitlines()) == 4  # no row twice
    assert {k: rows[k] for k in done} == done  # the finished rows are kept as they were
    fresh = tmp_path / "fresh"
    assert subprocess.run([*cmd[:6], str(fresh), *cmd[7:]], capture_output=True, timeout=600).returncode == 0
    assert _rows(fresh) == rows  # the resumed sweep's rows are an uninterrupted sweep's
    for key in rows:
        assert sorted(p.name for p in (out / "runs" / key).iterdir()) == ["scenario.toml", "summary.json",
                                                                          "timeseries.npz"]


VECTOR_CALLER = textwrap.dedent("""
    import json, sys
    from quavmj.envs.vector import FormationVectorEnv

    env = FormationVectorEnv(num_envs=2, workers=2, scenario="hover")
    env.reset(seed=0)
    print(json.dumps([p.pid for p in env._procs]), flush=True)
    import time
    time.sleep(600)
""")


@pytest.mark.slow  # a worker process builds its environment before the kill
def test_kill_9_of_the_vector_envs_caller_ends_its_workers_within_5_s(tmp_path):
    psutil = pytest.importorskip("psutil")
    proc = subprocess.Popen([sys.executable, "-c", VECTOR_CALLER], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        line = proc.stdout.readline()
        assert line, proc.stderr.read()
        workers = [psutil.Process(pid) for pid in json.loads(line)]
        assert workers and all(w.is_running() for w in workers)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        start = time.monotonic()
        _, alive = psutil.wait_procs(workers, timeout=5)
        assert alive == [], f"still running {time.monotonic() - start:.1f} s after kill -9: {[p.pid for p in alive]}"
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()


def test_a_study_file_with_no_axis_exits_within_2_s_of_its_error(tmp_path):
    (tmp_path / "bad.toml").write_text('name = "bad"\nbase = "paper"\nseeds = 1\n'
                                       '[[controller]]\nname = "PID"\nset = { "controller.kind" = "pid" }\n')
    proc = subprocess.Popen([sys.executable, "-m", "quavmj.cli", "study", "robustness", "--file",
                             str(tmp_path / "bad.toml"), "--out", str(tmp_path / "out"), "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    line = proc.stderr.readline()
    said = time.monotonic()
    proc.communicate(timeout=60)
    assert time.monotonic() - said < 2.0  # was 1.5-2.1 s here (the interpreter's final collections)
    assert proc.returncode == 2 and line.startswith("quavmj: error: ") and "axis" in line, line
    assert not (tmp_path / "out").exists()  # refused before the directory is made
