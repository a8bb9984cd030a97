"""The documentation site in a real browser: built with ``mkdocs build --strict``, served on
127.0.0.1, opened in headless Chromium (Debian's ``chromium``) over the DevTools protocol. The
index must show the navigation, a click on a reference page must land on it, and the search box
must find a word of that page (material's search runs in a web worker on the built index)."""

from __future__ import annotations

import base64
import functools
import http.server
import json
import os
import re
import shutil
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run"]
#: Where the last screenshots are kept for a person to look at (tmp_path is removed by pytest later).
SHOTS = Path(os.environ.get("QUAVMJ_DOCS_SHOTS", "/tmp")) / "quavmj-docs-shots"


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


class _CDP:
    """The few DevTools calls this test needs, over one page's websocket."""

    def __init__(self, ws):
        self.ws = ws
        self.next_id = 0

    def call(self, method: str, **params):
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv(timeout=60))
            if msg.get("id") == self.next_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})

    def js(self, expr: str):
        res = self.call("Runtime.evaluate", expression=expr, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in res:
            raise RuntimeError(f"{expr}: {res['exceptionDetails']}")
        return res["result"].get("value")

    def wait(self, expr: str, timeout: float = 30.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            value = self.js(expr)
            if value:
                return value
            time.sleep(0.2)
        raise AssertionError(f"not true within {timeout} s: {expr}")

    def shot(self, path: Path) -> Path:
        data = self.call("Page.captureScreenshot", format="png")["data"]
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(base64.b64decode(data))
        return path


@pytest.fixture
def site(tmp_path):
    """The strictly built site, served on 127.0.0.1 (a free port) for the test's duration."""
    pytest.importorskip("mkdocs")
    pytest.importorskip("websockets")
    out = tmp_path / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    build = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(out)], cwd=ROOT,
                           capture_output=True, text=True, timeout=600, env=env, check=False)
    assert build.returncode == 0, build.stderr[-3000:]
    handler = functools.partial(_QuietHandler, directory=str(out))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


@pytest.fixture
def browser(tmp_path):
    exe = _chromium()
    if exe is None:
        pytest.skip("no chromium (Debian: apt-get install chromium; .ci/run installs it)")
    profile = tmp_path / "profile"
    proc = subprocess.Popen([exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--remote-debugging-port=0",
                             "--window-size=1280,900", "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    try:
        port, said = None, []
        end = time.monotonic() + 60
        while port is None and time.monotonic() < end:
            line = proc.stderr.readline()
            said.append(line)
            m = re.search(r"DevTools listening on ws://127\.0\.0\.1:(\d+)/", line)
            if m:
                port = int(m.group(1))
            elif not line and proc.poll() is not None:
                break
        assert port is not None, f"chromium did not start its DevTools endpoint: {''.join(said)[-2000:]}"
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=30) as r:
            page = next(t for t in json.load(r) if t["type"] == "page")
        from websockets.sync.client import connect

        with connect(page["webSocketDebuggerUrl"], max_size=None, open_timeout=30) as ws:
            cdp = _CDP(ws)
            cdp.call("Page.enable")
            cdp.call("Runtime.enable")
            yield cdp
    finally:
        proc.stderr.close()
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _goto(cdp: _CDP, url: str) -> None:
    cdp.call("Page.navigate", url=url)
    cdp.wait(f"document.readyState === 'complete' && location.href.startsWith({json.dumps(url)})")


@pytest.mark.slow  # builds the site (~10 s) and starts a browser
def test_the_site_navigates_and_searches_in_chromium(site, browser):
    _goto(browser, site)
    assert browser.js("document.querySelector('h1').textContent.replace('¶', '').trim()") == "quavmj"
    nav = browser.js("[...document.querySelectorAll('nav.md-nav--primary a.md-nav__link')]"
                     ".map(a => a.textContent.trim())")
    for title in ("Getting started", "Architecture", "CLI", "Scenario keys", "Python API", "Performance"):
        assert title in nav, nav
    assert browser.js("document.querySelector('img[src$=\"robustness_headline.png\"]').naturalWidth") > 100
    browser.shot(SHOTS / "index.png")

    # navigation: the primary nav's link to the CLI reference lands on it
    browser.js("[...document.querySelectorAll('nav.md-nav--primary a.md-nav__link')]"
               ".find(a => a.textContent.trim() === 'CLI').click()")
    browser.wait("location.pathname.endsWith('/cli/') && document.readyState === 'complete'")
    assert browser.js("document.querySelector('h1').textContent.replace('¶', '').trim()").startswith("CLI reference")
    assert "usage: quavmj run" in browser.js("document.body.innerText")
    browser.shot(SHOTS / "cli.png")

    # search: a word of the scenario reference, typed into the search box, lists that page
    browser.js("document.querySelector('label.md-header__button[for=\"__search\"]')?.click();"
               "const i = document.querySelector('input.md-search__input'); i.focus(); i.value = 'pathloss';"
               "i.dispatchEvent(new Event('input', {bubbles: true})); i.dispatchEvent(new KeyboardEvent('keyup'));")
    browser.wait("document.querySelectorAll('.md-search-result__item').length > 0", timeout=60)
    hrefs = browser.js("[...document.querySelectorAll('.md-search-result__item a')].map(a => a.getAttribute('href'))")
    assert any("sensing-network/" in h or "scenario/" in h for h in hrefs), hrefs
    browser.shot(SHOTS / "search.png")
