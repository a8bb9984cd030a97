"""Every code block of the documentation is run (tests/docs_blocks.py says how, and how a block
is marked not to run): a page whose example no longer works fails here, naming the page and line."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from docs_blocks import DOCS, LANGUAGES, Block, blocks, pages

#: Pages whose blocks take long enough (runs that compile pipeline variants, a sweep's worker) to be slow.
SLOW_PAGES = {"getting-started.md"}
TIMEOUT_S = 900


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env.pop("PYTHONPATH", None)  # the page's directory alone, as a reader's shell has it
    return env


def run_block(b: Block, cwd: Path) -> None:
    where = f"docs/{b.page}:{b.line}"
    if b.file:
        (cwd / b.file).write_text(b.code, encoding="utf-8")
    if b.lang == "toml":
        tomllib.loads(b.code)
        return
    if b.file:
        if b.lang == "python":
            compile(b.code, where, "exec")
        return
    if b.lang == "python":
        cmd = [sys.executable, "-c", b.code]
    elif b.lang in ("sh", "bash"):
        cmd = ["bash", "-e", "-o", "pipefail", "-c", b.code]
    else:
        return
    proc = subprocess.run(cmd, cwd=cwd, env=_env(), capture_output=True, text=True, timeout=TIMEOUT_S, check=False)
    assert proc.returncode == 0, f"{where} exited {proc.returncode}:\n{proc.stdout[-2000:]}\n{proc.stderr[-3000:]}"


def _run_page(name: str, tmp_path: Path) -> None:
    for b in blocks(DOCS / name):
        if b.skip or b.lang in ("text", ""):
            continue
        if b.needs and importlib.util.find_spec(b.needs) is None:
            continue
        run_block(b, tmp_path)


PAGES = [str(p.relative_to(DOCS)) for p in pages()]


@pytest.mark.parametrize("name", [p for p in PAGES if p not in SLOW_PAGES])
def test_the_page_code_runs(name, tmp_path):
    _run_page(name, tmp_path)


@pytest.mark.slow  # runs of several pipeline variants and a sweep's worker process
@pytest.mark.parametrize("name", sorted(SLOW_PAGES))
def test_the_long_page_code_runs(name, tmp_path):
    _run_page(name, tmp_path)


def test_every_block_has_a_known_language_and_a_reason_to_skip():
    bad = [f"docs/{b.page}:{b.line} ({b.lang or 'no language'})" for p in pages() for b in blocks(p)
           if b.lang not in LANGUAGES]
    assert not bad, f"give these blocks a language of {LANGUAGES} (text for output): {bad}"


def test_the_markers_are_read(tmp_path):
    """The conventions themselves: a skip needs a reason, a file block is written, not run."""
    page = DOCS / "getting-started.md"
    got = blocks(page)
    assert any(b.skip for b in got) and any(b.file == "hover_pd.py" for b in got)
    assert all(b.skip.strip() for b in got if b.skip)
    b = next(b for b in got if b.file == "hexagon.toml")
    run_block(b, tmp_path)
    assert tomllib.loads((tmp_path / "hexagon.toml").read_text())["agents"]["n"] == 6
    with pytest.raises(AssertionError, match="exited 3"):
        run_block(Block("x.md", 1, "sh", "exit 3\n"), tmp_path)
