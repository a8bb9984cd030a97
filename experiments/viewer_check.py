"""Open a recording in the real rerun web viewer (headless Chromium) and screenshot every page.

    python -m quavmj.experiments.viewer_check [RUN_DIR | FILE.rrd] --out DIR [--timeout S]

Without a recording it records the paper scenario first (``--duration`` seconds, default 20).
It serves the file with ``rerun --serve-web --bind 127.0.0.1``, opens the viewer in the system
Chromium through playwright and drives it through the viewer's own control API (the
``ViewerControlService`` the wasm viewer answers in the page; the page's ``WebHandle`` is made
reachable by a one-line change of the served ``index.html``), never by clicks or keys:

1. *loaded*: the viewer's state lists the recording, its ``sim_time`` timeline reaches the
   recording's own end time (read from the file) and nothing is loading;
2. *paused*: the time cursor is set to that end time without playing (a viewer that follows the
   stream redraws every frame and never looks the same twice);
3. *drawn*: two screenshots in a row are (almost) equal and not blank;
4. every page: a blueprint of its own (the recording's layout with that agent, tab, Controller
   page or overview tab active, ``quavmj.outputs.rerun.recorder.page_blueprints``) is sent to the
   server for the viewer, the viewer's state is read back until the page's views are the visible
   ones, and the page is saved once drawn as ``DIR/<page>.png``.

``DIR/report.json`` holds the load time, each page with what it shows and whether the viewer
showed its views, the viewer's console errors, and on a timeout or failure the stage reached and
why (written whatever happens; the check exits 1 then, 2 when it cannot run, never with a
traceback). It installs nothing: it needs the Debian package ``chromium`` (``/usr/bin/chromium``)
and the Python package ``playwright``, which is told to use that browser and never downloads
one. The page blueprints need the run directory (``timeseries.npz``, ``scenario.toml``): with a
bare ``.rrd`` only the saved layout is captured.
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
from urllib.parse import quote

import numpy as np

__all__ = [
    "ARGS",
    "CHROMIUM",
    "TABS",
    "blank",
    "colourful",
    "decode",
    "end_time_ns",
    "field",
    "layout_tabs",
    "main",
    "missing",
]

CHROMIUM = "/usr/bin/chromium"
TABS = ("Tracking", "Constraints", "Observers", "Triggers", "Barrier", "Controller")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic",
        # the viewer fetches from another loopback port: Chromium's local network access checks
        # blocked that ("Permission was denied for this request to access the loopback address space")
        "--disable-features=LocalNetworkAccessChecks,BlockInsecurePrivateNetworkRequests",
        # a headless page counts as hidden: its timers and frames are throttled, and the viewer
        # reads what arrives only when it paints
        "--disable-renderer-backgrounding", "--disable-background-timer-throttling",
        "--disable-backgrounding-occluded-windows"]
VIEWPORT = {"width": 1600, "height": 1000}
#: The line of the served index.html that makes the viewer's handle; the check keeps a reference.
HANDLE_LINE = "let handle = new wasm_bindgen.WebHandle(options);"
#: ViewerControlRequest / Response fields (rerun's viewer_control.proto, rerun 0.41).
GET_STATE, OPEN_URL, SET_TIME_CURSOR = 3, 4, 6


#: The rerun server of the check under way (ended by the SIGTERM handler too).
_RUNNING: dict = {}


class CheckFailed(Exception):
    """A stage of the check did not finish: the report says which and why."""


def missing() -> str | None:
    """Why the check cannot run here (None: it can)."""
    if not Path(CHROMIUM).is_file():
        return f"no {CHROMIUM} (Debian package chromium)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "no Python package playwright"
    return None


# -- pixels ----------------------------------------------------------------------------------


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


# -- the viewer control messages (protobuf wire format, the few fields used) ------------------


def _varint(v: int) -> bytes:
    out = bytearray()
    v &= (1 << 64) - 1  # int64 as protobuf encodes it
    while True:
        b = v & 0x7F
        v >>= 7
        out.append(b | (0x80 if v else 0))
        if not v:
            return bytes(out)


def field(num: int, value: bytes | str | int) -> bytes:
    """One protobuf field: an int as a varint, bytes/str (a message or a string) length-delimited."""
    if isinstance(value, int):
        return _varint(num << 3) + _varint(value)
    raw = value.encode() if isinstance(value, str) else value
    return _varint(num << 3 | 2) + _varint(len(raw)) + raw


def decode(buf: bytes) -> dict[int, list]:
    """A protobuf message as ``{field: [values]}``: varints as ints, length-delimited fields as
    ``bytes`` (decode them again where the schema says they are messages)."""
    out: dict[int, list] = {}
    i = 0

    def varint() -> int:
        nonlocal i
        v = s = 0
        while True:
            b = buf[i]
            i += 1
            v |= (b & 0x7F) << s
            s += 7
            if b < 0x80:
                return v

    while i < len(buf):
        key = varint()
        num, wire = key >> 3, key & 7
        if wire == 0:
            v: object = varint()
        elif wire == 2:
            n = varint()
            v = bytes(buf[i:i + n])
            i += n
        elif wire == 1:
            v = int.from_bytes(buf[i:i + 8], "little", signed=True)
            i += 8
        elif wire == 5:
            v = int.from_bytes(buf[i:i + 4], "little")
            i += 4
        else:
            raise ValueError(f"protobuf: wire type {wire} not handled")
        out.setdefault(num, []).append(v)
    return out


def _signed(v: int) -> int:
    return v - (1 << 64) if v >= 1 << 63 else v


def viewer_state(raw: bytes) -> dict:
    """GetViewerStateResponse -> ``{"recordings": [{"store_id", "timelines": {name: (lo, hi)},
    "cursor": (timeline, time)}], "views": [(name, origin, visible)], "loading": [status]}``."""
    m = decode(raw)
    recs = []
    for r in m.get(3, []):
        r = decode(r)
        tls = {}
        for tl in r.get(2, []):
            tl = decode(tl)
            name = decode(tl[1][0]).get(1, [b""])[0].decode() if 1 in tl else ""
            rng = decode(tl[3][0]) if 3 in tl else {}
            lo = decode(rng[1][0]).get(1, [0])[0] if 1 in rng else None
            hi = decode(rng[2][0]).get(1, [0])[0] if 2 in rng else None
            tls[name] = (None if lo is None else _signed(lo), None if hi is None else _signed(hi))
        cur = decode(r[3][0]) if 3 in r else {}
        cur_tl = decode(cur[1][0]).get(1, [b""])[0].decode() if 1 in cur else None
        cur_t = _signed(decode(cur[3][0]).get(1, [0])[0]) if 3 in cur else None
        recs.append({"store_id": r.get(1, [b""])[0].decode(), "timelines": tls, "cursor": (cur_tl, cur_t)})
    views = []
    for v in m.get(5, []):
        v = decode(v)
        views.append((v.get(3, [b""])[0].decode(), "/" + v.get(4, [b""])[0].decode().strip("/"),
                      bool(v.get(5, [0])[0])))
    loading = [decode(x).get(2, [b""])[0].decode() for x in m.get(7, [])]
    return {"recordings": recs, "views": views, "loading": loading}


def set_time_cursor(store_id: str, timeline: str, t_ns: int) -> bytes:
    """A ViewerControlRequest moving the cursor, paused (``play`` left out pauses)."""
    req = field(1, store_id) + field(2, field(1, timeline)) + field(3, field(1, int(t_ns)))
    return field(SET_TIME_CURSOR, req)


# -- the recording -----------------------------------------------------------------------------


def end_time_ns(rrd: Path, timeline: str = "sim_time") -> tuple[int, str]:
    """The recording's own last time on ``timeline`` [ns] and its recording id."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    reader = RrdReader(str(rrd))
    end = None
    for c in reader.stream().to_chunks():
        if c.is_static:
            continue
        rb = c.to_record_batch()
        if timeline in rb.schema.names and rb.num_rows:
            v = rb.column(timeline).cast(pa.int64()).to_numpy()
            end = int(v.max()) if end is None else max(end, int(v.max()))
    if end is None:
        raise CheckFailed(f"recording: no data on timeline {timeline!r}")
    (rec, *_) = reader.recordings()
    return end, str(getattr(rec, "recording_id", "") or "")


def layout_tabs(rrd: Path) -> dict:
    """The saved layout's tabs, from the file's blueprint: ``{"agents": [(name, [(tab, [page, ...]),
    ...]), ...], "overview": [view name, ...]}`` (no overview tabs without the network)."""
    import uuid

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


def _recording(arg: str | None, duration: float, work: Path) -> Path:
    """The .rrd to show (recorded first when none is given)."""
    if arg is None:
        import quavmj

        out = work / "paper"
        quavmj.run("paper", overrides={"duration": duration, "output.record": True}, out_dir=out)
        return out / "recording.rrd"
    p = Path(arg)
    return p if p.suffix == ".rrd" else p / "recording.rrd"


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in text).strip("_")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_port(port: int, deadline: float) -> None:
    """Until the server accepts connections (a viewer that finds no server shows its welcome page)."""
    while time.perf_counter() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=1.0):
                return
        except OSError:
            time.sleep(0.5)
    raise CheckFailed(f"rerun server: port {port} not open")


# -- the check ---------------------------------------------------------------------------------


class Viewer:
    """The page and the viewer's control API in it."""

    def __init__(self, page, deadline: float) -> None:
        self.page, self.deadline = page, deadline

    def left(self) -> float:
        return self.deadline - time.perf_counter()

    def state(self) -> dict | None:
        raw = self.page.evaluate("window.__quavmj_viewer ? Array.from(window.__quavmj_viewer.viewer_state()) : null")
        return None if raw is None else viewer_state(bytes(raw))

    def control(self, request: bytes) -> dict[int, list]:
        raw = self.page.evaluate(
            "async (b) => Array.from(await window.__quavmj_viewer.viewer_control(new Uint8Array(b)))", list(request))
        return decode(bytes(raw))

    def screenshot(self) -> bytes:
        return self.page.screenshot(timeout=max(1.0, min(300.0, self.left())) * 1000)

    def until(self, what: str, test, poll: float = 3.0):
        """Poll ``test()`` until it returns something truthy, or fail at the deadline."""
        from playwright.sync_api import Error as PageError

        last_err = None
        while self.left() > 0:
            try:
                got = test()
            except PageError as err:  # while the viewer compiles and loads the page may not answer
                got, last_err = None, err
            if got:
                return got
            if os.environ.get("QUAVMJ_VIEWER_DEBUG"):
                try:
                    print(f"viewer_check: waiting for {what}: {self.state()}"[:600], file=sys.stderr, flush=True)
                except PageError:
                    pass
            time.sleep(min(poll, max(0.1, self.left())))
        extra = f" (last page error: {str(last_err).splitlines()[0][:160]})" if last_err else ""
        raise CheckFailed(f"{what}: not reached by the deadline{extra}")

    def drawn(self, keep: Path | None = None) -> bytes:
        """Two screenshots in a row (almost) equal and not blank (the viewer is paused)."""
        last: list = [None]

        def stable():
            png = self.screenshot()
            if keep is not None:
                keep.write_bytes(png)
            img = _pixels(png)
            ok = (last[0] is not None and not blank(png) and colourful(img) > 0.008
                  and float(np.abs(img - last[0]).mean()) < 1e-3)
            last[0] = img
            return png if ok else None

        return self.until("drawn (two equal screenshots)", stable, poll=2.0)


def _pages(run_dir: Path | None, rrd: Path) -> list[tuple[str, str, object, list[str]]]:
    """``(key, what it shows, blueprint, the names of views it must show)`` of every page."""
    if run_dir is None or not (run_dir / "timeseries.npz").is_file():
        return []
    from quavmj.outputs.rerun.recorder import page_blueprints

    return page_blueprints(run_dir)


def run_check(a, out: Path, report: dict, work: Path) -> None:
    from playwright.sync_api import sync_playwright

    from quavmj.outputs.rerun.viewer import _rerun_exe

    t_start = time.perf_counter()
    deadline = t_start + a.timeout
    report["stage"] = "recording"
    rrd = _recording(a.recording, a.duration, work)
    run_dir = rrd.parent if (rrd.parent / "timeseries.npz").is_file() else None
    report.update(recording=str(rrd), bytes=rrd.stat().st_size)
    end_ns, _ = end_time_ns(rrd)
    report["end_time_s"] = end_ns / 1e9
    report["layout"] = layout_tabs(rrd)
    pages = [p for p in _pages(run_dir, rrd)
             if a.agents is None or not p[0].startswith("agent_") or int(p[0].split("_")[1]) < a.agents]
    report["pages_expected"] = ["default"] + [k for k, *_ in pages]
    web, grpc = _free_port(), _free_port()
    exe = _rerun_exe()
    cmd = ([exe] if exe else [sys.executable, "-m", "rerun"]) + [
        "--serve-web", "--bind", "127.0.0.1", "--web-viewer-port", str(web), "--port", str(grpc)]
    server = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    _RUNNING["server"] = server
    try:
        report["stage"] = "server"
        _wait_port(web, deadline)
        _wait_port(grpc, deadline)
        with sync_playwright() as pw:
            ctx = pw.chromium.launch_persistent_context(str(work / "profile"), executable_path=CHROMIUM, headless=True,
                                                        args=ARGS, viewport=VIEWPORT)
            files = None
            try:
                try:  # Chromium 156 asks before a page fetches from another loopback port; headless, nobody answers
                    ctx.grant_permissions(["local-network-access"])
                except Exception as err:  # noqa: BLE001 — an older playwright or Chromium without it
                    report["permission"] = str(err).splitlines()[0][:200]
                page = ctx.new_page()
                page.on("console", lambda m: m.type == "error" and report["console_errors"].append(m.text[:300]))

                files = _serve_files(work / "served", rrd, web)
                # (no page.route: with one, every request of the page waits on this thread's turn,
                # and the viewer's fetch of the recording never got its data)
                v = Viewer(page, deadline)
                # the file over HTTP: through the server's proxy (rerun --serve-web FILE) the 0.41 web
                # viewer here received nothing (its state listed no recording after 10 min)
                base = f"http://127.0.0.1:{files.server_port}/"
                page.goto(f"{base}?url={quote(base + 'recording.rrd', safe='')}",
                          timeout=max(1.0, v.left()) * 1000)
                _stage(report, "viewer start", t_start)
                v.until("viewer started (its handle in the page)", v.state)
                report["viewer_start_s"] = round(time.perf_counter() - t_start, 1)
                _stage(report, "loading", t_start)

                def loaded():
                    (out / "loading.png").write_bytes(v.screenshot())  # a frame painted, and what it shows
                    st = v.state()
                    for r in (st or {}).get("recordings", []):
                        hi = r["timelines"].get("sim_time", (None, None))[1]
                        if r["store_id"].startswith("Recording:") and hi is not None and hi >= end_ns \
                                and not st["loading"]:
                            return r
                    return None

                rec = v.until(f"loaded (sim_time reaching the recording's end, {end_ns / 1e9:.3f} s)", loaded)
                report["load_s"] = round(time.perf_counter() - t_start, 1)
                report["store_id"] = rec["store_id"]
                _stage(report, "pausing", t_start)
                v.control(set_time_cursor(rec["store_id"], "sim_time", end_ns))
                v.until("paused at the end", lambda: next(
                    (r for r in v.state()["recordings"] if r["store_id"] == rec["store_id"]
                     and r["cursor"] == ("sim_time", end_ns)), None))
                _stage(report, "default page", t_start)
                png = v.drawn(keep=out / "loading.png")
                _save(out, report, "default", "the saved layout as it opens", png, v.state()["views"], [])
                print(f"viewer_check: default at {time.perf_counter() - t_start:.0f} s", file=sys.stderr, flush=True)
                for k, (key, what, bp, must) in enumerate(pages):
                    report["stage"] = f"page {key}"
                    bp.save("quavmj", str(work / "served" / f"page_{k}.rbl"))
                    v.control(field(OPEN_URL, field(1, base + f"page_{k}.rbl")))

                    def shows(must=must):
                        vis = {o for _, o, on in v.state()["views"] if on}
                        return set(must) <= vis

                    v.until(f"page {key} shown (views {must} visible)", shows)
                    v.control(set_time_cursor(rec["store_id"], "sim_time", end_ns))  # still paused at the end
                    png = v.drawn()
                    _save(out, report, key, what, png, v.state()["views"], must)
                    print(f"viewer_check: {key} at {time.perf_counter() - t_start:.0f} s", file=sys.stderr, flush=True)
                report["stage"] = "done"
            finally:
                ctx.close()
                if files is not None:
                    files.shutdown()
    finally:  # the `rerun` script runs the viewer binary as a child: end the whole session
        try:
            os.killpg(server.pid, signal.SIGTERM)
            server.wait(timeout=10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            try:
                os.killpg(server.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def _serve_files(folder: Path, rrd: Path, viewer_port: int):
    """A loopback HTTP server (a thread of this process) for the recording and the page blueprints
    (``recording.rrd``, ``page_<k>.rbl``), which relays every other path to the rerun server's web
    viewer: page and files from one origin. (A fetch from another loopback port waited forever in
    Chromium 156: its local network access check asks first, and headless nobody answers.)"""
    import functools
    import threading
    import urllib.request
    from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer

    folder.mkdir(parents=True, exist_ok=True)
    os.symlink(rrd.resolve(), folder / "recording.rrd")

    class Handler(SimpleHTTPRequestHandler):
        def do_GET(self):
            if (folder / self.path.split("?")[0].lstrip("/")).is_file():
                return super().do_GET()
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{viewer_port}{self.path}", timeout=120) as r:
                    body = r.read()
                    if self.path.split("?")[0] in ("/", "/index.html"):  # keep the viewer's handle on window
                        body = body.replace(HANDLE_LINE.encode(),
                                            HANDLE_LINE.encode() + b" window.__quavmj_viewer = handle;")
                    self.send_response(r.status)
                    for k, v in r.getheaders():
                        if k.lower() not in ("content-length", "transfer-encoding", "connection", "content-encoding"):
                            self.send_header(k, v)
                    self.send_header("Content-Length", str(len(body)))
                    self.end_headers()
                    self.wfile.write(body)
            except Exception:  # noqa: BLE001
                self.send_error(404)

        def log_message(self, *args):
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(Handler, directory=str(folder)))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


def _stage(report: dict, stage: str, t0: float) -> None:
    report["stage"] = stage
    print(f"viewer_check: {stage} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)


def _save(out: Path, report: dict, key: str, what: str, png: bytes, views: list, must: list[str]) -> None:
    (out / f"{key}.png").write_bytes(png)
    visible = sorted({o for _, o, on in views if on})
    report["screenshots"].append({"name": f"{key}.png", "shows": what, "blank": blank(png),
                                  "visible_views": visible, "expected_views": list(must),
                                  "page_shown": set(must) <= set(visible)})
    (out / "report.json").write_text(json.dumps(report, indent=2))  # kept if the check is stopped later


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("recording", nargs="?", help="a run directory or .rrd (default: record the paper scenario)")
    ap.add_argument("--out", required=True, help="directory for the screenshots and report.json")
    ap.add_argument("--duration", type=float, default=20.0, help="seconds of the paper run to record (no RECORDING)")
    ap.add_argument("--timeout", type=float, default=1800.0, help="seconds for the whole check")
    ap.add_argument("--agents", type=int, default=None, help="the pages of the first AGENTS agents only")
    a = ap.parse_args(argv)
    why = missing()
    if why is not None:
        print(f"viewer_check: cannot run: {why} (it installs nothing)", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    report: dict = {"console_errors": [], "screenshots": [], "timeout_s": a.timeout}
    t0 = time.perf_counter()
    code = 0

    def stopped(signum, frame):  # a stopped check (SIGTERM, a timeout's kill) still ends the server and reports
        # (an exception raised here is swallowed by playwright's event loop: measured, the check kept going)
        report["error"] = f"stopped by signal {signum}"
        report["elapsed_s"] = round(time.perf_counter() - t0, 1)
        try:
            (out / "report.json").write_text(json.dumps(report, indent=2))
        finally:
            server = _RUNNING.get("server")
            if server is not None:
                try:
                    os.killpg(server.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
            print(f"viewer_check: stopped at {report.get('stage', '-')} (signal {signum}); report in {out}", flush=True)
            os._exit(1)

    previous = signal.signal(signal.SIGTERM, stopped)
    with tempfile.TemporaryDirectory(prefix="quavmj-viewer-") as tmp:
        try:
            run_check(a, out, report, Path(tmp))
        except KeyboardInterrupt:
            report["error"] = "interrupted"
            code = 1
        except Exception as err:  # noqa: BLE001 — the report says what failed, never a traceback
            report["error"] = f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"[:400]
            code = 1
        finally:
            signal.signal(signal.SIGTERM, previous)
    report["elapsed_s"] = round(time.perf_counter() - t0, 1)
    (out / "report.json").write_text(json.dumps(report, indent=2))
    shots = report["screenshots"]
    bad = [s["name"] for s in shots if s["blank"] or not s["page_shown"]]
    print(f"viewer_check: {len(shots)} of {len(report.get('pages_expected', [])) or '?'} pages in {out} "
          f"({report['elapsed_s']} s; loaded at {report.get('load_s', '-')} s); {len(report['console_errors'])} console "
          f"errors" + (f"; stopped at {report['stage']}: {report['error']}" if "error" in report else ""))
    if bad:
        print(f"viewer_check: blank or not shown: {', '.join(bad)}", file=sys.stderr)
    return 1 if code or bad or len(shots) < len(report.get("pages_expected", [])) else 0


if __name__ == "__main__":
    sys.exit(main())
