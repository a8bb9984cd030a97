"""Runs shorter than ``output.settle_s`` (issue 17, item 3): no tracking metric goes missing.

The default ``settle_s`` is 10 s; a 2 s run used to write ``null`` for ``rms_track_err`` and
``max_track_err`` without a word. Now the window is the run's second half, the value used is in
``summary.json`` (``settle_s_used``) and the CLI says so on stderr.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from quavmj.cli import main
from quavmj.studies.sweep.metrics import flatten_summary


def test_a_2_s_run_has_every_tracking_metric_and_says_which_window(tmp_path, capfd):
    out = tmp_path / "run"
    assert main(["run", "paper", "--duration", "2", "--set", "output.log_every=1", "--out", str(out), "--quiet"]) == 0
    err = capfd.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    with np.load(out / "timeseries.npz") as npz:
        t, e = npz["t"], np.linalg.norm(npz["pos"] - npz["ref_pos"], axis=2)
    assert summary["settle_s"] == 10.0
    assert summary["settle_s_used"] == pytest.approx(0.5 * t[-1])
    late = t >= summary["settle_s_used"]
    for a in summary["agents"]:
        i = a["agent"]
        assert isinstance(a["rms_track_err"], float) and isinstance(a["max_track_err"], float), a
        assert a["max_track_err"] == pytest.approx(e[late, i].max(), rel=1e-12)
        assert a["rms_track_err"] == pytest.approx(np.sqrt(np.mean(e[late, i] ** 2)), rel=1e-12)
    assert err.count("quavmj: warning: output.settle_s = 10 s is not shorter than the run (2 s)") == 1, err
    assert "settle_s_used" in err
    row = flatten_summary(summary, 4)  # what a sweep table gets
    assert all(row[f"{m}.agent{i}"] is not None for m in ("rms_track_err", "max_track_err") for i in range(4))
    assert row["max_track_err.max"] == pytest.approx(max(a["max_track_err"] for a in summary["agents"]))


def test_a_run_longer_than_settle_s_keeps_it_and_warns_nothing(tmp_path, capfd):
    out = tmp_path / "run"
    assert main(["run", "paper", "--duration", "1", "--set", "output.settle_s=0.5", "--out", str(out), "--quiet"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["settle_s_used"] == summary["settle_s"] == 0.5
    assert "warning" not in capfd.readouterr().err
