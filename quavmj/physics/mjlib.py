"""MuJoCo's C ``mj_step`` as a ctypes function, so a compiled loop can call it.

The compiled loop (``quavmj.simulation.pipeline``) runs controller, actuation and
``mj_step`` inside one numba function: the Python round trip per step (about
3 µs, a quarter of the RK4 step for four quads) disappears. numba calls a
ctypes function passed in as an argument, which keeps the loop cacheable.
The pointers are the raw ``mjModel*`` / ``mjData*`` of the Python bindings'
objects (``MjModel._address``), so both sides work on the same memory.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path

import mujoco

__all__ = ["mj_step_c", "pointers"]


@functools.cache
def mj_step_c() -> ctypes._CFuncPtr:
    """``void mj_step(const mjModel*, mjData*)`` from the libmujoco the bindings load."""
    candidates = sorted(Path(mujoco.__file__).parent.glob("libmujoco.so*")) + sorted(
        Path(mujoco.__file__).parent.glob("libmujoco*.dylib")
    )
    if not candidates:
        raise RuntimeError(f"libmujoco not found next to {mujoco.__file__}")
    fn = ctypes.CDLL(str(candidates[0])).mj_step
    fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    fn.restype = None
    return fn


def pointers(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[int, int]:
    """Raw addresses of the C structs behind the Python objects."""
    return model._address, data._address
