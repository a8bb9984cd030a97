"""Declared bounds of a controller's parameters: ``param(4.0, gt=0)`` in a ``Params`` dataclass.

The testbed checks every declared bound of every controller's ``Params`` when it reads the
scenario (``quavmj.config.tables.controller``), on a scalar or on each entry of a per-agent or
per-axis array, and refuses a value outside them with one line naming the key, the entry and the
bound: a controller need not write the checks itself (it may add its own in ``__post_init__``).
A field written without ``param`` is checked only for its type.
"""

from __future__ import annotations

import dataclasses
from typing import Any

__all__ = ["BOUNDS", "param"]

#: The bound keywords, and the comparison each one means (``value OP bound`` must hold).
BOUNDS = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}


def param(default: Any, *, gt: float | None = None, ge: float | None = None, lt: float | None = None,
          le: float | None = None, unit: str = "", doc: str = "") -> Any:
    """A ``Params`` field with declared bounds (and, for the reader, its unit and meaning)."""
    bounds = {k: v for k, v in (("gt", gt), ("ge", ge), ("lt", lt), ("le", le)) if v is not None}
    meta = {"bounds": bounds, "unit": unit, "doc": doc}
    if isinstance(default, (list, dict, set)):
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)
