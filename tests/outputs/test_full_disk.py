"""A real full disk (a small tmpfs) during ``--record``, a ``--keep-runs`` sweep and ``quavmj
render`` (issue 38, item 7): one line naming the file, exit 1, nothing incomplete under a final
name, no temporary file, and the same command finishes once there is room.

Found by these tests: ``quavmj render`` onto a full disk exited 0 leaving a truncated video.mp4
(ffmpeg reported the error on its own stderr only), and a ``--keep-runs`` sweep journalled every
run that hit the full disk as a ``failed`` row, so re-running it after freeing space never redid
them. Needs ``mount -t tmpfs`` (root); skipped where mounting is not permitted.
"""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

import quavmj.cli
from quavmj.outputs.rundir.files import _mp4_complete


class Tmpfs:
    def __init__(self, path: Path, size: str):
        self.path = path
        path.mkdir(parents=True, exist_ok=True)
        proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)], capture_output=True,
                              text=True)
        if proc.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.strip() or proc.returncode}")

    def grow(self, size: str) -> None:  # a remount keeps the files: "free some space"
        subprocess.run(["mount", "-o", f"remount,size={size}", str(self.path)], check=True)

    def unmount(self) -> None:
        subprocess.run(["umount", str(self.path)], check=False)


@pytest.fixture
def tmpfs(tmp_path):
    made: list[Tmpfs] = []

    def make(size: str) -> Tmpfs:
        made.append(Tmpfs(tmp_path / f"disk{len(made)}", size))
        return made[-1]

    yield make
    for fs in made:
        fs.unmount()


def _cli(argv: list[str], capfd) -> tuple[int, str]:
    code = quavmj.cli.main(argv)
    return code, capfd.readouterr().err


def _files(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file())


def _no_temporaries(folder: Path) -> None:
    assert not [n for n in _files(folder) if n.endswith(".tmp") or Path(n).name.startswith(".video.")]


def _error_line(err: str) -> str:
    errors = [line for line in err.splitlines() if line.startswith("quavmj: error:") or "internal error" in line]
    assert len(errors) == 1, err
    assert "Traceback" not in err and "please report it" not in err
    return errors[0]


@pytest.mark.parametrize("size", ["1m", "600k"])
def test_a_full_disk_during_record(size, tmpfs):
    """At 600 kB the disk fills while rerun writes the file's header (its saved blueprint), where rerun's
    save() never returns: the writer is given up after STALL_S without growth (rerun.writer_thread)."""
    disk = tmpfs(size)
    out = disk.path / "run"
    argv = [sys.executable, "-m", "quavmj.cli", "run", "--record", "--quiet", "--duration", "2", "--out", str(out)]
    try:
        proc = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        pytest.fail("quavmj run --record hung on a full disk")
    assert proc.returncode == 1, proc.stderr
    assert "No space left on device" in _error_line(proc.stderr)
    _no_temporaries(disk.path)
    for name in _files(out):  # whatever is left under a final name is complete
        if name == "timeseries.npz":
            assert zipfile.ZipFile(out / name).testzip() is None
        if name == "summary.json":
            json.loads((out / name).read_text())
    disk.grow("20m")
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=300)  # the same command, no --force
    assert proc.returncode == 0, proc.stderr
    assert _files(out) == ["recording.rrd", "scenario.toml", "summary.json", "timeseries.npz"]


def test_a_full_disk_during_a_keep_runs_sweep_then_resume(tmpfs, tmp_path, capfd):
    disk = tmpfs("300k")
    sweep_file = tmp_path / "s.toml"
    sweep_file.write_text('duration = 0.5\nseeds = [1, 2, 3, 4]\nmetrics = ["min_margin.att1.min"]\n')
    out = disk.path / "sweep"
    argv = ["sweep", str(sweep_file), "--out", str(out), "--keep-runs", "--workers", "2", "--quiet"]
    code, err = _cli(argv, capfd)
    assert code == 1
    line = _error_line(err)
    assert "No space left on device" in line and line.endswith("re-run the same command to resume "
                                                               f"({line.split('(')[-1]}")
    rows = [json.loads(r) for r in (out / "rows.jsonl").read_text().splitlines() if r.strip()]
    assert len(rows) < 4 and all(r["status"] == "ok" for r in rows)  # no run journalled as failed by the disk
    _no_temporaries(disk.path)
    disk.grow("20m")
    code, err = _cli(argv, capfd)
    assert code == 0, err
    rows = [json.loads(r) for r in (out / "rows.jsonl").read_text().splitlines() if r.strip()]
    assert sorted(r["seed"] for r in rows) == [1, 2, 3, 4] and all(r["status"] == "ok" for r in rows)
    assert sorted(p.name for p in (out / "runs").iterdir()) == sorted(r["key"] for r in rows)
    for key in (r["key"] for r in rows):
        assert _files(out / "runs" / key) == ["scenario.toml", "summary.json", "timeseries.npz"]


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("finished") / "run"
    assert quavmj.cli.main(["run", "--quiet", "--duration", "2", "--out", str(out)]) == 0
    return out


def test_a_full_disk_during_render(finished_run, tmpfs, capfd):
    disk = tmpfs("40k")
    video = disk.path / "video.mp4"
    argv = ["render", str(finished_run), "--out", str(video), "--quiet"]
    code, err = _cli(argv, capfd)
    assert code == 1
    assert _error_line(err) == f"quavmj: error: cannot write {video}: No space left on device"
    assert _files(disk.path) == []  # no truncated video, no temporary file
    disk.grow("20m")
    code, err = _cli(argv, capfd)
    assert code == 0, err
    assert _mp4_complete(video)


def test_an_incomplete_mp4_is_told_from_a_complete_one(finished_run, tmp_path):
    video = tmp_path / "v.mp4"
    assert quavmj.cli.main(["render", str(finished_run), "--out", str(video), "--quiet"]) == 0
    data = video.read_bytes()
    assert _mp4_complete(video)
    for cut in (len(data) - 1, len(data) // 2, 9):
        (tmp_path / "cut.mp4").write_bytes(data[:cut])
        assert not _mp4_complete(tmp_path / "cut.mp4")
    (tmp_path / "junk.mp4").write_bytes(np.arange(1000, dtype=np.uint8).tobytes())
    assert not _mp4_complete(tmp_path / "junk.mp4")
