"""The real-viewer check (experiments/viewer_check.py): slow, and only where Chromium and playwright are."""

from __future__ import annotations

import json

import pytest

from quavmj.experiments import viewer_check


@pytest.mark.slow
def test_real_viewer_shows_every_tab(tmp_path):
    why = viewer_check.missing()
    if why is not None:
        pytest.skip(f"real-viewer check needs system Chromium and playwright: {why}")
    out = tmp_path / "shots"
    assert viewer_check.main(["--out", str(out), "--duration", "12", "--agents", "1"]) == 0  # ~1 min a tab
    report = json.loads((out / "report.json").read_text())
    names = {s["name"] for s in report["screenshots"]}
    (_, tabs), *_ = report["layout"]["agents"]  # the first agent's tabs, as the blueprint lays them out
    assert [t for t, _ in tabs] == list(viewer_check.TABS)
    pages = dict(tabs)["Controller"]
    assert len(pages) >= 2  # the paper controller's other arrays: more than one page of four
    assert {"default.png"} | {f"agent_0_{t}.png" for t in viewer_check.TABS if t != "Controller"} | {
        f"agent_0_Controller_{p.replace('-', '_')}.png" for p in pages} <= names
    assert not report["missed_clicks"]
    for s in report["screenshots"]:
        assert not s["blank"] and not s["unchanged"], s["name"]  # drawn, and the tab click took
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
