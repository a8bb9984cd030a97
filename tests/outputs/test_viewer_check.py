"""The real-viewer check (experiments/viewer_check.py): its message codec, its pages and its report
(quick), and the check itself (slow, only where Chromium and playwright are)."""

from __future__ import annotations

import json

import pytest

from quavmj.experiments import viewer_check


def test_field_encoding_is_protobufs():
    # the protobuf encoding guide's examples: field 1 = 150 -> 08 96 01; field 2 = "testing"
    assert viewer_check.field(1, 150) == bytes([0x08, 0x96, 0x01])
    assert viewer_check.field(2, "testing") == bytes([0x12, 0x07]) + b"testing"
    assert viewer_check.field(1, -1) == bytes([0x08]) + bytes([0xFF] * 9 + [0x01])  # int64 -1: ten bytes
    msg = viewer_check.field(3, viewer_check.field(1, 150)) + viewer_check.field(3, b"") + viewer_check.field(7, 1)
    assert viewer_check.decode(msg) == {3: [bytes([0x08, 0x96, 0x01]), b""], 7: [1]}


def test_viewer_state_reads_timelines_cursor_and_views():
    f = viewer_check.field
    timeline = f(1, f(1, "sim_time")) + f(2, 2) + f(3, f(1, f(1, 0)) + f(2, f(1, 39_990_000_000)))
    cursor = f(1, f(1, "sim_time")) + f(3, f(1, 12_000_000_000))
    rec = f(1, "Recording:quavmj:abc") + f(2, timeline) + f(3, cursor)
    view = f(1, "id") + f(2, "TimeSeries") + f(3, "tracking") + f(4, "/plots/quad_0/tracking/error") + f(5, 1)
    hidden = f(1, "id2") + f(3, "eps") + f(4, "plots/quad_0/barrier/eps")
    st = viewer_check.viewer_state(f(1, "url") + f(3, rec) + f(5, view) + f(5, hidden) + f(7, f(1, "x") + f(2, "Loading")))
    (r,) = st["recordings"]
    assert r["store_id"] == "Recording:quavmj:abc"
    assert r["timelines"] == {"sim_time": (0, 39_990_000_000)}
    assert r["cursor"] == ("sim_time", 12_000_000_000)
    assert st["views"] == [("tracking", "/plots/quad_0/tracking/error", True), ("eps", "/plots/quad_0/barrier/eps", False)]
    assert st["loading"] == ["Loading"]
    # the request that pauses at a time: store id, timeline, time; no "play" field (4)
    req = viewer_check.decode(viewer_check.set_time_cursor("Recording:quavmj:abc", "sim_time", 5))
    (inner,) = req[viewer_check.SET_TIME_CURSOR]
    got = viewer_check.decode(inner)
    assert got[1] == [b"Recording:quavmj:abc"] and viewer_check.decode(got[2][0]) == {1: [b"sim_time"]}
    assert viewer_check.decode(got[3][0]) == {1: [5]} and 4 not in got


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    import quavmj

    out = tmp_path_factory.mktemp("vc") / "run"
    quavmj.run("paper", overrides={"duration": 0.6, "output.record": True}, out_dir=out)
    return out


def test_pages_are_the_saved_layouts_pages(short_run):
    """One blueprint per page, and together they are every page of the file's own blueprint."""
    from quavmj.outputs.rerun.recorder import page_blueprints

    pages = page_blueprints(short_run)
    layout = viewer_check.layout_tabs(short_run / "recording.rrd")
    expect = []
    for i, (_, tabs) in enumerate(layout["agents"]):
        for tab, sub in tabs:
            expect += [f"agent_{i}_{tab}" + (f"_{p.replace('-', '_')}" if p else "") for p in (sub or [None])]
    assert [k for k, *_ in pages] == expect  # no network: no overview tabs
    assert [t for t, _ in layout["agents"][0][1]] == list(viewer_check.TABS)
    for key, _, _, visible in pages:  # each page shows the 3D view, the raster and that agent's views only
        i = int(key.split("_")[1])
        assert {"/world", "/plots/transmissions"} <= set(visible)
        agent = {v.split("/")[2] for v in visible if v.startswith("/plots/quad_")}
        assert agent == {f"quad_{i}"}, key
    shown = {tuple(sorted(v)) for *_, v in pages}
    assert len(shown) == len(pages)  # no two pages show the same views


def test_a_failed_check_writes_its_report_and_no_traceback(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(viewer_check, "missing", lambda: None)

    def stuck(a, out, report, work):
        report["stage"] = "loading"
        raise viewer_check.CheckFailed("loaded (sim_time reaching the recording's end, 40.000 s): not reached")

    monkeypatch.setattr(viewer_check, "run_check", stuck)
    assert viewer_check.main(["--out", str(tmp_path / "o"), "--timeout", "1"]) == 1
    report = json.loads((tmp_path / "o" / "report.json").read_text())
    assert report["stage"] == "loading" and "not reached" in report["error"]
    err = capsys.readouterr()
    assert "Traceback" not in err.out + err.err and "stopped at loading" in err.out


@pytest.mark.slow
def test_real_viewer_shows_every_page(tmp_path):
    why = viewer_check.missing()
    if why is not None:
        pytest.skip(f"real-viewer check needs system Chromium and playwright: {why}")
    out = tmp_path / "shots"
    code = viewer_check.main(["--out", str(out), "--duration", "12", "--agents", "1", "--timeout", "2400"])
    report = json.loads((out / "report.json").read_text())
    assert code == 0, report.get("error")
    names = {s["name"] for s in report["screenshots"]}
    assert names == {f"{k}.png" for k in report["pages_expected"]}
    for s in report["screenshots"]:
        assert not s["blank"] and s["page_shown"], s["name"]  # drawn, and the viewer showed the page's views
        assert not viewer_check.blank((out / s["name"]).read_bytes())


def test_blank_tells_an_empty_page_from_a_drawn_one():
    import io

    import matplotlib.image as mpimg
    import numpy as np

    def png(img):
        buf = io.BytesIO()
        mpimg.imsave(buf, img, format="png")
        return buf.getvalue()

    flat = np.full((40, 60, 3), 0.1)
    drawn = flat.copy()
    drawn[10:30, 20:40] = [0.9, 0.2, 0.2]
    assert viewer_check.blank(png(flat)) and not viewer_check.blank(png(drawn))


def test_a_terminated_check_reports_and_ends_its_server(tmp_path):
    """SIGTERM (a timeout's kill) mid-check: the report is written, the server's session ended."""
    import os
    import signal
    import subprocess
    import sys
    import textwrap
    import time

    script = textwrap.dedent(f"""
        import subprocess, sys, time
        from quavmj.experiments import viewer_check as vc
        vc.missing = lambda: None
        def slow(a, out, report, work):
            report["stage"] = "loading"
            vc._RUNNING["server"] = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"],
                                                     start_new_session=True)
            print(vc._RUNNING["server"].pid, flush=True)
            time.sleep(60)
        vc.run_check = slow
        sys.exit(vc.main(["--out", {str(tmp_path / "o")!r}]))
    """)
    p = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    server = int(p.stdout.readline())
    time.sleep(0.5)
    p.send_signal(signal.SIGTERM)
    assert p.wait(timeout=20) == 1
    report = json.loads((tmp_path / "o" / "report.json").read_text())
    assert report["stage"] == "loading" and "signal" in report["error"]
    p.stdout.close()
    for _ in range(100):  # the session's processes end (and are reaped) soon after
        try:
            os.killpg(server, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        raise AssertionError("the server's session outlived the check")
