"""`--record` on real runs: the .rrd holds the run's transmissions exactly and a blueprint."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest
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
        sent = _sent_steps(rrd, f"/plots/transmissions/quad_{i}/attitude")
        assert len(sent) == agent["triggers_att"]
        # at its exact physics step, though only every 10th step is logged
        np.testing.assert_array_equal(sent, np.flatnonzero(res.events["transmit_att"][:, i]))
    assert res.series["t"].shape[0] * 10 == res.events["transmit_att"].shape[0]


def test_recording_of_a_diverged_run_is_valid(tmp_path):
    res = quavmj.run(
        "paper", overrides={"duration": 2.0, "controller.literal_signs": True, "output.record": True}, out_dir=tmp_path / "d"
    )
    assert res.status == "diverged"
    sent = _sent_steps(tmp_path / "d" / "recording.rrd", "/plots/transmissions/quad_0/position")
    assert len(sent) == res.summary["agents"][0]["triggers_p"]
    assert sent.max() < res.summary["steps"]


@pytest.mark.slow  # > 7 s here (a pipeline variant of its own to compile, or worker processes)
def test_recording_written_while_stepping_equals_the_one_written_after(tmp_path):
    from test_recording import assert_same_recording, read_rows

    from quavmj.outputs.rerun.file import write_recording

    res = quavmj.run("paper", overrides={"duration": 9.0, "output.record": True}, out_dir=tmp_path / "r")
    assert res.summary["recording_finish_s"] >= 0.0
    after = write_recording(tmp_path / "after.rrd", res.series, decimation=res.scenario.output.record_every,
                            steps_per_row=res.scenario.output.log_every, events=res.events,
                            settle_s=min(res.scenario.output.settle_s, res.scenario.duration / 2))
    one, many = read_rows(after)[1], read_rows(tmp_path / "r" / "recording.rrd")[1]
    # held signals: exact values at every logged row, whichever rows each window chose
    assert_same_recording(one, many, res.series, sparse=lambda e: False, spr=res.scenario.output.log_every,
                          events=res.events)


def test_a_failed_recording_keeps_the_run_files(tmp_path, monkeypatch):
    from quavmj.outputs.rerun import recorder as recording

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
    sent = _sent_steps(tmp_path / "r" / "recording.rrd", "/plots/transmissions/quad_3/position")
    np.testing.assert_array_equal(sent, np.flatnonzero(res.events["transmit_p"][:, 3]))  # every step's


@pytest.mark.compile_group("baselines-then-network-loop", 6)
def test_network_run_records_links_and_every_loss(tmp_path):
    """[network] on: a line per neighbour link in 3D coloured by its recent delivery ratio, that
    ratio as a series, and a marker at the physics step of every packet a link lost (the
    recording's ``step`` timeline is the physics step: row r is step 10 r)."""
    res = quavmj.run("paper", overrides={"duration": 2.0, "output.record": True, "network.enabled": True,
                                         "network.neighbours.loss.kind": "bernoulli",
                                         "network.neighbours.loss.p": 0.2}, out_dir=tmp_path / "n")
    s, rrd = res.series, tmp_path / "n" / "recording.rrd"
    E = len(s["link_from"])
    assert E > 0 and s["link_dropped"].shape == (len(s["t"]), E)
    chunks = {}
    for c in RrdReader(str(rrd)).stream().to_chunks():
        if not c.is_static:
            chunks.setdefault(c.entity_path, []).append(c)
    for e, link in enumerate(res.summary["network"]["neighbour_links"]):
        lost = np.flatnonzero(res.events["link_lost"][:, e])  # every lost packet at its physics step
        assert len(lost) > 10  # p = 0.2 at 1 kHz over 2 s
        np.testing.assert_array_equal(_sent_steps(rrd, f"/plots/network/losses/link_{e}"), lost)
        assert len(lost) == link["dropped"]
        # the logged cumulative count (every 10th step) misses only the losses of the 9 steps after step 1990
        assert np.count_nonzero(lost <= 1990) == s["link_dropped"][-1, e]
        assert 0 <= link["delivered"] - s["link_delivered"][-1, e] <= 9
    ratio = np.concatenate([c.to_record_batch().column("Scalars:scalars").flatten().to_numpy()
                            for c in chunks["/plots/network/delivery"]]).reshape(-1, E)
    assert 0.7 < np.nanmedian(ratio) < 0.9  # 1 - p, over the last second
    n_strips = sum(int(pc.sum(pc.list_value_length(c.to_record_batch().column("LineStrips3D:strips"))).as_py())
                   for c in chunks["/world/links"])
    assert n_strips == E * sum(c.num_rows for c in chunks["/world/links"])  # one strip per link and row


def test_network_off_records_no_links(tmp_path):
    quavmj.run("paper", overrides={"duration": 0.3, "output.record": True}, out_dir=tmp_path / "r")
    paths = set(RrdReader(str(tmp_path / "r" / "recording.rrd")).store().schema().entity_paths())
    assert not any(p.startswith(("/world/links", "/plots/network")) for p in paths)


@pytest.mark.slow  # > 7 s here on a cold cache (a pipeline variant of its own to compile)
def test_radio_command_losses_are_crosses_on_the_raster(tmp_path):
    res = quavmj.run("paper", overrides={"duration": 1.0, "output.record": True, "network.enabled": True,
                                         "network.command_link": "radio", "network.commands.loss.kind": "bernoulli",
                                         "network.commands.loss.p": 0.3}, out_dir=tmp_path / "c")
    rrd = tmp_path / "c" / "recording.rrd"
    for i, agent in enumerate(res.summary["agents"]):
        for loop, grp in (("p", "position"), ("att", "attitude")):
            lost = np.flatnonzero(res.events[f"lost_{loop}"][:, i])  # each lost packet at its step
            steps = _sent_steps(rrd, f"/plots/transmissions/quad_{i}/{grp}_lost")
            np.testing.assert_array_equal(steps, lost)
            assert len(lost) == agent["events"][loop]["dropped"] > 0
            assert np.count_nonzero(lost <= 990) == res.series[f"dropped_{loop}"][-1, i]  # the last logged row's count
