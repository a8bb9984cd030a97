"""The code blocks of the documentation pages, and how tests/docs/test_docs_code.py runs them.

A fenced block is run according to its language, in the order of its page, in one fresh
directory per page:

* ``python``: as a script (``python -c``), from that directory;
* ``sh`` (or ``bash``): with ``bash -e -o pipefail``, the running interpreter's ``bin`` first on
  ``PATH`` (so ``quavmj`` and ``python`` are this installation's);
* ``toml``: parsed (a TOML error fails);
* ``text`` (or no language): output or a listing, never run (a generated ``--help``, a folder tree).

A marker comment on the line just before a block changes that:

* ``<!-- docs: skip (why) -->``: not run; the reason is required (an install, a viewer window,
  a study of minutes, a run of 40 s);
* ``<!-- docs: file NAME -->``: the block is written to ``NAME`` in the page's directory (and a
  Python one is compiled, a TOML one parsed), for the blocks after it to use;
* ``<!-- docs: needs MODULE -->``: run only where ``MODULE`` imports (an optional extra).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"
#: Languages a block may have; "text" is never run.
LANGUAGES = ("python", "sh", "bash", "toml", "text", "")

_FENCE = re.compile(r"^```([\w-]*)[^\n]*\n(.*?)^```[ \t]*$", re.DOTALL | re.MULTILINE)
_MARK = re.compile(r"<!-- docs: (skip \((?P<why>[^)]+)\)|file (?P<file>[\w./-]+)|needs (?P<needs>[\w.]+)) -->\s*$")


@dataclass(frozen=True)
class Block:
    page: str
    line: int  # 1-based line of the opening fence
    lang: str
    code: str
    skip: str | None = None
    file: str | None = None
    needs: str | None = None


def blocks(page: Path) -> list[Block]:
    """Every fenced block of ``page`` with its marker, in order."""
    text = page.read_text(encoding="utf-8")
    out = []
    for m in _FENCE.finditer(text):
        before = text[:m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        mark = _MARK.search(before)
        out.append(Block(str(page.relative_to(DOCS)), text.count("\n", 0, m.start()) + 1, m.group(1), m.group(2),
                         skip=mark and mark.group("why"), file=mark and mark.group("file"),
                         needs=mark and mark.group("needs")))
    return out


def pages() -> list[Path]:
    return sorted(DOCS.rglob("*.md"))
