"""quavmj: a MuJoCo-physics testbed for quadrotor formation control.

What a script writes (``from quavmj import ...``; each is in :data:`__all__`):

* :func:`run` (one run; returns a :class:`Result`), :func:`load_scenario` (a scenario name, TOML file
  or table, with overrides, checked; returns a :class:`Scenario`);
* :func:`sweep` and :func:`study` (many runs: a sweep's tables, a robustness study's atlas);
* :class:`Controller`, the protocol a controller of your own implements (``quavmj.controllers.interface``);
* :mod:`errors`, whose ``QuavmjError`` is the base of every exception quavmj raises.

Subpackages: ``quavmj.controllers`` (the MuJoCo-free controller stack), ``quavmj.experiments``
(scenario files and the paper-reproduction scripts), ``quavmj.envs`` (gymnasium/PettingZoo).

This module stays light: it imports neither numpy, numba nor mujoco (the names above are imported on
first access), so that ``import quavmj.controllers`` pulls in numpy only. What importing it sets in the
process: ``MUJOCO_GL=egl`` on Linux unless set (headless rendering), ``NUMBA_CACHE_DIR`` unless set
(quavmj.cache), and, for the compiles of quavmj's own functions only, LLVM -O1 (quavmj.numba_opt);
``NUMBA_OPT`` and other numba code are left alone.
"""

from __future__ import annotations

import importlib
import os
import sys

__version__ = "0.1.0"


def _source_tree_top() -> str | None:
    """The checkout's top level when this package is imported from its source folder, else None.

    The repository keeps ``controllers/``, ``experiments/`` and ``assets/`` beside ``quavmj/``;
    an install maps them into this package (pyproject's ``package-dir``). Imported from a checkout
    instead, e.g. by Python started in the repository's root, where ``./quavmj`` comes first on
    ``sys.path`` and shadows any install, ``quavmj.controllers`` would not exist. Extending
    ``__path__`` with the top level finds each of them where the install would (the same folders,
    the same import names), and only in a checkout: an installed copy has no ``pyproject.toml``
    naming this project beside it.
    """
    top = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        with open(os.path.join(top, "pyproject.toml"), encoding="utf-8") as fh:
            ours = 'name = "quavmj"' in fh.read()
    except OSError:
        return None
    mapped = ("controllers", "experiments", "assets")
    if ours and all(os.path.isfile(os.path.join(top, d, "__init__.py")) for d in mapped):
        return top
    return None


_top = _source_tree_top()
if _top is not None and _top not in __path__:
    __path__.append(_top)  # after quavmj/ itself: a name in quavmj/ always wins
del _top


# Headless by default, and set before anything imports mujoco: both
# mujoco and dm_control pick their GL backend at import, and mujoco's default (GLFW) costs ~40 ms
# of start-up for a window this project never opens. Linux only: elsewhere "egl" is invalid.
if sys.platform.startswith("linux"):
    os.environ.setdefault("MUJOCO_GL", "egl")

# See quavmj.cache: a folder keyed on the kernels' sources when NUMBA_CACHE_DIR is unset or empty,
# the user's folder when it is set and private, else a private temporary one (with a warning).
from quavmj.cache import numba_cache_env as _numba_cache_env

_chosen = str(_numba_cache_env(__version__))
if _chosen != os.environ.get("NUMBA_CACHE_DIR"):
    os.environ["NUMBA_CACHE_DIR"] = _chosen
    if "numba" in sys.modules:  # numba read its config already: tell it too
        sys.modules["numba"].config.CACHE_DIR = _chosen
del _chosen, _numba_cache_env

# LLVM -O1 for quavmj's own kernels only (quavmj.numba_opt), never through NUMBA_OPT: the level of
# any other numba code in the process is numba's or the user's. numba itself is not imported here.
from quavmj import numba_opt  # noqa: E402

numba_opt.install()

from quavmj import errors  # noqa: E402  (it imports nothing)

__all__ = ["__version__", "Scenario", "load_scenario", "run", "Result", "sweep", "study", "Controller", "errors"]

#: name -> module it is defined in, imported on first access (the runner imports mujoco and numba).
_LAZY = {
    "Scenario": "quavmj.config.scenario",
    "load_scenario": "quavmj.config.scenario",
    "run": "quavmj.simulation.runner",
    "Result": "quavmj.simulation.result",
    "sweep": "quavmj.studies.sweep.runner",
    "study": "quavmj.studies.robustness",
    "Controller": "quavmj.controllers.interface",
}


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'quavmj' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
