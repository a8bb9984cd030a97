"""One writer per output directory, for every command that writes one (issue 38, item 1).

Before: two identical sweeps into one directory both did all the work (rows.jsonl: 8 lines for 4
runs), two different sweeps mixed their rows, and a study, ``reproduce`` and ``render`` took no
lock at all. Now each holds ``DIR/.quavmj-run.lock`` (quavmj.outputs.rundir.lock) for as long as it
writes; the second writer exits 2 naming the first's pid, and a directory holding another sweep's
or study's definition is refused unless ``--force``, which starts it afresh.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import LockHolder

import quavmj.cli
from quavmj.outputs.rundir.files import OutputDirError
from quavmj.outputs.rundir.lock import (
    LOCK_NAME,
    STUDY_DIR,
    SWEEP_DIR,
    RunDirLocked,
    claim_definition_dir,
    holder,
    locked_dir,
    release_dir,
)

SWEEP = 'duration = 0.1\nseeds = [3, 4]\nmetrics = ["min_margin.att1.min"]\n'
OTHER_SWEEP = 'duration = 0.1\nseeds = [5, 6]\nmetrics = ["min_margin.att1.min"]\n'


def _names(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def _cli(argv: list[str], capfd) -> tuple[int, str]:
    code = quavmj.cli.main(argv)
    return code, capfd.readouterr().err


def _locked_line(out: Path, pid: int) -> str:
    return (f"quavmj: error: --out {out}: in use by another quavmj run (pid {pid}); wait for it or choose another "
            "--out\n")


# -- the second writer exits 2 naming the first ---------------------------------------------


def test_a_sweep_into_a_held_directory_exits_2_naming_the_holder(tmp_path, capfd):
    (tmp_path / "s.toml").write_text(SWEEP)
    out = tmp_path / "out"
    with LockHolder(out) as pid:
        code, err = _cli(["sweep", str(tmp_path / "s.toml"), "--out", str(out), "--quiet"], capfd)
    assert (code, err) == (2, _locked_line(out, pid))
    assert _names(out) == [LOCK_NAME]  # nothing written: no sweep.toml, no rows


def test_a_study_into_a_held_directory_exits_2_naming_the_holder(tmp_path, capfd):
    out = tmp_path / "out"
    with LockHolder(out) as pid:
        code, err = _cli(["study", "robustness", "--quick", "--out", str(out), "--quiet"], capfd)
    assert (code, err) == (2, _locked_line(out, pid))
    assert _names(out) == [LOCK_NAME]


def test_reproduce_into_a_held_directory_exits_2_naming_the_holder(tmp_path, capfd):
    out = tmp_path / "out"
    with LockHolder(out) as pid:
        code, err = _cli(["reproduce", "--out", str(out), "--force", "--duration", "0.1"], capfd)
    assert (code, err) == (2, _locked_line(out, pid))
    assert _names(out) == [LOCK_NAME]


def test_render_into_a_directory_a_run_holds_exits_2_naming_it(tmp_path, capfd):
    run_dir = tmp_path / "run"
    with LockHolder(run_dir) as pid:
        code, err = _cli(["render", str(run_dir), "--quiet"], capfd)
    assert (code, err) == (2, _locked_line(run_dir, pid))


def test_a_run_is_refused_while_a_sweep_holds_its_directory(tmp_path):
    claim_definition_dir(tmp_path / "d", SWEEP_DIR, "a = 1\n")
    try:
        assert holder(tmp_path / "d") == str(os.getpid())
        from quavmj.outputs.rundir.lock import check_run_dir

        with pytest.raises(RunDirLocked, match=f"pid {os.getpid()}"):
            check_run_dir(tmp_path / "d", force=True)
    finally:
        release_dir(tmp_path / "d")
    assert _names(tmp_path / "d") == ["sweep.toml"]  # the lock file goes with the lock


# -- one definition per directory -----------------------------------------------------------


def test_a_directory_holding_another_sweep_is_refused_and_force_starts_it_afresh(tmp_path):
    out = tmp_path / "d"
    claim_definition_dir(out, SWEEP_DIR, "# 4 runs\nbase = 'paper'\n")
    (out / "rows.jsonl").write_text('{"key": "old"}\n')
    (out / "results.parquet").write_bytes(b"old")
    (out / "plot_seed.png").write_bytes(b"old")
    (out / ".rows.jsonl.123.tmp").write_bytes(b"old")
    (out / "notes.txt").write_text("mine")
    (out / "runs" / "abc").mkdir(parents=True)
    (out / "runs" / "abc" / "summary.json").write_text("{}")
    release_dir(out)
    # the same sweep with another --limit (a header comment): resumed, nothing removed
    claim_definition_dir(out, SWEEP_DIR, "# 2 runs, --limit 2\nbase = 'paper'\n")
    release_dir(out)
    assert (out / "rows.jsonl").exists()
    with pytest.raises(OutputDirError, match=r"holds a different sweep \(its sweep.toml differs\).*--force"):
        claim_definition_dir(out, SWEEP_DIR, "base = 'hover'\n")
    assert (out / "sweep.toml").read_text() == "# 2 runs, --limit 2\nbase = 'paper'\n"  # untouched
    assert holder(out) is None  # and not left locked
    claim_definition_dir(out, SWEEP_DIR, "base = 'hover'\n", force=True)
    release_dir(out)
    assert _names(out) == ["notes.txt", "sweep.toml"]  # every output of the other sweep gone, the user's file kept
    assert (out / "sweep.toml").read_text() == "base = 'hover'\n"


def test_a_directory_holding_another_study_is_refused_and_force_starts_it_afresh(tmp_path):
    out = tmp_path / "d"
    claim_definition_dir(out, STUDY_DIR, "seeds = 10\n")
    for name in ("rows.jsonl", "results.parquet", "sessions.jsonl", "robustness.md", "fig_axis_wind.png"):
        (out / name).write_text("old")
    release_dir(out)
    with pytest.raises(OutputDirError, match="holds a different study"):
        claim_definition_dir(out, STUDY_DIR, "seeds = 3\n")
    claim_definition_dir(out, STUDY_DIR, "seeds = 3\n", force=True)
    release_dir(out)
    assert _names(out) == ["study.toml"]


def test_a_study_directory_is_not_a_sweep_directory(tmp_path):
    claim_definition_dir(tmp_path / "d", STUDY_DIR, "seeds = 3\n")
    release_dir(tmp_path / "d")
    with pytest.raises(OutputDirError, match=r"not empty and not a sweep directory \(no sweep.toml\)"):
        claim_definition_dir(tmp_path / "d", SWEEP_DIR, "seeds = 3\n", force=True)


def test_the_same_process_may_claim_its_own_directory_again(tmp_path):
    out = tmp_path / "d"
    claim_definition_dir(out, STUDY_DIR, "seeds = 3\n")
    claim_definition_dir(out, STUDY_DIR, "seeds = 3\n")  # a study resumed in the same process
    release_dir(out)
    assert holder(out) is None


def test_locked_dir_holds_and_releases(tmp_path):
    with locked_dir(tmp_path / "d") as d:
        assert holder(d) == str(os.getpid())
        with pytest.raises(RunDirLocked):  # a run into it (its own lock, another open file)
            from quavmj.outputs.rundir.lock import RunLock

            RunLock(d)
    assert holder(tmp_path / "d") is None and _names(tmp_path / "d") == []


def test_the_cli_refuses_another_sweep_then_force_starts_afresh(tmp_path, capfd):
    """The issue's case end to end: a different sweep into D used to exit 0 and mix its rows."""
    (tmp_path / "a.toml").write_text(SWEEP)
    (tmp_path / "b.toml").write_text(OTHER_SWEEP)
    out = tmp_path / "out"
    code, err = _cli(["sweep", str(tmp_path / "a.toml"), "--out", str(out), "--workers", "1", "--limit", "1",
                      "--quiet"], capfd)
    assert code == 0, err
    first = (out / "rows.jsonl").read_text()
    code, err = _cli(["sweep", str(tmp_path / "b.toml"), "--out", str(out), "--workers", "1", "--limit", "1",
                      "--quiet"], capfd)
    assert code == 2 and err.startswith(f"quavmj: error: --out {out}: holds a different sweep") and err.count("\n") == 1
    assert (out / "rows.jsonl").read_text() == first
    code, err = _cli(["sweep", str(tmp_path / "b.toml"), "--out", str(out), "--workers", "1", "--limit", "1",
                      "--quiet", "--force"], capfd)
    assert code == 0, err
    rows = [json.loads(line) for line in (out / "rows.jsonl").read_text().splitlines()]
    assert [r["seed"] for r in rows] == [5]  # only the new sweep's row
    assert LOCK_NAME not in _names(out)


@pytest.mark.slow  # two sweeps' worker processes
def test_two_identical_sweeps_started_together_do_the_work_once(tmp_path):
    (tmp_path / "s.toml").write_text(SWEEP)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "quavmj.cli", "sweep", str(tmp_path / "s.toml"), "--out", str(out), "--workers", "1",
           "--quiet"]
    first = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while holder(out) is None:
        assert first.poll() is None and time.monotonic() < deadline, first.stderr.read() if first.stderr else ""
        time.sleep(0.05)
    second = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    _, err = first.communicate(timeout=600)
    assert first.returncode == 0, err
    assert second.returncode == 2
    assert second.stderr == _locked_line(out, first.pid).replace("quavmj: error: ", "quavmj: error: ", 1)
    assert len((out / "rows.jsonl").read_text().splitlines()) == 2  # 2 runs, 2 rows
