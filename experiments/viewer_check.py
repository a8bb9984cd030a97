"""Open a recording in the real rerun web viewer (headless Chromium) and screenshot what it shows.

    python -m quavmj.experiments.viewer_check [RUN_DIR | FILE.rrd] --out DIR [--duration S]

Without a recording it records the paper scenario first (``--duration`` seconds, default 20).
Then it serves the file with ``rerun --serve-web --bind 127.0.0.1``, opens the viewer in the
system Chromium through playwright, waits until the page has drawn and stopped changing (about
100 s with the software rasteriser), saves ``DIR/default.png``, and then opens every tab of the
saved layout (read from the file's blueprint: each agent's tab, each of its tabs, each Controller
page, and the overview's tabs when the network adds some) by clicking its label, and saves
``DIR/<agent>_<tab>[_<page>].png`` and ``DIR/overview_<k>.png``; ``DIR/report.json`` holds the
load time, what each screenshot shows and the viewer's console errors. ``--agents`` limits the
agents visited (each screenshot takes ~10-60 s with the software rasteriser). It installs nothing: it needs the Debian package ``chromium``
(``/usr/bin/chromium``) and the Python package ``playwright``, which is told to use that
browser and never downloads one. Without them it says so and exits 2. Not part of the default
test command; ``tests/test_viewer_check.py`` (slow) runs it when both are present.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from io import BytesIO
from pathlib import Path

import numpy as np

__all__ = ["main", "missing", "blank", "layout_tabs", "tab_labels", "CHROMIUM", "TABS"]

CHROMIUM = "/usr/bin/chromium"
TABS = ("Tracking", "Constraints", "Observers", "Triggers", "Barrier", "Controller")
#: Where the viewer draws tab bars at VIEWPORT (read off its screenshots of the saved layout): the
#: right column's nested tab bars (agents, their tabs, the Controller pages) are centred at
#: TOP + BAR * depth; the overview's, under the 3D view, at OVERVIEW_Y. The viewer is a canvas,
#: with no page elements to find the labels by: :func:`tab_labels` finds them along the bar (runs
#: of dark pixels); a click that misses leaves the page unchanged, which the report says.
TOP, BAR, OVERVIEW_Y = 50, 28, 611
RIGHT, LEFT = (805, 1600), (5, 800)
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
VIEWPORT = {"width": 1600, "height": 1000}


def missing() -> str | None:
    """Why the check cannot run here (None: it can)."""
    if not Path(CHROMIUM).is_file():
        return f"no {CHROMIUM} (Debian package chromium)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "no Python package playwright"
    return None


def _pixels(png: bytes) -> np.ndarray:
    import matplotlib.image as mpimg

    return mpimg.imread(BytesIO(png), format="png")[..., :3]


def blank(png: bytes) -> bool:
    """A screenshot that is (almost) one colour: nothing drawn."""
    return float(_pixels(png).reshape(-1, 3).std(axis=0).max()) < 0.02


def colourful(img: np.ndarray) -> float:
    """Share of saturated pixels: ~0.3 % on the viewer's welcome screen (one blue button), over
    1 % once plots and the formation are drawn."""
    return float(((img.max(axis=2) - img.min(axis=2)) > 0.3).mean())


def tab_labels(img: np.ndarray, y: int, x_range: tuple[int, int], gap: int = 12) -> list[int]:
    """x of the centre of each tab label drawn along the bar at ``y``: runs of dark text pixels (an
    icon and its words, a few px apart) more than ``gap`` px from the next, and the selected tab's
    filled box (saturated, white text) as one label. Columns dark over the whole band (a panel's
    border, an icon's stroke) do not count."""
    x0, x1 = x_range
    band = img[y - 6:y + 7, x0:x1]
    lum, sat = band.mean(axis=2), band.max(axis=2) - band.min(axis=2)
    dark = ((lum < 0.75) & (sat < 0.25)).sum(axis=0)
    text = (dark > 0) & (dark < band.shape[0] - 1)
    box = (sat > 0.3).sum(axis=0) >= 3  # the box is taller than the band: a few rows at least, icon or text

    def groups(cols: np.ndarray) -> list[tuple[int, int]]:
        xs = np.flatnonzero(cols) + x0
        if not len(xs):
            return []
        return [(int(g[0]), int(g[-1])) for g in np.split(xs, np.flatnonzero(np.diff(xs) > gap) + 1)]

    boxes = groups(box)
    labels = [g for g in groups(text) if not any(a <= g[1] and g[0] <= b for a, b in boxes)] + boxes
    return sorted((a + b) // 2 for a, b in labels)


def layout_tabs(rrd: Path) -> dict:
    """The saved layout's tabs, from the file's blueprint: ``{"agents": [(name, [(tab, [page, ...]),
    ...]), ...], "overview": [view name, ...]}`` (no overview tabs without the network)."""
    from rerun.chunk import RrdReader

    reader = RrdReader(str(rrd))
    (bp,) = reader.blueprints()
    nodes: dict[str, dict] = {}
    root = None
    for c in reader.stream(store=bp).to_chunks():
        rb = c.to_record_batch()
        path = c.entity_path.strip("/")
        node = nodes.setdefault(path, {})
        for col, key in (("ContainerBlueprint:container_kind", "kind"), ("ContainerBlueprint:contents", "contents"),
                         ("ContainerBlueprint:display_name", "name"), ("ViewBlueprint:display_name", "name")):
            if col in rb.schema.names:
                vals = [v for v in rb.column(col).to_pylist() if v]
                if vals:
                    node[key] = vals[-1] if key == "contents" else vals[-1][0]
        if "ViewportBlueprint:root_container" in rb.schema.names:
            import uuid

            v = rb.column("ViewportBlueprint:root_container").to_pylist()[-1]
            while isinstance(v, list) and v and isinstance(v[0], list):  # a batch of one 16-byte id
                v = v[0]
            root = "container/" + str(uuid.UUID(bytes=bytes(v)))
    TABS_KIND = 1  # ContainerKind.Tabs

    def kids(p):
        return [q.strip("/") for q in nodes.get(p, {}).get("contents", [])]

    def name(p):
        return nodes.get(p, {}).get("name", p)

    out: dict = {"agents": [], "overview": []}
    for p in [root] + [q for q in nodes if q.startswith("container/")]:
        n = nodes.get(p, {})
        if n.get("kind") != TABS_KIND:
            continue
        if all(nodes.get(q, {}).get("kind") == TABS_KIND for q in kids(p)) and kids(p):  # the agents' tabs
            for a in kids(p):
                tabs = [(name(t), [name(g) for g in kids(t)] if nodes.get(t, {}).get("kind") == TABS_KIND else [])
                        for t in kids(a)]
                out["agents"].append((name(a), tabs))
        elif all(q.startswith("view/") for q in kids(p)):  # the overview under the 3D view
            out["overview"] = [name(q) for q in kids(p)]
    return out


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in text).strip("_")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_port(port: int, timeout: float = 60.0) -> None:
    """Until the server accepts connections (a viewer that finds no server shows its welcome page)."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1.0):
                return
        except OSError:
            time.sleep(0.5)
    raise TimeoutError(f"rerun server: port {port} not open after {timeout:.0f} s")


def _recording(arg: str | None, duration: float, work: Path) -> Path:
    """The .rrd to show (recorded first when none is given)."""
    if arg is None:
        import quavmj

        out = work / "paper"
        quavmj.run("paper", overrides={"duration": duration, "output.record": True}, out_dir=out)
        return out / "recording.rrd"
    p = Path(arg)
    return p if p.suffix == ".rrd" else p / "recording.rrd"


def _wait_drawn(page, timeout: float, poll: float = 5.0, keep: Path | None = None) -> float:
    """Seconds until two screenshots in a row are (almost) equal and not blank: the viewer has
    loaded (its spinner and progressive drawing change the page until then)."""
    from playwright.sync_api import TimeoutError as PageBusy

    t0, last = time.perf_counter(), None
    while time.perf_counter() - t0 < timeout:
        time.sleep(poll)
        try:  # while the viewer compiles and loads, the page may not answer for a while
            png = page.screenshot(timeout=120_000)
        except PageBusy:
            continue
        img = _pixels(png)
        if keep is not None:  # the last one seen, to tell why the viewer did not settle
            keep.write_bytes(png)
        drawn = not blank(png) and colourful(img) > 0.008  # not the welcome screen either
        if last is not None and drawn and float(np.abs(img - last).mean()) < 1e-3:
            return time.perf_counter() - t0 - poll
        last = img
    raise TimeoutError(f"viewer: still changing (or blank) after {timeout:.0f} s")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording", nargs="?", help="a run directory or .rrd (default: record the paper scenario)")
    ap.add_argument("--out", required=True, help="directory for the screenshots and report.json")
    ap.add_argument("--duration", type=float, default=20.0, help="seconds of the paper run to record (no RECORDING)")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds to wait for the viewer to load")
    ap.add_argument("--settle", type=float, default=8.0, help="seconds to wait after switching a tab")
    ap.add_argument("--agents", type=int, default=None, help="visit the tabs of the first AGENTS agents only")
    ap.add_argument("--tries", type=int, default=4, help="screenshots after a click until the view changed")
    ap.add_argument("--no-pause", action="store_true", help="leave the viewer following the stream")
    a = ap.parse_args(argv)
    why = missing()
    if why is not None:
        print(f"viewer_check: cannot run: {why} (it installs nothing)", file=sys.stderr)
        return 2
    from playwright.sync_api import sync_playwright

    from quavmj.outputs.recording_viewer import _rerun_exe

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="quavmj-viewer-") as tmp:
        work = Path(tmp)
        rrd = _recording(a.recording, a.duration, work)
        web, grpc = _free_port(), _free_port()
        server = subprocess.Popen([_rerun_exe() or "rerun", "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port",
                                   str(web), "--port", str(grpc), str(rrd)],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        proxy = f"rerun+http://127.0.0.1:{grpc}/proxy"
        report: dict = {"recording": str(rrd), "bytes": rrd.stat().st_size, "console_errors": [], "screenshots": []}
        try:
            _wait_port(web)
            _wait_port(grpc)
            with sync_playwright() as pw:
                ctx = pw.chromium.launch_persistent_context(
                    str(work / "profile"), executable_path=CHROMIUM, headless=True, args=ARGS, viewport=VIEWPORT)
                page = ctx.new_page()
                page.on("console", lambda m: m.type == "error" and report["console_errors"].append(m.text[:300]))
                t0 = time.perf_counter()
                page.goto(f"http://127.0.0.1:{web}/?url={proxy.replace(':', '%3A').replace('/', '%2F')}")
                report["load_s"] = round(_wait_drawn(page, a.timeout, keep=out / "loading.png"), 1)
                if not a.no_pause:  # the viewer follows the stream, redrawing every frame: pause it at the end
                    page.mouse.click(1250, 18)  # focus: an empty stretch of the top bar
                    page.keyboard.press("Space")
                    time.sleep(a.settle)
                shots = {"default": page.screenshot(timeout=120_000)}
                report["default_s"] = round(time.perf_counter() - t0, 1)
                report["layout"] = tabs = layout_tabs(rrd)
                shown = {"default": "the saved layout as it opens"}
                last = [shots["default"]]
                missed: list[str] = []

                def click(label: str, k: int, y: int, x_range: tuple[int, int], count: int, buttons: bool = False) -> bool:
                    xs = tab_labels(_pixels(last[0]), y, x_range)  # a bar of views ends with the view's buttons
                    if len(xs) != count and not (buttons and len(xs) > count):
                        missed.append(f"{label}: {len(xs)} labels at y = {y}, expected {count}")
                        return False
                    page.mouse.click(xs[k], y)
                    return True

                def shot(key: str, what: str, x_range: tuple[int, int] = RIGHT) -> None:
                    """After a click: until the clicked column's content changed (a busy viewer takes
                    a few frames of several seconds each to switch), at most ``--tries`` screenshots."""
                    before = _pixels(last[0])[TOP + 3 * BAR:, x_range[0]:x_range[1]]
                    for _ in range(a.tries):
                        time.sleep(a.settle)
                        png = page.screenshot(timeout=300_000)
                        after = _pixels(png)[TOP + 3 * BAR:, x_range[0]:x_range[1]]
                        if float(np.abs(after - before).mean()) > 2e-3:
                            break
                    last[0] = shots[key] = png
                    shown[key] = what
                    (out / f"{key}.png").write_bytes(shots[key])  # kept if the check is stopped later
                    print(f"viewer_check: {key} at {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)

                agents = tabs["agents"][:a.agents] if a.agents is not None else tabs["agents"]
                for i, (agent, inner) in enumerate(agents):
                    order = list(range(1, len(inner))) + [0] if i == 0 else list(range(len(inner)))
                    for j in order:  # agent 0 opens on its first tab: that one last, so that the click shows
                        if i > 0 and j == order[0] and not click(agent, i, TOP, RIGHT, len(tabs["agents"])):
                            break
                        tab, pages = inner[j]
                        if not (i > 0 and j == 0) and not click(f"{agent} / {tab}", j, TOP + BAR, RIGHT, len(inner)):
                            continue
                        for m, pg in enumerate(pages or [None]):
                            if m and not click(f"{agent} / {tab} / {pg}", m, TOP + 2 * BAR, RIGHT, len(pages)):
                                continue
                            key = f"{_slug(agent.split('(')[0])}_{_slug(tab)}" + (f"_{_slug(pg)}" if pg else "")
                            shot(key, f"{agent} / {tab}" + (f" / page {pg}" if pg else ""))
                ov = tabs["overview"]
                for k in list(range(1, len(ov))) + ([0] if ov else []):
                    if click(f"overview / {ov[k]}", k, OVERVIEW_Y, LEFT, len(ov), buttons=True):
                        shot(f"overview_{k}", f"overview / {ov[k]}", (LEFT[0], LEFT[1]))
                report["missed_clicks"] = missed
                ctx.close()
            before = shots["default"]
            for name, png in shots.items():
                (out / f"{name}.png").write_bytes(png)
                report["screenshots"].append({"name": f"{name}.png", "shows": shown[name], "blank": blank(png),
                                              "unchanged": name != "default" and png == before})
                before = png
        finally:  # the `rerun` script runs the viewer binary as a child: end the whole session
            os.killpg(server.pid, signal.SIGTERM)
            try:
                server.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(server.pid, signal.SIGKILL)
        (out / "report.json").write_text(json.dumps(report, indent=2))
    print(f"viewer_check: loaded in {report['load_s']} s; {len(report['screenshots'])} screenshots in {out}; "
          f"{len(report['console_errors'])} console errors; {len(report['missed_clicks'])} tabs not found")
    for m in report["missed_clicks"]:
        print(f"viewer_check: not found: {m}", file=sys.stderr)
    bad = any(s["blank"] or s["unchanged"] for s in report["screenshots"]) or report["missed_clicks"]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
