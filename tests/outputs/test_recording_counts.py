"""Every count a recording shows equals summary.json's: read back from the .rrd of a short network
run whose radio command links and neighbour links lose packets, logged every 10th step (several
losses fall between two logged rows, and some after the last one: the case where counting the rows
at which a logged cumulative count grew fell short, 1,184 crosses against 1,429 lost packets)."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

import quavmj
from quavmj.outputs.rerun.file import write_recording

LOOPS = (("p", "position"), ("att", "attitude"))


def _entities(path) -> dict[str, list[pa.RecordBatch]]:
    """Each entity's data chunks as record batches (rerun's own reader; ``rr.dataframe`` is gone
    from rerun-sdk 0.41, whose reading API is ``rerun.chunk.RrdReader`` or a catalog server)."""
    out: dict[str, list[pa.RecordBatch]] = {}
    for c in RrdReader(str(path)).stream().to_chunks():
        if not c.is_static:
            out.setdefault(c.entity_path, []).append(c.to_record_batch())
    return out


def _steps(ents, path: str) -> np.ndarray:
    return np.sort(np.concatenate([b.column("step").cast(pa.int64()).to_numpy() for b in ents.get(path, [])]
                                  or [np.array([], np.int64)]))


def _last(ents, path: str) -> float:
    """The value at the last step of a one-series scalar entity."""
    steps = np.concatenate([b.column("step").cast(pa.int64()).to_numpy() for b in ents[path]])
    vals = np.concatenate([b.column("Scalars:scalars").flatten().to_numpy() for b in ents[path]])
    return float(vals[np.argmax(steps)])


@pytest.fixture(scope="module")
def lossy(tmp_path_factory):
    out = tmp_path_factory.mktemp("lossy") / "run"
    res = quavmj.run("paper", out_dir=out, overrides={
        "duration": 1.5, "output.record": True, "network.enabled": True, "network.command_link": "radio",
        "network.commands.loss.kind": "bernoulli", "network.commands.loss.p": 0.1,
        "network.neighbours.loss.kind": "bernoulli", "network.neighbours.loss.p": 0.2})
    return res, out / "recording.rrd"


def _check_counts(res, rrd) -> None:
    ents, summ = _entities(rrd), res.summary
    merged = 0
    for i, agent in enumerate(summ["agents"]):
        for loop, grp in LOOPS:
            sent = _steps(ents, f"/plots/transmissions/quad_{i}/{grp}")
            assert len(sent) == agent[f"triggers_{loop}"], (i, loop)
            assert _last(ents, f"/plots/quad_{i}/triggers/count/{grp}") == agent[f"triggers_{loop}"], (i, loop)
            lost = _steps(ents, f"/plots/transmissions/quad_{i}/{grp}_lost")
            assert len(lost) == agent["events"][loop]["dropped"], (i, loop)
            assert len(np.unique(lost)) == len(lost)  # one cross a packet, at its own step
            assert np.isin(lost, sent).all()  # a packet is lost at a step where the loop transmitted
            rows = res.series[f"dropped_{loop}"][:, i]  # the logged cumulative count, independently
            merged += agent["events"][loop]["dropped"] - int(np.count_nonzero(np.diff(rows, prepend=0) > 0))
    assert merged > 0  # the case the rows alone miss is in this run
    for e, link in enumerate(summ["network"]["neighbour_links"]):
        lost = _steps(ents, f"/plots/network/losses/link_{e}")
        assert len(lost) == link["dropped"] > 0, e
        # the neighbour stage's own logged cumulative count agrees up to the last logged row
        last_step = (len(res.series["t"]) - 1) * res.scenario.output.log_every
        assert np.count_nonzero(lost <= last_step) == res.series["link_dropped"][-1, e]


def test_every_count_in_the_recording_equals_the_summary(lossy):
    _check_counts(*lossy)


def test_losses_are_the_stages_own_counts_step_by_step(lossy):
    """The every-step loss flags against the links' logged cumulative counts, row by row: the flags
    summed up to each logged row's step equal that row's count."""
    res, _ = lossy
    every = res.scenario.output.log_every
    rows = np.arange(len(res.series["t"])) * every
    for loop, _ in LOOPS:
        cum = np.cumsum(res.events[f"lost_{loop}"], axis=0)[rows]
        np.testing.assert_array_equal(cum, res.series[f"dropped_{loop}"])
    cum = np.cumsum(res.events["link_lost"], axis=0)[rows]
    np.testing.assert_array_equal(cum, res.series["link_dropped"])


def test_a_recording_written_after_the_run_has_the_same_counts(lossy, tmp_path):
    res, _ = lossy
    after = write_recording(tmp_path / "after.rrd", res.series, decimation=res.scenario.output.record_every,
                            steps_per_row=res.scenario.output.log_every, events=res.events)
    _check_counts(res, after)


def test_transmission_rate_is_the_sliding_count(lossy):
    """plots/transmission_rate/<loop> at each logged step k: the transmissions of steps (k - 1 s, k]
    over 1 s, counted here from the run's every-step flags; the views say the window and the
    time-driven rate (1 kHz controller)."""
    from test_recording import blueprint_views

    res, rrd = lossy
    ents = _entities(rrd)
    W = 1000  # 1 s of 1 ms steps
    for loop, grp in LOOPS:
        b = ents[f"/plots/transmission_rate/{grp}"]
        steps = np.concatenate([x.column("step").cast(pa.int64()).to_numpy() for x in b])
        vals = np.concatenate([x.column("Scalars:scalars").flatten().to_numpy() for x in b]).reshape(len(steps), -1)
        cum = np.concatenate([np.zeros((1, 4), np.int64), np.cumsum(res.events[f"transmit_{loop}"], axis=0)])
        expect = (cum[steps + 1] - cum[np.maximum(steps + 1 - W, 0)]) / 1.0
        np.testing.assert_allclose(vals, expect, rtol=1e-12)
        assert len(steps) > 50 and vals[steps >= W].max() > 0
    views = blueprint_views(RrdReader(str(rrd)))
    names = {v["name"] for v in views}
    for grp in ("position", "attitude"):
        assert f"{grp}/s, settled (1 s; time-driven 1000)" in names


#: Characters of a title the viewer shows in a quarter-width view at 1600 px (read off the viewer
#: check's screenshots: "position loop: transmissions/s (last 1 s; time" of a longer one, 46 with
#: the view's buttons beside it).
QUARTER_VIEW_TITLE = 44


def test_titles_of_the_quarter_width_views_fit(lossy):
    """The rate views (two side by side under the raster) and the observers' views (a 2-column
    grid) say in their titles what the series are: the viewer cut longer ones."""
    from test_recording import blueprint_views

    _, rrd = lossy
    views = [v for v in blueprint_views(RrdReader(str(rrd)))
             if v.get("origin", "").strip("/").startswith(("plots/transmission_rate/", "plots/quad_0/observers/"))]
    assert len(views) == 2 + 4
    for v in views:
        assert len(v["name"]) <= QUARTER_VIEW_TITLE, v["name"]
