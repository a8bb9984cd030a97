"""``quavmj cache``: the compiled-kernel cache; ``--prune`` removes unused versions."""

from __future__ import annotations

import os
import time
from pathlib import Path

from quavmj.cache import KEEP_DAYS, cache_root, prune


def _size(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def add_cli(parser) -> None:
    """Arguments of ``quavmj cache`` (registered by :mod:`quavmj.cli.entry`)."""
    parser.add_argument("--prune", action="store_true",
                        help=f"remove compiled kernels of source versions unused for {KEEP_DAYS:g} days")
    parser.set_defaults(func=_cli)


def _cli(args) -> int:
    root = cache_root()
    if args.prune:
        removed = prune()
        print(f"removed {len(removed)} folder(s) from {root}")
        for path in removed:
            print(f"  {path.name}")
        return 0
    current = Path(os.environ.get("NUMBA_CACHE_DIR", ""))
    print(f"{root} (this version: {current.name})")
    for path in sorted(root.glob("numba-*")):
        age = (time.time() - path.stat().st_mtime) / 86400
        mark = "*" if path.resolve() == current.resolve() else " "
        print(f" {mark} {path.name}  {_size(path) / 1e6:7.1f} MB  last used {age:5.1f} days ago")
    return 0


