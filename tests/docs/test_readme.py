"""The README is a front page a newcomer reads in five minutes: short, no development log, no
internal issue numbers, its two set-up commands the ones CI runs, and its Python example runs."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text(encoding="utf-8")
#: Phrases of a development log, which mean nothing to a reader.
LOG_PHRASES = ("this stop", "the stop before", "the stop after", "last stop", "today's machine", "this vm")


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", README, flags=re.DOTALL | re.MULTILINE)


def test_the_readme_is_short():
    assert len(README) <= 10_000, len(README)


def test_no_development_log_and_no_internal_issue_numbers():
    low = README.lower()
    assert not [p for p in LOG_PHRASES if p in low]
    assert not re.search(r"\bissues? #?\d+|#\d+\b", README)


def test_two_set_up_commands_and_ci_runs_the_test_command_verbatim():
    cmds = [b.strip() for b in _blocks("sh")]
    assert len(cmds) == 2, cmds
    assert "pip install ." in cmds[0] and "quavmj run paper" in cmds[0]
    assert "pytest" in cmds[1]
    assert cmds[1] in (ROOT / ".ci" / "run").read_text()


def test_the_headline_figure_and_the_citation_exist():
    assert "docs/robustness_headline.png" in README and (ROOT / "docs" / "robustness_headline.png").is_file()
    assert (ROOT / "CITATION.cff").is_file() and "CITATION.cff" in README
    assert (ROOT / "LICENSE").is_file()


def test_the_python_example_runs_from_the_repository_root():
    """As a reader pastes it, from the checkout's root (where ./quavmj is the source folder)."""
    (code,) = _blocks("python")
    assert len(code.strip().splitlines()) <= 5
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.startswith("ok (200, 4, 3) "), proc.stdout
