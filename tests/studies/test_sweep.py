"""Sweeps: plan, local and Ray backends, resume, failing runs, bad sweep files, the CLI."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import quavmj
from quavmj.config.scenario import PAPER_OFFSETS
from quavmj.config.schema import ConfigError
from quavmj.physics.disturbances import PAPER_A1
from quavmj.studies.sweep.runner import sweep
from quavmj.studies.sweep.spec import flatten_summary, load_sweep, parse_sweep, plan_runs

REPO = Path(__file__).resolve().parents[2]

# 2 x 2 grid of 0.2 s paper runs: four distinct scenarios.
TINY = {
    "name": "tiny",
    "base": "paper",
    "duration": 0.2,
    "grid": [
        {"path": "controller.filters.eta_p", "values": [0.02, 0.05]},
        {"path": "controller.trigger", "values": ["aetm", "fixed"]},
    ],
}
# Columns that legitimately differ between two executions of the same run.
TIMING = {"wall_s"}


def _same_rows(a: list[dict], b: list[dict]) -> None:
    by_key = {r["key"]: r for r in b}
    assert sorted(by_key) == sorted(r["key"] for r in a)
    for r in a:
        assert {k: v for k, v in r.items() if k not in TIMING} == {k: v for k, v in by_key[r["key"]].items() if k not in TIMING}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny")
    return sweep(TINY, out, workers=2)


def test_local_sweep_writes_one_row_per_run(tiny):
    assert (tiny.planned, tiny.executed, tiny.skipped) == (4, 4, 0)
    assert tiny.counts == {"ok": 4}
    table = pq.read_table(tiny.out_dir / "results.parquet").to_pylist()
    assert len(table) == 4 and len({r["key"] for r in table}) == 4
    assert {(r["controller.filters.eta_p"], r["controller.trigger"]) for r in table} == {
        (0.02, "aetm"), (0.02, "fixed"), (0.05, "aetm"), (0.05, "fixed")}
    for r in table:
        assert r["status"] == "ok" and r["message"] == ""
        assert r["rate_att.agent1"] == pytest.approx(r["triggers_att.agent1"] / 200)
    for name in ("sweep.toml", "rows.jsonl", "aggregate.csv", "aggregate.md"):
        assert (tiny.out_dir / name).stat().st_size > 0
    # one plot per swept parameter, and the trade-off: its tracking metric is measured on 0.2 s runs too
    assert sorted(p.name for p in tiny.out_dir.glob("plot_*.png")) == [
        "plot_controller.filters.eta_p.png", "plot_controller.trigger.png", "plot_rate_att.agent1_vs_max_track_err.max.png"]
    assert all(r["max_track_err.max"] is not None for r in table)
    assert not (tiny.out_dir / "runs").exists()
    # DIR/sweep.toml is the resolved sweep: it plans exactly these runs again.
    assert sorted(r.key for r in plan_runs(load_sweep(tiny.out_dir / "sweep.toml"))) == sorted(r["key"] for r in table)


def test_sweep_row_equals_a_direct_run(tiny):
    """The pool worker reproduces ``quavmj.run`` on the same scenario exactly."""
    row = next(r for r in tiny.rows if r["controller.trigger"] == "fixed" and r["controller.filters.eta_p"] == 0.05)
    result = quavmj.run("paper", overrides={"duration": 0.2, "controller.filters.eta_p": 0.05, "controller.trigger": "fixed"})
    direct = flatten_summary(result.summary, 4)
    for k, v in direct.items():
        if k not in TIMING:
            assert row[k] == v, k


def test_aggregate_groups_by_each_grid_axis(tiny):
    lines = (tiny.out_dir / "aggregate.csv").read_text().splitlines()
    header = lines[0].split(",")
    rows = [dict(zip(header, l.split(","))) for l in lines[1:]]
    trig = [r for r in rows if r["group"] == '"controller.trigger"' or r["group"] == "controller.trigger"]
    aetm = next(r for r in trig if r["value"] == "aetm" and r["metric"] == "triggers_att.agent1")
    want = np.mean([r["triggers_att.agent1"] for r in tiny.rows if r["controller.trigger"] == "aetm"])
    assert float(aetm["mean"]) == pytest.approx(want, rel=1e-5)
    assert aetm["n"] == "2"


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_resume_skips_finished_runs_and_redoes_a_torn_row(tiny, tmp_path):
    out = tmp_path / "resume"
    shutil.copytree(tiny.out_dir, out)
    lines = (out / "rows.jsonl").read_text().splitlines()
    # The last row torn in half (a kill mid-write) and one row never written.
    (out / "rows.jsonl").write_text("\n".join(lines[:2]) + "\n" + lines[2][: len(lines[2]) // 2])
    res = sweep(TINY, out, workers=1)
    assert (res.executed, res.skipped) == (2, 2)
    _same_rows(res.rows, tiny.rows)
    again = sweep(TINY, out, workers=1)
    assert (again.executed, again.skipped) == (0, 4)
    assert pq.read_table(out / "results.parquet").num_rows == 4


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_limit_runs_a_prefix_of_the_plan(tmp_path):
    spec = load_sweep(REPO / "experiments" / "montecarlo.toml")
    small, full = plan_runs(spec, 6), plan_runs(spec)
    assert len(full) == 300
    assert [r.key for r in small] == [r.key for r in full[:6]]
    assert [r.params["controller.trigger"] for r in small] == ["aetm", "fixed", "time"] * 2
    # Draws: +-30 % on the paper amplitudes, phases in [0, 2 pi), per agent and axis.
    a1 = np.array([[[r.params[f"disturbance.0.a1[{i},{j}]"] for j in range(3)] for i in range(4)] for r in full])
    ratio = a1 / np.array(PAPER_A1)
    assert ratio.min() >= 0.7 and ratio.max() <= 1.3 and ratio.std() > 0.1
    ph = np.array([r.params["disturbance.0.ph2[3,2]"] for r in full])
    assert ph.min() >= 0 and ph.max() < 2 * np.pi
    # The three triggers of one realisation see the same disturbance.
    assert small[0].scenario["disturbance"] == small[2].scenario["disturbance"] != small[3].scenario["disturbance"]


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_failing_runs_are_recorded_and_the_others_complete(tmp_path):
    bad_start = [[6.0, -1.0, 0.0], [-1.0, 1.0, 0.0], [2.0, -2.0, 0.0], [-2.0, 2.0, 0.0]]  # agent 0 outside its box
    spec = {
        "duration": 1.0,
        "grid": [{"name": "case", "path": ["controller.literal_signs", "agents.init_pos"],
                  "values": [[False, PAPER_OFFSETS], [True, PAPER_OFFSETS],
                             [False, bad_start]]}],
    }
    res = sweep(spec, tmp_path / "fail", workers=2)
    by_literal = {(r["controller.literal_signs"], r["agents.init_pos"] == str(bad_start)): r for r in res.rows}
    assert by_literal[(False, False)]["status"] == "ok"
    diverged = by_literal[(True, False)]
    assert diverged["status"] == "diverged" and diverged["message"].startswith("diverged at t = ")
    failed = by_literal[(False, True)]
    assert failed["status"] == "failed" and "initial state" in failed["message"]
    assert failed["max_track_err.max"] is None
    assert res.counts == {"ok": 1, "diverged": 1, "failed": 1}
    assert pq.read_table(tmp_path / "fail" / "results.parquet").num_rows == 3


@pytest.mark.parametrize(
    "patch, key",
    [
        ({"grid": [{"path": "controller.filters.eta_q", "values": [0.1]}]}, "grid[0].values[0]: controller.filters.eta_q"),
        ({"grid": [{"path": "controller.filters.eta_p", "values": []}]}, "grid[0].values: empty"),
        ({"grid": [{"path": "controller.filters.eta_p", "values": 0.1}]}, "grid[0].values: expected an array"),
        ({"grid": [{"path": "controller.filters.eta_p", "values": [0.1, "fast"]}]}, "grid[0].values[1]: controller.filters.eta_p"),
        ({"random": [{"path": "controller.position.rhoo", "low": 0, "high": 1}]}, "random[0].path: controller.position.rhoo"),
        ({"random": [{"path": "seed", "dist": "cauchy", "low": 0, "high": 1}]}, "random[0].dist"),
        ({"random": [{"path": "controller.position.rho", "dist": "normal", "low": 0, "high": 1}]}, "random[0].low"),
        ({"count": "3"}, "count: expected an integer"),
        ({"seeds": [0, 1.5]}, "seeds[1]: expected an integer"),
        ({"metrics": ["max_track_err.agent9"]}, "metrics[0]: unknown metric"),
        ({"gird": []}, "gird: unknown key"),
        ({"base": "no_such.toml"}, "base: no such scenario file"),
        ({"base_overrides": {"controller.filters.eta_x": 1.0}}, "base_overrides: controller.filters.eta_x"),
    ],
)
def test_bad_sweep_files_name_the_key(patch, key):
    with pytest.raises(ConfigError) as err:
        parse_sweep({**TINY, **patch}, REPO)
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith(key), text


def test_relative_base_is_read_next_to_the_sweep_file(tmp_path):
    (tmp_path / "mine.toml").write_text('name = "mine"\nduration = 3.0\n')
    (tmp_path / "s.toml").write_text('base = "mine.toml"\n[[grid]]\npath = "seed"\nvalues = [1, 2]\n')
    runs = plan_runs(load_sweep(tmp_path / "s.toml"))
    assert [(r.scenario["name"], r.scenario["duration"], r.seed) for r in runs] == [("mine", 3.0, 1), ("mine", 3.0, 2)]


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "quavmj.cli", "sweep", *args], capture_output=True, text=True, timeout=600)


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_cli_runs_and_resumes_a_sweep(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('duration = 0.1\nseeds = [3, 4]\nmetrics = ["triggers_p.agent0", "min_margin.att1.min"]\n'
                    '[[grid]]\npath = "controller.attitude.rho"\nvalues = [0.1, 0.5]\n')
    out = tmp_path / "out"
    proc = _cli(str(path), "--out", str(out), "--workers", "2", "--keep-runs", "--limit", "3")
    assert proc.returncode == 0, proc.stderr
    assert "3 runs (3 run now, 0 already done)" in proc.stdout
    table = pq.read_table(out / "results.parquet")
    assert table.num_rows == 3
    assert table.column_names == ["key", "controller.attitude.rho", "seed", "sample", "status", "message",
                                  "triggers_p.agent0", "min_margin.att1.min"]
    keys = table.column("key").to_pylist()
    assert sorted(p.name for p in (out / "runs").iterdir()) == sorted(keys)
    assert json.loads((out / "runs" / keys[0] / "summary.json").read_text())["sim_s"] == pytest.approx(0.1)
    proc = _cli(str(path), "--out", str(out), "--quiet")
    assert proc.returncode == 0 and proc.stdout == ""
    assert pq.read_table(out / "results.parquet").num_rows == 4


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_cli_bad_sweep_file_is_one_line_exit_2(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[[grid]]\npath = "controller.filters.eta_p"\nvalues = []\n')
    proc = _cli(str(path), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2
    assert proc.stderr.strip() == "quavmj: error: grid[0].values: empty"
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_ray_backend_gives_the_same_rows(tiny, tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is an optional extra, not in [test]: pip install -e '.[ray]'")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        res = sweep(TINY, tmp_path / "ray", backend="ray")
    finally:
        ray.shutdown()
    assert res.executed == 4
    _same_rows(res.rows, tiny.rows)


@pytest.mark.parametrize("study, cols", [("montecarlo", ["controller.trigger", "disturbance.0.ph1[0,0]"]),
                                          ("sensitivity", ["controller.trigger", "controller.trigger_att.chi"])])
@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_shipped_studies_run_on_a_small_size(study, cols, tmp_path):
    res = sweep(REPO / "experiments" / f"{study}.toml", tmp_path / study, workers=2, limit=3, duration=0.2)
    assert res.counts == {"ok": 3}
    table = pq.read_table(tmp_path / study / "results.parquet")
    assert table.num_rows == 3 and set(cols) <= set(table.column_names)
    assert all(0 < r <= 1 for r in table.column("rate_att.agent1").to_pylist())
    assert (tmp_path / study / "plot_trigger.png").exists()
