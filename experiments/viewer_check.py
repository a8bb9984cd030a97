"""Open a recording in the real rerun web viewer (headless Chromium) and screenshot what it shows.

    python -m quavmj.experiments.viewer_check [RUN_DIR | FILE.rrd] --out DIR [--duration S]

Without a recording it records the paper scenario first (``--duration`` seconds, default 20).
Then it serves the file with ``rerun --serve-web --bind 127.0.0.1``, opens the viewer in the
system Chromium through playwright, waits until the page has drawn and stopped changing (about
100 s with the software rasteriser), saves ``DIR/default.png``, and for each of the first agent's tabs
clicks its label and saves ``DIR/tab_<name>.png``; ``DIR/report.json`` holds the load time and the
viewer's console errors. It installs nothing: it needs the Debian package ``chromium``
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

__all__ = ["main", "missing", "blank", "CHROMIUM", "TABS"]

CHROMIUM = "/usr/bin/chromium"
TABS = ("Tracking", "Constraints", "Observers", "Triggers", "Barrier", "Controller")
#: Where the viewer draws the first agent's tab labels at VIEWPORT (read off its screenshot of the
#: saved layout: the right half of the window, second tab row). The viewer is a canvas, with no
#: page elements to find them by; a click that misses leaves the page unchanged, which the
#: report says (``unchanged``).
TAB_AT = {"Constraints": (947, 78), "Observers": (1045, 78), "Triggers": (1135, 78), "Barrier": (1212, 78),
          "Controller": (1296, 78), "Tracking": (854, 78)}  # Tracking, open at first, last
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
                shots = {"default": page.screenshot(timeout=120_000)}
                for tab, (x, y) in TAB_AT.items():  # click the first agent's tab labels
                    page.mouse.click(x, y)
                    time.sleep(a.settle)
                    shots[f"tab_{tab}"] = page.screenshot(timeout=300_000)
                    print(f"viewer_check: {tab} at {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
                ctx.close()
            before = shots["default"]
            for name, png in shots.items():
                (out / f"{name}.png").write_bytes(png)
                report["screenshots"].append({"name": f"{name}.png", "blank": blank(png),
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
          f"{len(report['console_errors'])} console errors")
    return 0 if not any(s["blank"] or s["unchanged"] for s in report["screenshots"]) else 1


if __name__ == "__main__":
    sys.exit(main())
