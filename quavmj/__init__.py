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

if "NUMBA_CACHE_DIR" not in os.environ:  # see quavmj.cache: keyed on the kernels' sources
    from quavmj.cache import numba_cache_dir

    os.environ["NUMBA_CACHE_DIR"] = str(numba_cache_dir(__version__))
    if "numba" in sys.modules:  # numba read its config already: tell it too
        sys.modules["numba"].config.CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]

# LLVM -O1 for the kernels unless the user chose a level: the step loop's time is MuJoCo's and the
# arithmetic of small per-agent stages, where -O3 bought nothing measurable here (paper run, N = 4
# and 64 loops, controller kernel: same speed within this VM's noise) but cost a quarter more of
# every first compile (the paper run's first start: 60 s -> 45 s). Same bits: neither level may
# reorder floating-point arithmetic without fastmath, and the reference runs are checked bit for bit.
if "NUMBA_OPT" not in os.environ:
    os.environ["NUMBA_OPT"] = "1"
    if "numba" in sys.modules:  # numba read its config already: tell it too (read at each compile)
        numba_config = sys.modules["numba"].config
        numba_config.OPT = numba_config._OptLevel(1)

__all__ = ["__version__", "run", "load_scenario", "Result"]


def __getattr__(name: str):
    # Lazy: the runner imports mujoco, the controllers must not have to.
    if name in ("run", "Result"):
        from quavmj.simulation import runner

        return getattr(runner, name)
    if name == "load_scenario":
        from quavmj.config import scenario

        return scenario.load_scenario
    raise AttributeError(f"module 'quavmj' has no attribute {name!r}")
