"""quavmj: a MuJoCo-physics testbed for quadrotor formation control.

Import names a user writes:

* ``quavmj``              the testbed (scene, state, actuation, disturbances, model,
                          scenarios, runner, recording, CLI);
* ``quavmj.controllers``  the MuJoCo-free controller stack;
* ``quavmj.experiments``  scenario files and the paper-reproduction scripts.

This module stays light: it must not import mujoco, so that
``import quavmj.controllers`` pulls in numpy only.
"""

from __future__ import annotations

import hashlib
import os
import sys
import tempfile
from pathlib import Path

__version__ = "0.1.0"


def _numba_cache_dir() -> str:
    """A numba cache directory keyed by the hash of every compiled module's source.

    numba invalidates a cached function only when *its own* file changes; the compiled
    closed loop inlines kernels from a dozen files, so an edit elsewhere would silently run
    stale machine code. Keying the directory on all those sources makes that impossible.
    """
    root = Path(__file__).resolve().parent
    digest = hashlib.sha256(__version__.encode())
    for folder in (root, root / "controllers", root.parent / "controllers"):
        if folder.is_dir():
            for path in sorted(folder.glob("*.py")):
                source = path.read_bytes()
                # every controllers module (kernels and the constants they read); of the testbed,
                # the modules that compile kernels (editing the CLI recompiles nothing)
                if folder.name == "controllers" or b"numba" in source:
                    digest.update(path.name.encode() + source)
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "quavmj"
    try:
        base.mkdir(parents=True, exist_ok=True)
        if not os.access(base, os.W_OK):
            raise OSError
    except OSError:
        base = Path(tempfile.gettempdir()) / "quavmj-cache"
    here = base / f"numba-{digest.hexdigest()[:16]}"
    if here.is_dir():
        os.utime(here)  # mark as used, so that pruning keeps it
    _prune(base, keep_days=7)
    return str(here)


def _prune(base: Path, keep_days: float) -> None:
    """Drop caches of source versions not used for ``keep_days`` (each is tens of MB)."""
    import shutil
    import time

    cutoff = time.time() - keep_days * 86400
    for old in base.glob("numba-*"):
        try:
            if old.stat().st_mtime < cutoff:
                shutil.rmtree(old, ignore_errors=True)
        except OSError:
            pass


# Headless by default (ecosystem.md section 2), and set before anything imports mujoco: both
# mujoco and dm_control pick their GL backend at import, and mujoco's default (GLFW) costs ~40 ms
# of start-up for a window this project never opens. Linux only: elsewhere "egl" is invalid.
if sys.platform.startswith("linux"):
    os.environ.setdefault("MUJOCO_GL", "egl")

if "NUMBA_CACHE_DIR" not in os.environ:
    os.environ["NUMBA_CACHE_DIR"] = _numba_cache_dir()
    if "numba" in sys.modules:  # numba read its config already: tell it too
        sys.modules["numba"].config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]

__all__ = ["__version__", "run", "load_scenario", "Result"]


def __getattr__(name: str):
    # Lazy: the runner imports mujoco, the controllers must not have to.
    if name in ("run", "Result"):
        from quavmj import runner

        return getattr(runner, name)
    if name == "load_scenario":
        from quavmj import scenario

        return scenario.load_scenario
    raise AttributeError(f"module 'quavmj' has no attribute {name!r}")
