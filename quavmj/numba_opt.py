"""LLVM -O1 for quavmj's own kernels only: the process's ``NUMBA_OPT`` (and every other numba user's
code) is left as it is.

Why -O1: the step loop's time is MuJoCo's and the arithmetic of small per-agent stages, where -O3
bought nothing measurable (paper run, N = 4 and 64 loops, controller kernel: same speed within noise)
but cost a quarter more of every first compile (the paper run's first start: 60 s -> 45 s). Same
bits: neither level may reorder floating-point arithmetic without fastmath, and the reference runs
are checked bit for bit.

How: numba has no per-function optimisation level, but it reads ``numba.core.config.OPT`` for the
optimisation passes of each compile, and it announces each compile (not a cache load) with a
``numba:compile`` event naming the dispatcher. :func:`install` registers a listener that sets the
level to :data:`OPT_LEVEL` for the compile of a function defined in quavmj (``quavmj.*``, which
includes ``quavmj.controllers``, and the generated step loops ``quavmj_pipeline_*``) and restores the previous level when it ends; a function of anyone
else compiled meanwhile (nested) gets the level it would have had. A ``NUMBA_OPT`` the user set wins.
Importing quavmj does not import numba: the listener is registered when numba is imported (at once
if it already is).

What it does not scope: numba creates its one LLVM target machine (the machine-code generator) at
the level of the process, when its CPU target is first set up; that stays numba's default (3) unless
the user sets ``NUMBA_OPT``. The machine level changes no floating-point result (the reference runs,
compiled cold this way, are bit for bit), and neither the cold compile nor the speed of the controller
kernel measurably (``experiments/numba_opt_timing.py``: the two settings interleaved, within noise).
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import os
import sys

__all__ = ["OPT_LEVEL", "install", "installed", "owns"]

#: The LLVM optimisation level of quavmj's kernels (unless ``NUMBA_OPT`` is set).
OPT_LEVEL = 1
#: Module names of quavmj's functions: its packages, and the step loops quavmj.simulation.pipeline
#: generates (``quavmj_pipeline_<hash>``, the largest compile of a run).
_PREFIXES = ("quavmj.", "quavmj_pipeline_")
_listener = None


def owns(dispatcher) -> bool:
    """Whether a numba dispatcher compiles a function defined in quavmj."""
    module = getattr(getattr(dispatcher, "py_func", None), "__module__", None) or ""
    return module.startswith(_PREFIXES)


def installed() -> bool:
    """Whether :func:`install` has registered the listener in this process."""
    return _listener is not None


def install() -> None:
    """Register the listener now if numba is imported, else right after numba's import."""
    if _listener is not None:
        return
    if "numba" in sys.modules:
        _register()
    elif not any(isinstance(f, _AfterNumba) for f in sys.meta_path):
        sys.meta_path.insert(0, _AfterNumba())


class _AfterNumba(importlib.abc.MetaPathFinder):
    """Finds nothing itself: when ``numba`` is imported, runs :func:`_register` after it loads."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname != "numba":
            return None
        sys.meta_path.remove(self)  # once; and so that the look-up below does not come back here
        spec = importlib.util.find_spec("numba")
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        load = spec.loader.exec_module

        def exec_module(module):
            load(module)
            _register()

        spec.loader.exec_module = exec_module  # this loader instance only (numba's package)
        return spec


def _register() -> None:
    global _listener
    if _listener is not None:
        return
    from numba.core import config, event

    class _QuavmjLevel(event.Listener):
        def __init__(self) -> None:
            self.saved: list = []

        def on_start(self, ev) -> None:
            self.saved.append(config.OPT)  # first: numba calls on_end even when on_start fails
            # A NUMBA_* variable changed since numba's last read (quavmj points NUMBA_CACHE_DIR at
            # its cache after a numba imported first) would make the compiler's own reload reset OPT:
            # read it now, then set the level.
            config.reload_config()
            self.saved[-1] = config.OPT
            outer = self.saved[0]  # the level outside any compile of ours
            if "NUMBA_OPT" not in os.environ and owns(ev.data.get("dispatcher")):
                config.OPT = type(config.OPT)(OPT_LEVEL)
            else:
                config.OPT = outer

        def on_end(self, ev) -> None:
            if self.saved:
                config.OPT = self.saved.pop()

    _listener = _QuavmjLevel()
    event.register("numba:compile", _listener)
