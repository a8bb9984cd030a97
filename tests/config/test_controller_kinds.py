"""Controllers named in a scenario: built-ins, a user's ``module:Class`` through the CLI and a
sweep, its signals and transmissions in the outputs, its kernel cached; bad kinds rejected."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

import quavmj
from quavmj.cli import main
from quavmj.studies.sweep.runner import sweep

HERE = Path(__file__).resolve().parents[1]  # tests/
COMPILED = "user_controller:CompiledPD"


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_a_users_compiled_controller_runs_through_the_cli(tmp_path, capfd):
    out = tmp_path / "run"
    code = main(["run", "paper", "--duration", "2", "--set", f"controller.kind={COMPILED}",
                 "--set", "controller.kp=5.0", "--out", str(out), "--quiet"])
    assert code == 0, capfd.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["loop"] == "compiled" and summary["status"] == "ok"
    assert [a["triggers_cmd"] for a in summary["agents"]] == [40] * 4  # every 50 steps of 2000
    with np.load(out / "timeseries.npz") as npz:
        assert npz["pd_err"].shape == (200, 4, 3)  # every 10th step logged
        np.testing.assert_allclose(npz["pd_err"][-1], (npz["pos"] - npz["ref_pos"])[-1], atol=1e-12)
        assert npz["trigger_cmd"].sum() == 160
    resolved = (out / "scenario.toml").read_text()
    assert f'kind = "{COMPILED}"' in resolved and "kp = 5.0" in resolved
    again = quavmj.run(out / "scenario.toml")  # the resolved file repeats the run
    with np.load(out / "timeseries.npz") as npz:
        np.testing.assert_array_equal(again.series["pos"], npz["pos"])


@pytest.mark.slow  # > 7 s here on a cold cache (a pipeline variant of its own to compile)
def test_its_kernel_is_imported_by_name_so_numba_caches_the_loop():
    quavmj.run("paper", overrides={"duration": 0.1, "controller.kind": COMPILED})
    folder = Path(os.environ["NUMBA_CACHE_DIR"]) / "pipelines"
    sources = [p for p in folder.glob("*.py") if "from user_controller import pd_kernel as control" in p.read_text()]
    assert sources, "no generated loop imports the user's kernel"
    assert any(folder.rglob(f"{sources[0].stem}.run_chunk-*.nbi")) or any(
        Path(os.environ["NUMBA_CACHE_DIR"]).rglob(f"{sources[0].stem}.run_chunk-*.nbi"))


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_python_and_compiled_paths_of_the_same_controller_agree():
    fast = quavmj.run("paper", overrides={"duration": 0.5, "controller.kind": COMPILED})
    slow = quavmj.run("paper", overrides={"duration": 0.5, "controller.kind": "user_controller:PythonPD"})
    assert (fast.summary["loop"], slow.summary["loop"]) == ("compiled", "python")
    for key in ("pos", "quat", "thrust", "torque", "pd_err"):
        np.testing.assert_array_equal(slow.series[key], fast.series[key], err_msg=key)


@pytest.mark.slow  # > 7 s here on a cold cache (its two workers compile the user's loop at once)
def test_a_two_run_sweep_of_a_users_controller_on_the_local_pool(tmp_path):
    spec = {"name": "user", "base": "paper", "duration": 0.2,
            "base_overrides": {"controller.kind": COMPILED},
            "metrics": ["triggers_cmd.agent0", "max_track_err.max"],
            "grid": [{"path": "controller.kp", "values": [3.0, 6.0]}]}
    res = sweep(spec, tmp_path / "sw", workers=2)
    table = pq.read_table(tmp_path / "sw" / "results.parquet").to_pylist()
    assert [r["status"] for r in table] == ["ok", "ok"], table
    assert sorted(r["controller.kp"] for r in table) == [3.0, 6.0]
    assert [r["triggers_cmd.agent0"] for r in table] == [4, 4]
    assert (res.planned, res.executed, res.skipped) == (2, 2, 0)


@pytest.mark.parametrize(("kind", "extra", "message"), [
    ("nope", [], "controller.kind: 'nope' is not a built-in or installed controller (formation, se3, pid)"),
    ("no_such_module:X", [], "controller.kind: importing 'no_such_module' failed: ModuleNotFoundError: No module named"),
    ("user_controller:Missing", [], "controller.kind: module 'user_controller' has no attribute 'Missing'"),
    ("user_controller:GainParams", [], "controller.kind: 'user_controller:GainParams' does not implement the controller"),
    ("user_controller:NoParams", [], "controller.kind: 'user_controller:NoParams' declares no parameter dataclass"),
    (COMPILED, ["controller.kq=1"], "controller.kq: unknown key (known: k_att, k_rate, kd, kp)"),
    (COMPILED, ["controller.kp=-1"], "controller.kp: must be > 0, got -1.0"),
    (COMPILED, ["controller.kd=\"fast\""], "controller.kd: expected a number, got str 'fast'"),
])
def test_bad_controller_kinds_are_one_line_and_write_nothing(tmp_path, capfd, kind, extra, message):
    out = tmp_path / "run"
    args = ["run", "paper", "--set", f"controller.kind={kind}", *sum((["--set", e] for e in extra), []),
            "--out", str(out), "--quiet"]
    assert main(args) == 2
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"quavmj: error: {message}"), err
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize(("kind", "bound"), [
    # SE(3) has no integrator: its error settles where k_x e = m|D₁|, |D₁| ≤ 2.1 m/s², ω_x = 4 rad/s
    ("se3", 2.1 / 4.0**2),
    # PID's integrator removes the slow part of the paper's sinusoids
    ("pid", 0.01),
])
@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_the_builtin_baselines_fly_the_paper_scenario_by_kind(kind, bound):
    """Through the runner (MuJoCo, the paper's disturbances): compiled, inside every bound, and from
    0.5 m off to within the error its structure allows after 3 s."""
    res = quavmj.run("paper", overrides={"duration": 3.0, "controller.kind": kind})
    assert res.ok and res.summary["loop"] == "compiled", res.message
    assert res.summary["constraints_held"]
    err = np.linalg.norm(res.series["pos"] - res.series["ref_pos"], axis=2)
    assert err[0].min() > 0.4 and err[-1].max() < bound, (err[0], err[-1])
    assert [a["triggers_att"] for a in res.summary["agents"]] == [3000] * 4  # time-driven by default


def test_an_installed_entry_point_names_a_controller(monkeypatch):
    """`kind = "mine"` resolves through the `quavmj.controllers` entry-point group."""
    from importlib import metadata

    from quavmj.config import controller_kinds

    ep = metadata.EntryPoint(name="mine", value=COMPILED, group=controller_kinds.ENTRY_POINT_GROUP)
    monkeypatch.setattr(controller_kinds.metadata, "entry_points",
                        lambda group=None: [ep] if group == controller_kinds.ENTRY_POINT_GROUP else [])
    sc = quavmj.load_scenario("paper", {"controller.kind": "mine", "controller.kp": 2.5})
    assert sc.controller.kind == "mine" and sc.controller.params.kp == 2.5
    assert controller_kinds.resolve("mine").__name__ == "CompiledPD"


@pytest.mark.slow  # > 7 s here on a cold cache (a pipeline variant of its own to compile)
def test_a_users_controller_is_recorded_with_its_transmissions(tmp_path):
    """`--record` with a controller named by module:Class: the rerun file is written and complete."""
    res = quavmj.run("paper", overrides={"duration": 0.3, "controller.kind": COMPILED, "output.record": True},
                     out_dir=tmp_path / "rec")
    assert res.ok, res.message
    rrd = tmp_path / "rec" / "recording.rrd"
    assert rrd.stat().st_size > 10_000
    assert res.series["trigger_cmd"].sum() == 4 * 6  # every 50 steps of 300, per agent
