"""``quavmj bench --cold`` (issue 37): each case in a fresh process on a fresh cache, with its fields.

A quick test of the plumbing: tiny cases (a pure-Python controller, numba's JIT disabled, so they
run in seconds and nothing compiles: the compile figures are zero); the compile seconds themselves
are a benchmark's, never a test's."""

from __future__ import annotations

import json

import pytest

from quavmj.bench import cold


def test_cold_runs_each_case_in_a_fresh_process_and_reports_its_fields(tmp_path):
    lines: list[str] = []
    python_ctl = {"controller.kind": "quavmj.experiments.example_controller:PDFormation"}
    report = cold.run_cold((("paper", python_ctl), ("sensors", {**python_ctl, "sensors.enabled": True})),
                           log=lines.append, env={"NUMBA_DISABLE_JIT": "1"})
    rows = report["cases"]
    assert [r["case"] for r in rows] == ["paper", "sensors"]
    for row in rows:
        assert row["status"] == "ok"
        assert {"compile_s", "process_s", "process_cpu_s", "signatures", "numba_s", "numba_cpu_s", "top", "top_cpu",
                "load_before"} <= set(row)
        assert row["signatures"] == 0 and row["top"] == [] and row["numba_cpu_s"] == 0  # JIT off: nothing compiled
        assert row["process_s"] > 0
    assert len(lines) == 3 and lines[1].split()[0] == "paper" and lines[2].split()[0] == "sensors"


def test_cold_cli_rejects_an_unknown_case(capsys):
    from quavmj.cli import main

    assert main(["bench", "--cold", "--cases", "paper", "nosuch"]) != 0
    assert "--cases" in capsys.readouterr().err


def test_a_failing_case_names_itself(tmp_path):
    with pytest.raises(RuntimeError, match="failed"):
        cold.run_case({"agents.n": 0}, tmp_path / "c", env={"NUMBA_DISABLE_JIT": "1"})
    json.dumps(cold.REALISM_CASES)  # the cases are plain data (they go into --json)
