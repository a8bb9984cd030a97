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

# LLVM -O1 for quavmj's own kernels only (quavmj.numba_opt), never through NUMBA_OPT: the level of
# any other numba code in the process is numba's or the user's. numba itself is not imported here.
from quavmj import numba_opt  # noqa: E402

numba_opt.install()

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
