"""One compiled loop per pipeline, whatever the scenario: the arrays handed to it are writable.

The compiler types a read-only array apart from a writable one of the same dtype and shape, so a
single read-only input (a frozen scenario's offsets, a drag model's coefficients, a controller's
per-agent gain given as a full array) made a second signature of the whole generated loop and
compiled it again (~20 s). :func:`writable` replaces each read-only array of the loop's arguments
by a copy. A read-only array is only ever read by the loop, so a copy changes nothing it computes;
a writable one is kept as it is (the loop's writes must reach the caller's arrays).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["writable"]


def writable(value: Any) -> Any:
    """``value`` with every read-only array in it (through tuples and NamedTuples) copied."""
    if isinstance(value, np.ndarray):
        return value if value.flags.writeable else value.copy()
    if isinstance(value, tuple):
        items = [writable(v) for v in value]
        if all(a is b for a, b in zip(items, value)):
            return value
        return type(value)(*items) if hasattr(value, "_fields") else tuple(items)
    return value
