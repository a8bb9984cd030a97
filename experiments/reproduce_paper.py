"""Regenerate the paper's section-4 evidence: ``python experiments/reproduce_paper.py OUT [--errata]``.

A thin wrapper over :func:`quavmj.studies.paper.reproduce.reproduce` (the same as ``quavmj reproduce --out OUT``).
"""

from __future__ import annotations

import sys

from quavmj.cli import main

if __name__ == "__main__":
    args = sys.argv[1:]
    if args and not args[0].startswith("-"):
        args = ["--out", args[0], *args[1:]]
    sys.exit(main(["reproduce", *args]))
