"""`--record` on real runs: the .rrd holds the run's transmissions exactly and a blueprint."""

from __future__ import annotations

import numpy as np
import pytest
import pyarrow as pa
from rerun.chunk import RrdReader

import quavmj


def _sent_steps(path, entity: str) -> np.ndarray:
    steps = []
    for c in RrdReader(str(path)).stream().to_chunks():
        if not c.is_static and c.entity_path == entity:
            steps.append(c.to_record_batch().column("step").cast(pa.int64()).to_numpy())
    return np.sort(np.concatenate(steps)) if steps else np.array([], dtype=np.int64)


def test_recorded_run_keeps_every_transmission(tmp_path):
    res = quavmj.run("paper", overrides={"duration": 1.0, "output.record": True}, out_dir=tmp_path / "r")
    rrd = tmp_path / "r" / "recording.rrd"
    assert rrd.stat().st_size > 0
    reader = RrdReader(str(rrd))
    assert len(reader.blueprints()) == 1
    paths = set(reader.store().schema().entity_paths())
    for i in range(4):
        assert f"/world/quad_{i}" in paths
    for i, agent in enumerate(res.summary["agents"]):
        sent = _sent_steps(rrd, f"/plots/quad_{i}/commands/torque/sent")
        assert len(sent) == agent["triggers_att"]
        np.testing.assert_array_equal(sent, np.flatnonzero(res.series["trigger_att"][:, i]))


def test_recording_of_a_diverged_run_is_valid(tmp_path):
    res = quavmj.run(
        "paper", overrides={"duration": 2.0, "controller.literal_signs": True, "output.record": True}, out_dir=tmp_path / "d"
    )
    assert res.status == "diverged"
    sent = _sent_steps(tmp_path / "d" / "recording.rrd", "/plots/quad_0/commands/thrust/sent")
    assert len(sent) == res.summary["agents"][0]["triggers_p"]
    assert sent.max() < res.summary["steps"]


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_recording_written_while_stepping_equals_the_one_written_after(tmp_path):
    from test_recording import assert_same_recording, read_rows

    from quavmj.outputs.recording import write_recording

    res = quavmj.run("paper", overrides={"duration": 9.0, "output.record": True}, out_dir=tmp_path / "r")
    assert res.summary["recording_finish_s"] >= 0.0
    after = write_recording(tmp_path / "after.rrd", res.series, decimation=res.scenario.output.record_every)
    one, many = read_rows(after)[1], read_rows(tmp_path / "r" / "recording.rrd")[1]
    # held signals: exact values at every logged row, whichever rows each window chose
    assert_same_recording(one, many, res.series, sparse=lambda e: False)


def test_a_failed_recording_keeps_the_run_files(tmp_path, monkeypatch):
    from quavmj.outputs import recording

    def full_disk(self, source, end, final=False):
        raise OSError("No space left on device")
        yield

    monkeypatch.setattr(recording.Recorder, "steps", full_disk)
    out = tmp_path / "r"
    with pytest.raises(RuntimeError, match=r"recording.rrd not written \(No space left on device\); the run's other files"):
        quavmj.run("paper", overrides={"duration": 0.5, "output.record": True}, out_dir=out)
    assert {p.name for p in out.iterdir()} == {"scenario.toml", "timeseries.npz", "summary.json"}


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_python_loop_runs_record_after_the_loop(tmp_path):
    """A per-step disturbance keeps the loop in Python (holding the GIL): the writer never gets a
    turn while it steps and writes everything when the run ends."""
    from quavmj.physics.disturbances import CustomDisturbance

    calm = CustomDisturbance(lambda t, state: (np.zeros((4, 3)), np.zeros((4, 3))), n=4)
    res = quavmj.run("paper", overrides={"duration": 0.5, "output.record": True}, out_dir=tmp_path / "r",
                     disturbance=calm)
    assert res.summary["loop"] == "python"
    sent = _sent_steps(tmp_path / "r" / "recording.rrd", "/plots/quad_3/commands/thrust/sent")
    np.testing.assert_array_equal(sent, np.flatnonzero(res.series["trigger_p"][:, 3]))
