"""The real-viewer check (experiments/viewer_check.py): its pages, its deadline and its report
(quick), and the check itself (slow, only where the rerun binary and lavapipe are)."""

from __future__ import annotations

import json

import pytest

from quavmj.experiments import viewer_check


def _bp():
    """A small blueprint in the viewer's JSON form (ViewerClient.get_blueprint): the 3D view over an
    overview of two tabbed views; two agents, each with a Tracking tab and a Controller tab of two pages."""
    def c(kind, contents, name, active=None):
        body = {"container_kind": kind, "contents": contents, "display_name": name}
        if active:
            body["active_tab"] = active
        return {"ContainerBlueprint": body}

    def v(origin, name):
        return {"ViewBlueprint": {"class_identifier": "TimeSeries", "display_name": name, "space_origin": origin}}

    bp = {"/viewport": {"ViewportBlueprint": {"root_container": "root"}},
          "/time_panel": {"TimePanelBlueprint": {"play_state": "Playing", "timeline": "sim_time"}},
          "/container/root": c("Horizontal", ["container/left", "container/agents"], "root"),
          "/container/left": c("Vertical", ["view/w", "container/ov"], "left"),
          "/view/w": v("world", "Formation"),
          "/container/ov": c("Tabs", ["view/tx", "view/del"], "overview", "view/tx"),
          "/view/tx": v("plots/transmissions", "Transmissions"),
          "/view/del": v("plots/network/delivery", "Link delivery"),
          "/container/agents": c("Tabs", ["container/a0", "container/a1"], "agents", "container/a0")}
    for i in range(2):
        bp[f"/container/a{i}"] = c("Tabs", [f"container/t{i}", f"container/k{i}"], f"agent {i}")
        bp[f"/container/t{i}"] = c("Grid", [f"view/e{i}"], "Tracking")
        bp[f"/view/e{i}"] = v(f"/plots/quad_{i}/tracking/error", "e")
        bp[f"/container/k{i}"] = c("Tabs", [f"container/p{i}a", f"container/p{i}b"], "Controller")
        bp[f"/container/p{i}a"] = c("Grid", [f"view/u{i}"], "1-4")
        bp[f"/container/p{i}b"] = c("Grid", f"view/s{i}", "5-5")  # the viewer's JSON: a list of one as its string
        bp[f"/view/u{i}"] = v(f"plots/quad_{i}/controller/u", "u")
        bp[f"/view/s{i}"] = v(f"plots/quad_{i}/controller/s", "s")
    return bp


def test_visible_origins_follow_the_active_tabs():
    bp = _bp()
    # active tabs: overview -> transmissions, agents -> agent 0, agent 0 (none set) -> its first tab
    assert viewer_check.visible_origins(bp) == ["/world", "/plots/transmissions", "/plots/quad_0/tracking/error"]
    bp["/container/agents"]["ContainerBlueprint"]["active_tab"] = "container/a1"
    bp["/container/a1"]["ContainerBlueprint"]["active_tab"] = "container/k1"
    bp["/container/k1"]["ContainerBlueprint"]["active_tab"] = "container/p1b"
    assert viewer_check.visible_origins(bp)[-1] == "/plots/quad_1/controller/s"


def test_one_blueprint_per_page_with_its_tabs_active_and_playback_paused():
    bp = _bp()
    before = json.dumps(bp, sort_keys=True)
    pages = viewer_check.page_blueprints_json(bp)
    assert json.dumps(bp, sort_keys=True) == before  # the viewer's blueprint is copied, not changed
    expect = {  # key -> the views it alone shows (besides the 3D view)
        "agent_0_Tracking": ["/plots/transmissions", "/plots/quad_0/tracking/error"],
        "agent_0_Controller_1_4": ["/plots/transmissions", "/plots/quad_0/controller/u"],
        "agent_0_Controller_5_5": ["/plots/transmissions", "/plots/quad_0/controller/s"],
        "agent_1_Tracking": ["/plots/transmissions", "/plots/quad_1/tracking/error"],
        "agent_1_Controller_1_4": ["/plots/transmissions", "/plots/quad_1/controller/u"],
        "agent_1_Controller_5_5": ["/plots/transmissions", "/plots/quad_1/controller/s"],
        "overview_0": ["/plots/transmissions", "/plots/quad_0/tracking/error"],
        "overview_1": ["/plots/network/delivery", "/plots/quad_0/tracking/error"],
    }
    assert [k for k, _, _ in pages] == list(expect)
    for key, what, page in pages:
        assert viewer_check.visible_origins(page) == ["/world"] + expect[key], key
        assert page["/time_panel"]["TimePanelBlueprint"]["play_state"] == "Paused"
        assert set(page) == set(bp)  # nothing left out: set_blueprint clears what a blueprint omits
    assert dict((k, w) for k, w, _ in pages)["agent_1_Controller_5_5"] == "agent 1 / Controller / page 5-5"


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    import quavmj

    out = tmp_path_factory.mktemp("vc") / "run"
    quavmj.run("paper", overrides={"duration": 0.6, "output.record": True}, out_dir=out)
    return out


def test_pages_are_the_saved_layouts_pages(short_run):
    """One blueprint per page, and together they are every page of the file's own blueprint."""
    from quavmj.outputs.rerun.pages import page_blueprints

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


def test_the_report_is_written_on_the_checks_own_deadline(short_run, tmp_path, monkeypatch, capsys):
    """A viewer that never answers: the check gives up at --timeout, writes its report with the stage
    it reached and why, ends the viewer's session, and exits 1 without a traceback."""
    import stat
    import time

    fake = tmp_path / "rerun"
    fake.write_text("#!/bin/sh\nexec sleep 120\n")
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    monkeypatch.setattr(viewer_check, "_rerun_binary", lambda: str(fake))
    monkeypatch.setattr(viewer_check, "missing", lambda: None)
    monkeypatch.setattr(viewer_check, "_RUNNING", {})
    t0 = time.perf_counter()
    code = viewer_check.main([str(short_run), "--out", str(tmp_path / "o"), "--timeout", "6"])
    elapsed = time.perf_counter() - t0
    assert code == 1
    report = json.loads((tmp_path / "o" / "report.json").read_text())
    assert report["stage"] == "viewer start" and "not reached by the deadline" in report["error"]
    assert report["end_time_s"] == pytest.approx(0.599, abs=0.002)  # read from the file before the viewer
    assert report["screenshots"] == [] and elapsed < 60
    err = capsys.readouterr()
    assert "Traceback" not in err.out + err.err and "stopped at viewer start" in err.out
    assert viewer_check._RUNNING["server"].poll() is not None  # the viewer's session ended (and reaped)


@pytest.mark.slow
def test_real_viewer_shows_every_page(tmp_path):
    why = viewer_check.missing()
    if why is not None:
        pytest.skip(f"real-viewer check needs rerun's viewer binary and a Vulkan driver: {why}")
    out = tmp_path / "shots"
    code = viewer_check.main(["--out", str(out), "--duration", "12", "--agents", "1", "--timeout", "2400"])
    report = json.loads((out / "report.json").read_text())
    assert code == 0, report.get("error")
    names = {s["name"] for s in report["screenshots"]}
    assert names == {f"{k}.png" for k in report["pages_expected"]}
    before = None
    for s in report["screenshots"]:
        assert not s["blank"] and s["page_shown"], s["name"]  # drawn, and the viewer showed the page's views
        assert not viewer_check.blank((out / s["name"]).read_bytes())
        if before is not None and s["shown_views"] != before:
            assert s["change_from_previous"] > 1e-3, s["name"]  # another page: another picture
        before = s["shown_views"]
        assert not s["view_errors"], s["name"]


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
