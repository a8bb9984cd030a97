"""The robustness atlas: the study file, its cells, breaking points and bisection, resume, the report."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from quavmj.config.schema import ConfigError
from quavmj.outputs.rundir.files import OutputDirError
from quavmj.studies.robustness import bisection_cells, grid_cells, study
from quavmj.studies.robustness import breaking_point as bp
from quavmj.studies.robustness.cells import Cell, cell_overrides, cell_scenario, grid_offsets
from quavmj.studies.robustness.spec import load_study, parse_study

REPO = Path(__file__).resolve().parents[2]

LATENCY = {"name": "command latency", "key": "network.commands.latency", "unit": "ms", "to_si": 0.001,
           "values": [1, 100], "spacing": "log", "quantum": 1,
           "set": {"network.enabled": True, "network.command_link": "radio"}}
# The CI form: one controller, one axis of two values, one seed, 1 s runs, no bisection -> two cells.
STUDY = {"name": "two-cells", "base": "paper", "duration": 1.0, "settle_s": 0.5, "seeds": 1, "max_rounds": 0,
         "controller": [{"name": "time", "set": {"controller.trigger": "time"}}], "axis": [LATENCY]}
# The two cells this file runs vary the neighbours' latency instead: their runs fly the loop of the
# quick set's other network runs (tests/network/test_network.py), then in the cache, where the command
# link's would be a loop of its own to compile in the study's worker (~30 s cold; .ci/run's study
# from the wheel flies that one).
NEIGHBOUR_LATENCY = {**LATENCY, "name": "neighbour latency", "key": "network.neighbours.latency",
                     "set": {"network.enabled": True}}
TWO_CELLS = {**STUDY, "axis": [NEIGHBOUR_LATENCY]}


def _study(**changes) -> dict:
    return {**STUDY, **changes}


# --------------------------------------------------------------------------------------------
# Breaking points and bisection (pure)


def _lv(*triples) -> list[bp.Level]:
    return [bp.Level(v, n, h) for v, n, h in triples]


def test_bracket_is_the_first_failure_going_up_and_the_last_hold_below_it():
    br = bp.bracket(_lv((1, 10, 10), (2, 10, 9), (5, 10, 8), (10, 10, 0)), 0.9)
    assert (br.lo.value, br.hi.value, br.where, br.non_monotone) == (2, 5, "within", False)


def test_bracket_flags_a_value_that_holds_again_above_the_first_failure():
    br = bp.bracket(_lv((1, 10, 10), (2, 10, 3), (5, 10, 10)), 0.9)
    assert (br.lo.value, br.hi.value, br.non_monotone) == (1, 2, True)


def test_bracket_beyond_and_below_the_range():
    assert bp.bracket(_lv((1, 3, 3), (2, 3, 3)), 0.9).where == "beyond"
    below = bp.bracket(_lv((1, 3, 2), (2, 3, 3)), 0.9)
    assert below.where == "below" and below.lo is None and below.hi.value == 1


def test_levels_count_only_runs_with_a_verdict():
    rows = [{"x": 1.0, "holds_stability": v} for v in (True, True, False, False, None, None)]
    assert bp.levels(rows, "holds_stability") == [bp.Level(1.0, 4, 2)]
    assert bp.levels(rows, "holds_constraints") == []  # no such verdict in the rows: no valid run


def test_bisection_takes_the_geometric_mean_on_a_log_axis_and_the_mean_on_a_linear_one():
    assert bp.next_value(1.0, 100.0, spacing="log", precision=0.1, quantum=0) == pytest.approx(10.0)
    assert bp.next_value(0.0, 0.5, spacing="log", precision=0.1, quantum=0) == pytest.approx(0.25)  # lo = 0: the mean
    assert bp.next_value(2.0, 4.0, spacing="linear", precision=0.1, quantum=0) == pytest.approx(3.0)


def test_bisection_stops_within_the_precision_or_one_quantum():
    assert bp.next_value(10.0, 10.9, spacing="log", precision=0.1, quantum=0) is None
    assert bp.next_value(10.0, 11.2, spacing="log", precision=0.1, quantum=0) is not None
    assert bp.next_value(1.0, 2.0, spacing="log", precision=0.1, quantum=1) is None  # whole steps: 1 ms and 2 ms
    assert bp.next_value(7.0, 9.0, spacing="log", precision=0.1, quantum=1) == 8.0


def test_bisection_converges_to_a_known_threshold_within_ten_percent():
    """A controller that holds below 13.7 ms: the bracket ends within 10 % (or 1 ms) of it."""
    lo, hi, rounds = 1.0, 100.0, 0
    while (v := bp.next_value(lo, hi, spacing="log", precision=0.1, quantum=1)) is not None:
        lo, hi = (v, hi) if v < 13.7 else (lo, v)
        rounds += 1
    assert lo < 13.7 <= hi and (hi - lo <= 0.1 * lo or hi - lo <= 1) and rounds <= 8


def test_clopper_pearson_bounds_match_the_closed_forms():
    # all n held: the lower bound solves p^n = alpha; none held: the upper bound solves (1 - p)^n = alpha
    assert bp.lower_bound(10, 10) == pytest.approx(0.05 ** (1 / 10))
    assert bp.upper_bound(0, 10) == pytest.approx(1 - 0.05 ** (1 / 10))
    assert bp.lower_bound(0, 10) == 0.0 and bp.upper_bound(10, 10) == 1.0


# --------------------------------------------------------------------------------------------
# Cells


def test_a_seed_is_the_same_world_for_every_controller():
    spec = parse_study(_study(controller=[{"name": "time", "set": {"controller.trigger": "time"}},
                                          {"name": "PID", "set": {"controller.kind": "pid"}}], seeds=2))
    a = cell_overrides(spec, Cell("command latency", "time", (("command latency", 5.0),), 1))
    b = cell_overrides(spec, Cell("command latency", "PID", (("command latency", 5.0),), 1))
    c = cell_overrides(spec, Cell("command latency", "time", (("command latency", 5.0),), 0))
    assert a["disturbance"] == b["disturbance"] and a["seed"] == b["seed"] == 1
    assert a["disturbance"][0]["ph1"] != c["disturbance"][0]["ph1"]
    assert a["network.commands.latency"] == pytest.approx(0.005)


def test_disturbance_scale_multiplies_the_papers_amplitudes():
    from quavmj.physics.disturbances import PAPER_A2

    spec = parse_study(_study(axis=[{"name": "scale", "knob": "disturbance_scale", "values": [1, 3]}]))
    d = cell_overrides(spec, Cell("scale", "time", (("scale", 3.0),), 0))["disturbance"]
    assert np.allclose(d[0]["a2"], 3 * np.array(PAPER_A2)) and len(d) == 1


def test_burst_loss_has_the_asked_long_run_loss_and_burst_length():
    spec = parse_study(_study(axis=[{"name": "bursts", "knob": "burst_loss", "values": [0, 0.2],
                                     "set": {"network.enabled": True, "network.command_link": "radio"}}],
                              burst={"packets": 8}))
    o = cell_overrides(spec, Cell("bursts", "time", (("bursts", 0.2),), 0))
    for ch in ("commands", "neighbours"):
        p_gb, p_bg = o[f"network.{ch}.loss.p_gb"], o[f"network.{ch}.loss.p_bg"]
        assert p_gb / (p_gb + p_bg) == pytest.approx(0.2) and 1 / p_bg == pytest.approx(8)
    cell_scenario(spec, Cell("bursts", "time", (("bursts", 0.2),), 0))  # the scenario accepts it


def test_formation_size_builds_a_centred_grid_with_the_tree_graph():
    spec = parse_study(_study(axis=[{"name": "N", "knob": "formation_size", "values": [4, 9]}]))
    sc = cell_scenario(spec, Cell("N", "time", (("N", 9),), 0))
    assert sc.n == 9 and sc.graph.kind == "tree"
    off = np.array(grid_offsets(9, 2.0))
    assert np.allclose(off.mean(axis=0), 0) and np.isclose(np.min(np.linalg.norm(off[1:] - off[0], axis=1)), 2.0)


def test_quick_form_has_three_seeds_four_values_per_axis_and_ten_second_runs():
    spec = load_study(REPO / "experiments" / "robustness.toml").quick()
    assert spec.seeds == 3 and spec.duration == 10.0
    for a in spec.axes:
        full = load_study(REPO / "experiments" / "robustness.toml").axis(a.name).values
        assert len(a.values) == min(4, len(full)) and a.values[0] == full[0] and a.values[-1] == full[-1]


def test_shipped_study_covers_every_axis_and_controller_of_the_issue():
    spec = load_study(REPO / "experiments" / "robustness.toml")
    assert [c.name for c in spec.controllers] == ["AETM", "fixed", "time", "realizable", "SE(3)", "PID"]
    assert spec.seeds >= 10 and len(spec.crosses) == 2
    cells = grid_cells(spec)
    per_axis = sum(len(a.values) * sum(a.runs(c.name) for c in spec.controllers) for a in spec.axes)
    crossed = sum(len(c.values[0]) * len(c.values[1]) for c in spec.crosses) * len(spec.controllers)
    assert len(cells) == (per_axis + crossed) * spec.seeds
    names = {a.name: a for a in spec.axes}
    assert names["command lag"].keys == ("airframe.command_lag",) and not names["command lag"].controllers
    for loss in ("packet loss (Bernoulli, stream)", "packet loss (bursts, stream)"):  # both loss axes, both modes
        assert names[loss].set["network.commands.mode"] == "stream" and names[loss].controllers == ("AETM", "fixed")
    assert spec.tracking_tol == 0.1
    assert [c.name for c in spec.controllers if c.designed_for_bounds] == ["AETM", "fixed", "time"]


def test_bisection_rounds_add_every_seed_at_the_middle_of_each_open_bracket():
    spec = parse_study(_study(seeds=2))
    rows = [{"part": "command latency", "controller": "time", "x": x, "holds_constraints": s, "holds_tracking": s,
             "holds_stability": s} for x, s in ((1.0, True), (1.0, True), (100.0, False), (100.0, True))]
    cells = bisection_cells(spec, rows, 1)
    assert [(c.values, c.seed, c.round) for c in cells] == [((("command latency", 10.0),), j, 1) for j in (0, 1)]


# --------------------------------------------------------------------------------------------
# Bad study files


@pytest.mark.parametrize("patch, where", [
    ({"axis": [{**LATENCY, "key": "network.commands.latencyy"}]}, "axis[0].key"),
    ({"axis": [{**LATENCY, "values": []}]}, "axis[0].values"),
    ({"axis": [{**LATENCY, "values": [5, 1]}]}, "axis[0].values[1]"),
    ({"axis": [{"name": "x", "knob": "gravity_well", "values": [1]}]}, "axis[0].knob"),
    ({"axis": [{**LATENCY, "knob": "wind_speed"}]}, "axis[0]"),
    ({"axis": [{**LATENCY, "spacing": "log", "values": [0, 1]}]}, "axis[0].values[0]"),
    ({"controller": [{"name": "x", "set": {"controller.kindd": "pid"}}]}, "controller[0].set"),
    ({"cross": [{"axes": ["command latency", "wind"]}]}, "cross[0].axes"),
    ({"seeds": 0}, "seeds"),
    ({"hold_fraction": 1.5}, "hold_fraction"),
    ({"settle_s": 2.0}, "settle_s"),
    ({"burst": {"packets": 0.5}}, "burst.packets"),
    ({"extra": 1}, "extra"),
])
def test_bad_study_files_name_the_key(patch, where):
    with pytest.raises(ConfigError) as err:
        parse_study(_study(**patch))
    assert str(err.value).startswith(where + ":"), str(err.value)


def test_a_value_the_scenario_rejects_is_a_listed_cell_and_nothing_else_stops(tmp_path):
    spec = _study(axis=[{"name": "mass", "key": "airframe.mass", "unit": "kg", "values": [-2.0, -1.0]}])
    res = study(spec, tmp_path / "s")
    assert [r["status"] for r in res.rows] == ["rejected", "rejected"] and res.executed == 0
    md = (tmp_path / "s" / "robustness.md").read_text()
    assert "## Rejected cells" in md and md.count("airframe.mass: must be > 0 kg") == 2


def test_a_different_study_is_not_mixed_into_a_study_directory(tmp_path):
    spec = _study(axis=[{"name": "mass", "key": "airframe.mass", "unit": "kg", "values": [-2.0]}])
    study(spec, tmp_path / "s")
    with pytest.raises(OutputDirError, match="holds a different study"):
        study({**spec, "seeds": 2}, tmp_path / "s")


def test_cli_bad_study_file_is_one_line_exit_2(tmp_path, capsys):
    """In process (the console script's own line is tests/cli/test_bad_input.py's)."""
    from quavmj.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text('[[controller]]\nname = "a"\n[[axis]]\nname = "x"\nkey = "airframe.masss"\nvalues = [1]\n')
    code = main(["study", "robustness", "--file", str(bad), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.strip().startswith("quavmj: error: axis[0].key: 'airframe.masss' is not a scenario key")
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


# --------------------------------------------------------------------------------------------
# The two-cell study, interrupted after its first run and resumed


@pytest.fixture(scope="module")
def two_cells(tmp_path_factory):
    out = tmp_path_factory.mktemp("two") / "study"

    def stop(done, todo, round_):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        study(TWO_CELLS, out, workers=1, progress=stop)
    journal_after_stop = (out / "rows.jsonl").read_text().splitlines()
    res = study(TWO_CELLS, out, workers=1)
    return out, journal_after_stop, res


@pytest.mark.compile_group("baselines-then-network-loop", 7)
def test_an_interrupted_study_keeps_its_runs_and_resumes_without_duplicates(two_cells):
    out, after_stop, res = two_cells
    assert len(after_stop) == 1
    lines = (out / "rows.jsonl").read_text().splitlines()
    keys = [json.loads(x)["key"] for x in lines]
    assert res.executed == 1 and len(keys) == 2 == len(set(keys))
    assert lines[0] == after_stop[0]
    assert [s["interrupted"] for s in map(json.loads, (out / "sessions.jsonl").read_text().splitlines())] == [True, False]


@pytest.mark.compile_group("baselines-then-network-loop", 8)
def test_results_have_one_row_per_cell_with_its_run(two_cells):
    out, _, res = two_cells
    table = pq.read_table(out / "results.parquet").to_pylist()
    assert sorted(r["x"] for r in table) == [1.0, 100.0]
    for r in table:
        assert r["status"] in ("ok", "violated", "diverged") and r["controller"] == "time" and r["round"] == 0
        assert r["tx"] == r["calls"] > 0 and r["rate"] == 1.0  # time-driven: one transmission per call


@pytest.mark.compile_group("baselines-then-network-loop", 9)
def test_report_breaking_point_agrees_with_its_rows(two_cells):
    """The constraints breaking-point cell of robustness.md, re-derived here by hand from the raw
    metrics of results.parquet (no crossing of any group, no divergence), and the stored verdicts too."""
    out, _, res = two_cells
    table = pq.read_table(out / "results.parquet").to_pylist()
    groups = ("p1", "p2", "att1", "att2")
    held = {r["x"]: r["status"] != "diverged" and all(r[f"first_violation_{g}"] is None for g in groups) for r in table}
    assert {r["x"]: r["holds_constraints"] for r in table} == held
    if held[1.0] and held[100.0]:
        expected = "beyond the range (≥ 100 ms; 1/1 held there)"
    elif not held[1.0]:
        expected = "below the range (< 1 ms; 0/1 held there"
    else:
        expected = "1 ms (1/1 held; fails at 100: 0/1"
    md = (out / "robustness.md").read_text()
    section = md[md.index("### Holds its constraints"):]
    row = next(line for line in section.splitlines() if line.startswith("| neighbour latency [ms] |"))
    assert row.startswith(f"| neighbour latency [ms] | {expected}")
    assert "**2 runs**" in md and "## Communication saved by AETM" in md
    assert (out / "fig_axis_neighbour_latency.png").stat().st_size > 0


@pytest.mark.slow  # > 7 s: two worker pools and a pipeline variant of its own
def test_a_killed_worker_is_retried_and_each_run_written_once(tmp_path, monkeypatch):
    marker = tmp_path / "died"
    monkeypatch.setenv("QUAVMJ_DIE_ONCE", str(marker))  # the first run's worker exits at its reset
    spec = _study(duration=0.3, settle_s=0.1, controller=[{"name": "PD", "set": {"controller.kind": "user_controller:DiesOnce"}}])
    res = study(spec, tmp_path / "s", workers=1)
    assert marker.exists()
    keys = [json.loads(x)["key"] for x in (tmp_path / "s" / "rows.jsonl").read_text().splitlines()]
    assert len(keys) == 2 == len(set(keys)) and res.executed == 2
    assert all(r["status"] in ("ok", "violated", "diverged") for r in res.rows), [r["message"] for r in res.rows]


@pytest.mark.slow
def test_ray_backend_gives_the_same_rows(two_cells, tmp_path):
    ray = pytest.importorskip("ray", reason="Ray is an optional extra, not in [test]: pip install -e '.[ray]'")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        res = study(TWO_CELLS, tmp_path / "ray", backend="ray")
    finally:
        ray.shutdown()
    local = {r["key"]: r for r in two_cells[2].rows}
    assert res.executed == 2
    for r in res.rows:
        assert {k: v for k, v in r.items() if k not in ("wall_s", "worker_wall_s")} == \
            {k: v for k, v in local[r["key"]].items() if k not in ("wall_s", "worker_wall_s")}


class _DiskFullsOnSecond:
    """A backend whose second run could not write (what run_row says for ENOSPC): the first is a real-looking row."""

    def __init__(self, *args, **kwargs) -> None:
        self.closed = None

    def run(self, tasks):
        for i, (_, key, _, _) in enumerate(tasks):
            if i == 1:
                yield {"key": key, "status": "failed", "message": "OutputWriteError: disk full",
                       "metrics": {}, "environment": "cannot write timeseries.npz: No space left on device"}
                return
            yield {"key": key, "status": "ok", "message": "", "metrics": {"max_err": 0.01}, "worker_wall_s": 0.1}

    def close(self, cancel: bool = False) -> None:
        self.closed = cancel


def test_a_full_disk_stops_the_study_keeps_the_finished_run_and_does_not_journal_the_failed_one(tmp_path, monkeypatch):
    """A worker that could not write is the machine's failure, not the run's: the study stops at once with one
    line saying how to resume, and the run that could not write is not journalled (a re-run redoes it)."""
    import errno

    monkeypatch.setattr("quavmj.processes.backends.make_backend", lambda *a, **k: _DiskFullsOnSecond())
    with pytest.raises(OSError, match="free some space and re-run the same command to resume") as err:
        study(TWO_CELLS, tmp_path / "s", workers=1)
    assert err.value.errno == errno.ENOSPC and "(1 runs of the study are done and kept)" in str(err.value)
    rows = [json.loads(x) for x in (tmp_path / "s" / "rows.jsonl").read_text().splitlines()]
    assert [r["status"] for r in rows] == ["ok"]
    from quavmj.outputs.rundir.lock import LOCK_NAME

    assert not (tmp_path / "s" / LOCK_NAME).exists()  # released: the re-run is not refused
