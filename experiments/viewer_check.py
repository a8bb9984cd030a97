"""Open a recording in the real rerun viewer (headless, software Vulkan) and screenshot every page.

    python -m quavmj.experiments.viewer_check [RUN_DIR | FILE.rrd] --out DIR [--timeout S]

Without a recording it records the paper scenario first (``--duration`` seconds, default 20).
It starts rerun's own native viewer with ``--headless`` (rerun 0.41 draws it offscreen, no window
and no display needed) on Mesa's software Vulkan driver *lavapipe*, listening on 127.0.0.1 only,
and drives it through the viewer's control API (``rerun.experimental.ViewerClient``: the
``ViewerControlService``), never by clicks or keys:

1. *loaded*: the viewer's state lists the recording, its ``sim_time`` timeline reaches the
   recording's own end time (read from the file) and nothing is loading;
2. *paused*: the time cursor is set to that end time, play state paused (a viewer that follows
   the stream redraws every frame and never looks the same twice);
3. *drawn*: two screenshots in a row (the viewer's own, ``take_screenshot``) are (almost) equal
   and not blank;
4. every page: a blueprint of its own, the viewer's blueprint of the recording (as it read it from
   the file) with that page's tabs active and playback paused (:func:`page_blueprints_json`), is
   set in the viewer, the viewer's state is read back until the page's views are the visible
   ones, and the page is saved once drawn as ``DIR/<page>.png``. With the run directory
   (``timeseries.npz``, ``scenario.toml``) each page's views are also checked against the Python
   blueprint of that page (``quavmj.outputs.rerun.pages.page_blueprints``).

``DIR/report.json`` holds the load time, each page with what it shows and whether the viewer
showed its views, the viewer's own warnings and errors, and on a timeout or failure the stage
reached and why (written whatever happens: on the check's own deadline ``--timeout``, on a
failure, on SIGTERM; the check exits 1 then, 2 when it cannot run, never with a traceback). It
installs nothing: it needs the Debian package ``mesa-vulkan-drivers`` (lavapipe) and rerun-sdk's
``rerun`` binary, and says which is missing otherwise.
"""

from __future__ import annotations

import argparse
import copy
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

__all__ = [
    "LAVAPIPE",
    "TABS",
    "blank",
    "colourful",
    "end_time_ns",
    "layout_tabs",
    "main",
    "missing",
    "page_blueprints_json",
    "visible_origins",
]

#: Mesa's software Vulkan driver (Debian's mesa-vulkan-drivers): the viewer's GPU on a machine without one.
LAVAPIPE = "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json"
TABS = ("Tracking", "Constraints", "Observers", "Triggers", "Barrier", "Controller")
WINDOW = "1600x1000"
#: Seconds between polls of the viewer's state.
POLL_S = 1.0

#: The viewer process of the check under way (ended by the SIGTERM handler too).
_RUNNING: dict = {}


class CheckFailed(Exception):
    """A stage of the check did not finish: the report says which and why."""


def _rerun_binary() -> str | None:
    """rerun-sdk's viewer binary (the ``rerun`` script runs it as a child)."""
    try:
        import rerun_cli
    except ImportError:
        return None
    exe = Path(rerun_cli.__file__).parent / "rerun"
    return str(exe) if exe.is_file() else None


def missing() -> str | None:
    """Why the check cannot run here (None: it can)."""
    if _rerun_binary() is None:
        return "no rerun viewer binary (rerun-sdk's rerun_cli)"
    if not os.environ.get("VK_ICD_FILENAMES") and not Path(LAVAPIPE).is_file():
        return f"no Vulkan driver: no {LAVAPIPE} (Debian package mesa-vulkan-drivers)"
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


# -- the pages, as blueprints in the viewer's own JSON form ------------------------------------


def _node(bp: dict, ref: str) -> dict:
    return bp.get("/" + ref.strip("/"), {})


def _container(bp: dict, ref: str) -> dict:
    return _node(bp, ref).get("ContainerBlueprint", {})


def _contents(c: dict) -> list[str]:
    """A container's contents (the viewer's JSON gives a one-element list as the bare string)."""
    kids = c.get("contents", [])
    return [kids] if isinstance(kids, str) else list(kids)


def _root(bp: dict) -> str:
    root = bp["/viewport"]["ViewportBlueprint"]["root_container"]
    return root if root.startswith("container/") else "container/" + root


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in str(text)).strip("_")


def visible_origins(bp: dict) -> list[str]:
    """The origins of the views a blueprint (the viewer's JSON form) shows: every Tabs container
    shows its ``active_tab`` only (its first child without one)."""
    out: list[str] = []

    def walk(ref: str) -> None:
        if ref.startswith("view/"):
            out.append("/" + _node(bp, ref).get("ViewBlueprint", {}).get("space_origin", "").strip("/"))
            return
        c = _container(bp, ref)
        kids = _contents(c)
        if c.get("container_kind") == "Tabs" and kids:
            kids = [c["active_tab"]] if c.get("active_tab") in kids else kids[:1]
        for k in kids:
            walk(k)

    walk(_root(bp))
    return out


def page_blueprints_json(bp: dict) -> list[tuple[str, str, dict]]:
    """``(key, what it shows, blueprint)`` for every page of a recording's blueprint (the viewer's
    JSON form, ``ViewerClient.get_blueprint``): each agent's every tab and Controller page, each
    overview tab; each blueprint the given one with that page's tabs active and playback paused.
    Keys as ``quavmj.outputs.rerun.pages.page_blueprints`` names them."""
    agents_tabs = overview = None
    for path, node in bp.items():
        c = node.get("ContainerBlueprint", {})
        kids = _contents(c)
        if c.get("container_kind") != "Tabs" or not kids:
            continue
        if all(_container(bp, k).get("container_kind") == "Tabs" for k in kids):
            agents_tabs = path.strip("/")
        elif all(k.startswith("view/") for k in kids):
            overview = path.strip("/")

    def page(active: dict[str, str]) -> dict:
        out = copy.deepcopy(bp)
        for ref, tab in active.items():
            out["/" + ref]["ContainerBlueprint"]["active_tab"] = tab
        out.setdefault("/time_panel", {}).setdefault("TimePanelBlueprint", {})["play_state"] = "Paused"
        return out

    pages = []
    if agents_tabs is not None:
        for i, agent in enumerate(_contents(_container(bp, agents_tabs))):
            for tab in _contents(_container(bp, agent)):
                tc = _container(bp, tab)
                name = tc.get("display_name", tab)
                subs = _contents(tc) if tc.get("container_kind") == "Tabs" else [None]
                for sub in subs:
                    active = {agents_tabs: agent, agent.strip("/"): tab}
                    key, what = f"agent_{i}_{_slug(name)}", f"agent {i} / {name}"
                    if sub is not None:
                        active[tab.strip("/")] = sub
                        sub_name = _container(bp, sub).get("display_name", sub)
                        key, what = f"{key}_{_slug(sub_name)}", f"{what} / page {sub_name}"
                    pages.append((key, what, page(active)))
    if overview is not None:
        for k, view in enumerate(_contents(_container(bp, overview))):
            name = _node(bp, view).get("ViewBlueprint", {}).get("display_name", view)
            pages.append((f"overview_{k}", f"overview / {name}", page({overview: view})))
    return pages


def _recording(arg: str | None, duration: float, work: Path) -> Path:
    """The .rrd to show (recorded first when none is given)."""
    if arg is None:
        import quavmj

        out = work / "paper"
        quavmj.run("paper", overrides={"duration": duration, "output.record": True}, out_dir=out)
        return out / "recording.rrd"
    p = Path(arg)
    return p if p.suffix == ".rrd" else p / "recording.rrd"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


# -- the check ---------------------------------------------------------------------------------


class Viewer:
    """The headless viewer's control API, with the check's deadline."""

    def __init__(self, url: str, deadline: float) -> None:
        self.url, self.deadline, self.client = url, deadline, None

    def left(self) -> float:
        return self.deadline - time.perf_counter()

    def until(self, what: str, test, poll: float = POLL_S):
        """Poll ``test()`` until it returns something truthy, or fail at the deadline (each viewer
        call answers within 15 s, so the deadline holds to that)."""
        last_err = None
        while self.left() > 0:
            try:
                if self.client is None:
                    from rerun.experimental import ViewerClient

                    self.client = ViewerClient(self.url)
                got = test()
            except CheckFailed:
                raise
            except Exception as err:  # noqa: BLE001 — not listening yet, or busy: asked again
                got, last_err = None, err
            if got:
                return got
            time.sleep(min(poll, max(0.05, self.left())))
        extra = f" (last viewer error: {str(last_err).splitlines()[0][:160]})" if last_err else ""
        raise CheckFailed(f"{what}: not reached by the deadline{extra}")

    def drawn(self, stats: dict) -> bytes:
        """Two screenshots in a row (almost) equal and not blank (the viewer is paused). A
        screenshot the viewer did not paint within the client's 15 s (a busy machine: measured,
        9-15 s a screenshot of the 40 s paper run at load 12-16) is asked for again; ``stats``
        counts the screenshots, those lost and the last difference."""
        last: list = [None]
        stats.update(screenshots=0, lost=0, last_difference=None)

        def stable():
            stats["screenshots"] += 1
            try:
                png = self.client.take_screenshot()
            except Exception:
                stats["lost"] += 1
                raise
            img = _pixels(png)
            diff = float(np.abs(img - last[0]).mean()) if last[0] is not None and last[0].shape == img.shape else None
            stats["last_difference"] = diff
            last[0] = img
            return png if diff is not None and diff < 1e-3 and not blank(png) and colourful(img) > 0.008 else None

        return self.until("drawn (two equal screenshots)", stable, poll=0.05)


def _expected_pages(run_dir: Path | None) -> dict[str, list[str]] | None:
    """Each page's views from the Python blueprints (None without the run directory)."""
    if run_dir is None or not (run_dir / "timeseries.npz").is_file():
        return None
    from quavmj.outputs.rerun.pages import page_blueprints

    return {key: list(vis) for key, _, _, vis in page_blueprints(run_dir)}


def run_check(a, out: Path, report: dict, work: Path) -> None:
    t_start = time.perf_counter()
    deadline = t_start + a.timeout
    report["stage"] = "recording"
    rrd = _recording(a.recording, a.duration, work)
    run_dir = rrd.parent if (rrd.parent / "timeseries.npz").is_file() else None
    report.update(recording=str(rrd), bytes=rrd.stat().st_size)
    end_ns, _ = end_time_ns(rrd)
    report["end_time_s"] = end_ns / 1e9
    report["layout"] = layout_tabs(rrd)
    expected = _expected_pages(run_dir)
    port = _free_port()
    env = dict(os.environ, XDG_RUNTIME_DIR=str(work))
    if not env.get("VK_ICD_FILENAMES") and Path(LAVAPIPE).is_file():
        env["VK_ICD_FILENAMES"] = LAVAPIPE
    cmd = [_rerun_binary(), "--headless", "--renderer", "vulkan", "--window-size", WINDOW, "--bind", "127.0.0.1",
           "--port", str(port), "--hide-welcome-screen"]
    log = open(work / "viewer.log", "wb")  # noqa: SIM115 — closed with the viewer
    server = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    _RUNNING["server"] = server
    v = Viewer(f"rerun+http://127.0.0.1:{port}/proxy", deadline)
    try:
        _stage(report, "viewer start", t_start)

        def started():
            if server.poll() is not None:
                tail = (work / "viewer.log").read_text(errors="replace").strip().splitlines()[-3:]
                raise CheckFailed(f"the viewer exited ({server.returncode}): {' | '.join(tail)[:300]}")
            st = v.client.get_state()
            report["viewer_version"] = st.viewer_version
            return True

        v.until("viewer started (answering on its port)", started)
        report["viewer_start_s"] = round(time.perf_counter() - t_start, 1)
        _stage(report, "loading", t_start)
        v.client.open(str(rrd.resolve()))

        def loaded():
            st = v.client.get_state()
            for r in st.recordings:
                hi = {t.name: t.end for t in r.timelines}.get("sim_time")
                if r.store_id.startswith("Recording:") and hi is not None and hi >= end_ns and not st.loading:
                    return r
            return None

        rec = v.until(f"loaded (sim_time reaching the recording's end, {end_ns / 1e9:.3f} s)", loaded)
        report["load_s"] = round(time.perf_counter() - t_start, 1)
        report["store_id"] = rec.store_id
        _stage(report, "pausing", t_start)

        def pause():
            v.client.set_time("sim_time", duration=np.timedelta64(end_ns, "ns"), play_state="paused",
                              recording=rec.store_id)
            return True

        def at_end():
            r = next((r for r in v.client.get_state().recordings if r.store_id == rec.store_id), None)
            return r is not None and (r.current_timeline, r.current_time) == ("sim_time", end_ns)

        v.until("paused at the end", pause)
        v.until("paused at the end (cursor read back)", at_end)
        _stage(report, "default page", t_start)
        shots: dict = {}
        report["drawing"] = shots
        png = v.drawn(shots)
        base = v.until("the recording's blueprint", lambda: v.client.get_blueprint(store_id=rec.store_id)).blueprint
        previous = [_pixels(png)]
        _save(out, report, "default", "the saved layout as it opens", png, v.client.get_state().views,
              None, sorted(set(visible_origins(base))), previous, shots)
        pages = page_blueprints_json(base)
        if a.agents is not None:
            pages = [p for p in pages if not p[0].startswith("agent_") or int(p[0].split("_")[1]) < a.agents]
        report["pages_expected"] = ["default"] + [k for k, *_ in pages]
        if expected is not None:
            report["pages_missing_in_viewer"] = sorted(set(expected) - {k for k, *_ in page_blueprints_json(base)})
        for key, what, bp in pages:
            report["stage"] = f"page {key}"
            must = sorted(set(visible_origins(bp)))
            if expected is not None and key in expected and sorted(set(expected[key])) != must:
                raise CheckFailed(f"page {key}: the viewer's blueprint shows {must}, the Python one {sorted(set(expected[key]))}")
            v.until(f"page {key} set", lambda bp=bp: v.client.set_blueprint(bp, store_id=rec.store_id))

            def shows(must=must):  # the viewer's state marks every view visible, tabbed away or not:
                # its blueprint read back says which tabs are active, so which views it draws
                now = v.client.get_blueprint(store_id=rec.store_id).blueprint
                return sorted(set(visible_origins(now)))

            shown = v.until(f"page {key} shown (views {must} in the viewer's blueprint)",
                            lambda: shows() == must and must)
            v.until("paused at the end", pause)
            png = v.drawn(shots)
            _save(out, report, key, what, png, v.client.get_state().views, must, shown, previous, shots)
            print(f"viewer_check: {key} at {time.perf_counter() - t_start:.0f} s", file=sys.stderr, flush=True)
        report["viewer_log"] = _viewer_warnings(v)
        report["stage"] = "done"
    finally:
        if "viewer_log" not in report and v.client is not None:
            try:
                report["viewer_log"] = _viewer_warnings(v)
            except Exception:  # noqa: BLE001 — the viewer may be gone
                pass
        _end(server)
        log.close()


def _viewer_warnings(v: Viewer) -> list[str]:
    """The viewer's own warnings and errors (its log buffer)."""
    return [f"{e.level} {e.target}: {e.message}"[:300] for e in v.client.get_logs()
            if e.level.upper() in ("WARN", "WARNING", "ERROR")][-40:]


def _end(server: subprocess.Popen) -> None:
    """End the viewer's whole session (SIGTERM, SIGKILL after 10 s)."""
    try:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=10)
    except (ProcessLookupError, subprocess.TimeoutExpired):
        try:
            os.killpg(server.pid, signal.SIGKILL)
            server.wait(timeout=10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            pass


def _stage(report: dict, stage: str, t0: float) -> None:
    report["stage"] = stage
    print(f"viewer_check: {stage} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)


def _save(out: Path, report: dict, key: str, what: str, png: bytes, views: list, must: list[str] | None,
          shown: list[str], previous: list, shots: dict) -> None:
    """Keep a page's screenshot and its entry: the views its blueprint shows (as the viewer read it
    back), whether those are the page's, how much it differs from the page before, and what the
    shown views reported as errors."""
    (out / f"{key}.png").write_bytes(png)
    img = _pixels(png)
    changed = float(np.abs(img - previous[0]).mean()) if previous[0].shape == img.shape else 1.0
    previous[0] = img
    report["screenshots"].append({"name": f"{key}.png", "shows": what, "blank": blank(png),
                                  "shown_views": shown, "expected_views": must,
                                  "page_shown": must is None or must == shown,
                                  "change_from_previous": round(changed, 4),
                                  "screenshots_taken": shots.get("screenshots"), "screenshots_lost": shots.get("lost"),
                                  "view_errors": sorted({f"{vw.origin}: {r.summary}" for vw in views
                                                         if vw.origin in shown for r in vw.reports
                                                         if r.severity == "error"})})
    _write(out, report)  # kept if the check is stopped later


def _write(out: Path, report: dict) -> None:
    tmp = out / ".report.json.tmp"
    tmp.write_text(json.dumps(report, indent=2))
    os.replace(tmp, out / "report.json")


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
    report: dict = {"screenshots": [], "timeout_s": a.timeout}
    t0 = time.perf_counter()
    code = 0

    def stopped(signum, frame):  # a stopped check (SIGTERM, a timeout's kill) still ends the viewer and reports
        report["error"] = f"stopped by signal {signum}"
        report["elapsed_s"] = round(time.perf_counter() - t0, 1)
        try:
            _write(out, report)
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
    _write(out, report)
    shots = report["screenshots"]
    bad = [s["name"] for s in shots if s["blank"] or not s["page_shown"]]
    print(f"viewer_check: {len(shots)} of {len(report.get('pages_expected', [])) or '?'} pages in {out} "
          f"({report['elapsed_s']} s; loaded at {report.get('load_s', '-')} s)"
          + (f"; stopped at {report['stage']}: {report['error']}" if "error" in report else ""))
    if bad:
        print(f"viewer_check: blank or not shown: {', '.join(bad)}", file=sys.stderr)
    return 1 if code or bad or len(shots) < len(report.get("pages_expected", [])) else 0


if __name__ == "__main__":
    sys.exit(main())
