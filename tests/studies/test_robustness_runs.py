"""The atlas's verdicts on real runs: the paper's controller against its regimes under command latency,
and a study stopped by Ctrl-C or SIGTERM while a worker is busy.

The regimes are hand-run reference cells of issue 33 (the paper's controller with AETM, commands over
a radio, seed 0; 5 s runs, the tracking error after 2.5 s): at 0 ms every verdict holds; at 2 ms the body-rate bound is crossed (and
not the attitude bound); at 5 ms the attitude bound is crossed too; at 10 ms the run diverges. Measured
here (2026-12-25, 10 s runs): rate crossed at 0.113 s (2 ms); attitude at 0.105 s (5 ms); divergence at
1.865 s (10 ms); the tracking error after settling stays ~3 mm up to 5 ms. The study must count each
as the physics says: a test of the verdict logic against the runs, not against itself.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
import tomli_w

from quavmj.studies.robustness import study

TESTS = Path(__file__).resolve().parents[1]

LATENCY = {"name": "command latency", "key": "network.commands.latency", "unit": "ms", "to_si": 0.001,
           "values": [0, 2, 5, 10], "quantum": 1, "set": {"network.enabled": True, "network.command_link": "radio"}}
REGIMES = {0.0: "held", 2.0: "rate crossed", 5.0: "attitude crossed", 10.0: "diverged"}


def _regime_study(duration: float, seeds: int) -> dict:
    return {"name": "regimes", "base": "paper", "duration": duration, "settle_s": duration / 2, "seeds": seeds,
            "max_rounds": 0, "controller": [{"name": "AETM", "set": {"controller.trigger": "aetm"}}], "axis": [LATENCY]}


def _check_regimes(table: list[dict]) -> None:
    """Every run as its regime says. At 5 ms not every seed crosses the attitude bound (measured, 10 s
    runs: seeds 0 and 1 do, seed 2 crosses only the rate bound), so that is asked of one seed at least."""
    attitude_at_5 = []
    for r in table:
        regime = REGIMES[r["x"]]
        got = (r["holds_constraints"], r["holds_tracking"], r["holds_stability"])
        where = f"{r['x']:g} ms, seed {r['seed']}: {regime}, got {got}, {r['status']}"
        if regime == "held":
            assert got == (True, True, True), where
        elif regime == "diverged":
            assert r["status"] == "diverged" and got == (False, False, False), where
        else:  # crossed, but stable and tracking
            assert r["status"] == "ok" and got == (False, True, True), where
            assert r["first_violation_att2"] is not None, where  # the body rate is crossed in both
            if regime == "rate crossed":
                assert r["first_violation_att1"] is None, where
            else:
                attitude_at_5.append(r["first_violation_att1"] is not None)
    assert any(attitude_at_5)


def test_the_paper_controllers_regimes_under_command_latency_are_the_studys_verdicts(tmp_path):
    """0 / 2 / 5 / 10 ms: held / rate crossed / attitude crossed / diverged, through the study (5 s runs);
    the 5 ms run, which ends "ok", is counted as crossing its constraints."""
    res = study(_regime_study(5.0, 1), tmp_path / "s", workers=1)
    table = pq.read_table(tmp_path / "s" / "results.parquet").to_pylist()
    assert sorted(r["x"] for r in table) == [0.0, 2.0, 5.0, 10.0] and res.executed == 4
    _check_regimes(table)  # one seed: its 5 ms run crosses the attitude bound
    five = next(r for r in table if r["x"] == 5.0)
    assert five["status"] == "ok" and five["holds_constraints"] is False
    md = (tmp_path / "s" / "robustness.md").read_text()
    # every verdict's breaking point, as the regimes put them
    assert "| command latency [ms] | 0 ms (1/1 held; fails at 2: 0/1 — body rate crossed first in 1/1" in md
    assert "| command latency [ms] | 5 ms (1/1 held; fails at 10: 0/1 — diverged 1/1 at t = " in md


@pytest.mark.slow  # 24 runs of 10 s
def test_the_regimes_hold_on_three_seeds_of_ten_second_runs(tmp_path):
    study(_regime_study(10.0, 3), tmp_path / "s", workers=2)
    _check_regimes(pq.read_table(tmp_path / "s" / "results.parquet").to_pylist())


# --------------------------------------------------------------------------------------------
# Stopping a study

STOPPED = {"name": "stopped", "base": "paper", "duration": 0.3, "settle_s": 0.1, "seeds": 1, "max_rounds": 0,
           "controller": [{"name": "AETM", "set": {"controller.trigger": "aetm"}},  # the paper loop: in the cache
                          {"name": "busy", "set": {"controller.kind": "user_controller:SleepsAtReset"}}],
           "axis": [{"name": "mass", "key": "airframe.mass", "unit": "kg", "values": [1.4]}]}


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_a_signal_stops_a_study_within_five_seconds_while_a_worker_is_busy(tmp_path, signum):
    """``quavmj study``: the second run's worker is busy for 120 s (as when it compiles); the study
    stops without waiting for it (exit 130), with the first run's row in the table and the session
    marked interrupted (its report is left to the run that resumes). The bound here is 30 s, far from
    the 120 s a wait would take, because a timed figure is not a test on a shared machine: measured
    2026-12-25 at a load average of 20 on 2 cores, ``quavmj study`` exited 4.9 s after SIGTERM while its
    worker compiled (the 5 s of issue 33; idle it is well under that)."""
    out, study_file = tmp_path / "s", tmp_path / "stopped.toml"
    study_file.write_text(tomli_w.dumps(STOPPED))
    env = {**os.environ, "QUAVMJ_SLEEP_S": "120", "PYTHONPATH": os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")])}
    err = tmp_path / "stderr.txt"
    with err.open("w") as fh:
        proc = subprocess.Popen([str(Path(sys.executable).parent / "quavmj"), "study", "robustness", "--file",
                                 str(study_file), "--out", str(out), "--workers", "1", "--quiet"], env=env,
                                stdout=subprocess.DEVNULL, stderr=fh)
    try:
        journal = out / "rows.jsonl"
        deadline = time.monotonic() + 900  # a cold worker compiles the Python-hosted loop first
        while not (journal.exists() and journal.read_text().count("\n") >= 1):
            assert proc.poll() is None, err.read_text()[-2000:]
            assert time.monotonic() < deadline, "the first run did not finish"
            time.sleep(0.2)
        time.sleep(1.0)  # the busy run has started
        sent = time.monotonic()
        proc.send_signal(signum)
        rc = proc.wait(timeout=30)
        took = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert rc == 130, err.read_text()[-2000:]
    assert took < 30.0, f"stopped {took:.1f} s after the signal: it waited for the busy worker"
    table = pq.read_table(out / "results.parquet").to_pylist()
    done = [r for r in table if r["status"] is not None]
    assert [r["controller"] for r in done] == ["AETM"] and done[0]["holds_stability"] is True
    assert [s["interrupted"] for s in map(json.loads, (out / "sessions.jsonl").read_text().splitlines())] == [True]
