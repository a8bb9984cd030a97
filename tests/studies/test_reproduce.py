"""`quavmj reproduce`: every file on a short run, numbers traced to the run data, Table-1 ordering."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from quavmj.outputs.rundir.data import RunData
from quavmj.studies.paper.experiments import ERRATA, MAIN
from quavmj.studies.paper.figures import FIGURES
from quavmj.studies.paper.reproduce import reproduce, run_set, write_outputs

DURATION = 1.5  # > t_s would be nicer, but the files and their provenance are what is tested here
# What each run does in DURATION s: the paper's set flies (strong D1 + D2 too: it has not diverged yet),
# two literal readings diverge at these instants [s] and one is refused by the t = 0 checks.
SHORT_DIVERGED = {"errata_eso_gains": 0.461, "errata_signs": 0.219}
SHORT_REJECTED = {"errata_no_tilt_clamp"}


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "quavmj.cli", "reproduce", *args],
                          capture_output=True, text=True, timeout=900)


@pytest.fixture(scope="module")
def short_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro") / "out"
    proc = cli("--out", str(out), "--duration", str(DURATION), "--errata", "--quiet")
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.mark.slow
def test_short_command_writes_every_file(short_dir):
    for name in FIGURES:
        png = short_dir / "figures" / name
        assert png.stat().st_size > 10_000, name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for name in ("table1.md", "table1.csv", "report.md", "errata.md"):
        assert (short_dir / name).stat().st_size > 0, name
    names = [e.name for e in (*MAIN, *ERRATA)]
    assert set(SHORT_DIVERGED) | SHORT_REJECTED <= set(names)
    for name in names:
        summary = json.loads((short_dir / "runs" / name / "summary.json").read_text())
        if name in SHORT_REJECTED:
            assert (summary["status"], summary["sim_s"]) == ("rejected", 0.0), name
            assert summary["message"].startswith("rejected before running: initial state: "), name
        elif name in SHORT_DIVERGED:
            assert summary["status"] == "diverged", name
            assert summary["sim_s"] == pytest.approx(SHORT_DIVERGED[name]), name
        else:
            assert summary["status"] == "ok", name
            assert summary["sim_s"] == pytest.approx(DURATION), name
    report = (short_dir / "report.md").read_text()
    assert "## Errata" in report and "errata_signs" in report
    # The not-flyable case is reported, with the instant it goes wrong, not a crash: in 1.5 s QUAV 4
    # crosses its velocity constraint first, then leaves its position box (instants from its summary.json).
    both = json.loads((short_dir / "runs" / "strong_d1d2" / "summary.json").read_text())
    crossed = sorted((t, a["agent"], g) for a in both["agents"] for g, t in a["first_violation_s"].items()
                     if t is not None)
    t_first, agent, group = crossed[0]
    t_box, box_agent = min((t, i) for t, i, g in crossed if g == "p1")
    assert both["status"] == "ok"
    assert (group, agent, round(t_first, 3), box_agent, round(t_box, 3)) == ("p2", 3, 0.509, 3, 0.966)
    row = (f"| … with D₁ and D₂ both strong | status ok: first crosses the velocity constraint at t = {t_first:.3f} s "
           f"agent {agent} (QUAV {agent + 1}), leaves its position box at t = {t_box:.3f} s "
           f"agent {box_agent} (QUAV {box_agent + 1}) "
           "| qualitative ('good tracking performance') | **does not hold** |")
    assert row in report.splitlines(), report


@pytest.mark.slow
def test_a_short_run_judges_the_tracking_claims_whose_values_it_shows(short_dir, tmp_path):
    """Shorter than the 10 s settling window, the report measures over the run's second half and
    says from when; those values get a verdict, not "not measured" (issue 17, item 3)."""
    copy = tmp_path / "copy"
    shutil.copytree(short_dir, copy)
    claims = {c.key: c for c in write_outputs(copy, figures=False).claims}
    for key in ("tracking", "strong_d2"):
        assert "for t ≥ " in claims[key].measured and claims[key].holds is not None, claims[key]


@pytest.mark.slow
def test_report_numbers_are_computed_from_the_run_files(short_dir, tmp_path):
    # A claim recomputed here from the npz appears verbatim in the report.
    run = RunData(short_dir / "runs" / "nominal_aetm")
    t = run.t
    late = t >= min(10.0, 0.5 * t[-1])
    err = np.linalg.norm(run["pos"] - run["ref_pos"], axis=2)[late].max(axis=0)
    run.close()
    report = (short_dir / "report.md").read_text()
    assert f"agent 0 (QUAV 1) {1e3 * err[0]:.2f} mm" in report
    assert f"agent 3 (QUAV 4) {1e3 * err[3]:.2f} mm" in report

    # Perturbing a summary's transmission count changes Table 1 and the report accordingly.
    copy = tmp_path / "copy"
    shutil.copytree(short_dir, copy)
    path = copy / "runs" / "nominal_fixed" / "summary.json"
    summary = json.loads(path.read_text())
    old = summary["agents"][1]["triggers_att"]
    summary["agents"][1]["triggers_att"] = old + 12345
    path.write_text(json.dumps(summary))
    res = write_outputs(copy, figures=False)
    rows = list(csv.DictReader((copy / "table1.csv").read_text().splitlines()))
    row = next(r for r in rows if r["method"] == "Fixed threshold" and r["agent"] == "1" and r["quav"] == "2" and r["loop"] == "attitude")
    assert int(row["n"]) == old + 12345
    assert f"{old + 12345:,}" in (copy / "report.md").read_text()
    assert f"{old + 12345:,}" not in report
    claim = next(c for c in res.claims if c.key == "aetm_vs_fixed")
    assert f"fixed n = {old + 12345}" in claim.measured


@pytest.mark.parametrize("args, key", [(["--duration", "-1"], "duration: must be > 0 s, got -1.0"),
                                       (["--workers", "0"], "workers: must be an integer >= 1, got 0"),
                                       (["--duration", "1.0001"], "duration: 1.0001 s is not a multiple")])
def test_bad_arguments_are_one_line_and_write_nothing(tmp_path, args, key):
    out = tmp_path / "out"
    proc = cli("--out", str(out), "--quiet", *args)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("quavmj: error: ") and key in lines[0], proc.stderr
    assert not out.exists()


def test_existing_directory_needs_force(tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "x").write_text("x")
    with pytest.raises(ValueError, match="--force"):
        reproduce(tmp_path / "out", duration=0.01)


@pytest.mark.slow
def test_full_duration_table1_ordering_quav2(tmp_path):
    from quavmj.studies.paper.claims import table1_rows

    trig = [e for e in MAIN if e.name in ("nominal_aetm", "nominal_fixed", "nominal_time")]
    run_set(trig, tmp_path / "runs", workers=2, force=False)
    runs = {e.name: RunData(tmp_path / "runs" / e.name) for e in trig}
    rows = {(r["method"], r["agent"], r["loop"]): r["n"] for r in table1_rows(runs)}
    for loop in ("attitude", "position"):
        time_, fixed, aetm = (rows[(m, 1, loop)] for m in ("Time-driven", "Fixed threshold", "AETM"))
        assert time_ == 40_000
        assert time_ > fixed > aetm, (loop, time_, fixed, aetm)
