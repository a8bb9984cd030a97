"""Lean run directories: what is logged never changes what is measured.

The summary's metrics and every transmission come from the measure stage, at every physics step;
``output.log_every`` only thins the npz (quavmj/simulation/stages/measure.py).
"""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pytest

import quavmj
from quavmj.cli import main
from quavmj.outputs.units import number_paths, unit
from quavmj.simulation.metrics import GROUP_STATE, first_violation

TIMING = {"wall_s", "real_time_factor", "compile_s", "recording_finish_s"}


def _without_timing(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in TIMING}


@pytest.fixture(scope="module")
def strong_runs():
    """The strong D₁ case (constraints crossed at 0.509 s and 0.966 s), logged at 1 and at 10 steps."""
    over = {"duration": 1.5, "disturbance": [{"kind": "strong"}]}
    full = quavmj.run("paper", overrides={**over, "output.log_every": 1})
    lean = quavmj.run("paper", overrides={**over, "output.log_every": 10})
    return full, lean


def test_the_summary_does_not_depend_on_what_is_logged(strong_runs):
    full, lean = strong_runs
    assert lean.series["t"].shape[0] == 150 and full.series["t"].shape[0] == 1500
    assert not full.summary["constraints_held"]
    # every metric, first violations and inter-event times included, is the same to the bit
    assert _without_timing(lean.summary) == _without_timing(full.summary)
    q4 = lean.summary["agents"][3]["first_violation_s"]
    assert q4["p2"] == pytest.approx(0.509, abs=1e-9) and q4["p1"] == pytest.approx(0.966, abs=1e-9)
    # 0.509 s is not a logged instant at log_every = 10: the decimated arrays alone would say 0.510
    assert not np.isclose(lean.series["t"], 0.509).any()


def test_the_measure_stage_agrees_with_the_full_rate_arrays(strong_runs):
    """At log_every = 1 the arrays hold every step: margins, first crossings and tracking
    computed from them (the post-hoc way) equal the stage's, to rounding of the bound formula."""
    full, _ = strong_runs
    s = full.series
    for g in GROUP_STATE:
        worst, first = first_violation(s, g)
        got = [a["min_margin"][g] for a in full.summary["agents"]]
        np.testing.assert_allclose(got, worst, rtol=0, atol=1e-12)
        firsts = [a["first_violation_s"][g] for a in full.summary["agents"]]
        assert [None if np.isnan(x) else round(x, 9) for x in first] == [
            None if x is None else round(x, 9) for x in firsts], g
    err = np.linalg.norm(s["pos"] - s["ref_pos"], axis=2)
    late = s["t"] >= full.summary["settle_s_used"]
    for i, a in enumerate(full.summary["agents"]):
        assert a["max_track_err"] == err[late, i].max()
        assert a["rms_track_err"] == pytest.approx(np.sqrt(np.mean(err[late, i] ** 2)), rel=1e-14)


def test_every_transmission_is_kept_at_full_rate(strong_runs):
    full, lean = strong_runs
    for loop in ("p", "att"):
        ev = lean.events[f"transmit_{loop}"]
        assert ev.shape == (1500, 4) and ev.dtype == np.bool_
        np.testing.assert_array_equal(ev, full.events[f"transmit_{loop}"])
        np.testing.assert_array_equal(ev, full.series[f"trigger_{loop}"])  # every step logged: the same flags
        np.testing.assert_array_equal(ev.sum(axis=0), [a[f"triggers_{loop}"] for a in lean.summary["agents"]])
        # the logged rows see only the transmissions at logged steps
        assert lean.series[f"trigger_{loop}"].sum() < ev.sum()


def test_the_paper_run_directory_is_lean(tmp_path):
    """The npz grows linearly with the run: 4 s of the paper run, ×10, must fit the 25 MB budget
    of the 40 s run (checked on the real 40 s run by test_the_40s_paper_directory_is_lean)."""
    out = tmp_path / "run"
    assert main(["run", "paper", "--duration", "4", "--quiet", "--out", str(out)]) == 0
    size = sum(p.stat().st_size for p in out.iterdir())
    assert 10 * size <= 25e6, f"{size / 1e6:.1f} MB for 4 s"
    with np.load(out / "timeseries.npz") as z:
        assert z["t"].shape == (400,) and z["transmit_att"].shape == (4000, 4)


@pytest.mark.slow
def test_the_40s_paper_directory_is_lean(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "paper", "--quiet", "--out", str(out)]) == 0
    size = sum(p.stat().st_size for p in out.iterdir())
    assert size <= 25e6, f"{size / 1e6:.1f} MB"


def test_every_output_file_has_one_mode(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "paper", "--duration", "0.2", "--quiet", "--record", "--out", str(out)]) == 0
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in out.iterdir()}
    assert set(modes) == {"scenario.toml", "timeseries.npz", "summary.json", "recording.rrd"}
    umask = os.umask(0o022)
    os.umask(umask)
    assert set(modes.values()) == {0o666 & ~umask}, modes


def test_a_run_without_out_writes_to_a_printed_default(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "paper", "--duration", "0.05", "--quiet"]) == 0
    err = capsys.readouterr().err
    (made,) = (tmp_path / "runs").iterdir()
    assert made.name.startswith("paper-") and f"writing to runs/{made.name}/" in err
    assert (made / "summary.json").is_file()
    assert main(["run", "paper", "--duration", "0.05", "--quiet"]) == 0  # the same second: a new directory
    assert len(list((tmp_path / "runs").iterdir())) == 2


EVERY_STAGE = ["--set", "airframe.model='rotors'", "--set", "airframe.preset='cf2'", "--set", "controller.kind='se3'",
               "--set", "aerodynamics.downwash=true", "--set", "network.enabled=true",
               "--set", "network.command_link='radio'", "--set", "sensors.enabled=true"]


@pytest.mark.parametrize("scenario, sets, expected", [
    # the paper's loop with the network: the quick set's other network runs compile it anyway
    pytest.param("paper", ["--set", "network.enabled=true"], {"agents[].min_margin.att1", "network.spanning_tree.lost_s"},
                 id="network"),
    # every stage at once (rotors, aerodynamics, collisions, sensors, network): a loop of its own,
    # 60-100 s to compile on a cold cache here
    pytest.param("hover", EVERY_STAGE, {"agents[].min_margin.att1", "network.spanning_tree.lost_s",
                                        "collisions.min_distance_m"}, id="every-stage", marks=pytest.mark.slow),
])
@pytest.mark.compile_group("baselines-then-network-loop", 2)
def test_every_number_of_a_summary_has_a_unit(tmp_path, scenario, sets, expected):
    """Every number of a run's summary.json has a unit in its ``units`` table."""
    out = tmp_path / "run"
    code = main(["run", scenario, "--duration", "0.1", "--quiet", "--out", str(out), *sets])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    units = summary.pop("units")
    paths = number_paths(summary)
    assert expected <= paths
    missing = sorted(p for p in paths if p not in units)
    assert not missing, f"numbers without a unit: {missing}"
    assert units["agents[].min_margin.att1"] == "rad" and units["agents[].rms_track_err"] == "m"


def test_a_key_without_a_known_unit_is_found():
    assert unit("agents[].min_margin.att2") == "rad/s"
    assert unit("agents[].events.p.iet_min_s") == "s"
    assert unit("agents[].some_new_metric") is None
