"""Zero-filled arrays for a run's log, allocated without numpy's huge-page hint.

A paper run logs ~100 floats per agent per step: 100 MB for four agents over 40 s, 49 KB of
fresh memory per step at N = 64. numpy asks the kernel for transparent huge pages on every large
allocation (``madvise(MADV_HUGEPAGE)``); where the kernel's THP ``defrag`` setting is ``madvise``
(a common default) a page fault in such a region may stall on direct memory compaction. Measured
on the project's 2-core VM, writing 48 KB rows into never-touched memory, numba loop, median of
fresh processes: ``np.zeros`` 73-100 µs per row, the same rows in memory from a plain anonymous
``mmap`` (no hint, 4 KB pages) 17-18 µs, already-touched memory 6 µs. The log is written once, row
by row, and read once when the files are written, so huge pages buy it nothing.

The memory is still faulted in lazily, inside the loop (the cost stays where it is spent, and a
run that diverges early never touches the rest).
"""

from __future__ import annotations

import errno
import mmap
import sys

import numpy as np
from numpy.typing import DTypeLike

__all__ = ["log_zeros"]

#: Below this size np.zeros is used as is (small arrays come from malloc's pool anyway).
MMAP_MIN_BYTES = 1 << 20


def log_zeros(shape: tuple[int, ...], dtype: DTypeLike = np.float64) -> np.ndarray:
    """``np.zeros(shape, dtype)`` backed by an anonymous mmap on Linux (see the module docstring).

    The array owns its mapping (``arr.base``); it is unmapped when the array and every view of it
    are gone. Pickling and ``np.savez`` see an ordinary array.
    """
    dtype = np.dtype(dtype)
    nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if nbytes < MMAP_MIN_BYTES or not sys.platform.startswith("linux"):
        return np.zeros(shape, dtype)
    try:
        buf = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)  # zero-filled by the kernel
    except OSError as err:  # ENOMEM (ulimit -v, overcommit): what np.zeros raises, so one handler sees both
        if err.errno != errno.ENOMEM:
            raise
        raise MemoryError(f"Unable to allocate {nbytes / 2**30:.3g} GiB for an array with shape {shape}") from None
    return np.frombuffer(buf, dtype=dtype).reshape(shape)
