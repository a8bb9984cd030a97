"""Where the export reads the run from, a window of rows at a time.

Either the arrays of a run still in memory (:class:`ArraySource`: slices of the log, no copy), or
a run directory's ``timeseries.npz`` read member by member in order (:class:`NpzSource`: each member
is read sequentially from the zip, so a window costs its own rows and the run is never loaded whole).
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

__all__ = ["ArraySource", "NpzSource"]


class ArraySource:
    """Arrays by name (``Result.series`` and ``Result.events``)."""

    def __init__(self, arrays: dict[str, np.ndarray]):
        self.arrays = arrays

    def keys(self) -> set[str]:
        """The names of the arrays there are."""
        return set(self.arrays)

    def shape(self, key: str) -> tuple[int, ...]:
        """The shape of array ``key``."""
        return tuple(self.arrays[key].shape)

    def rows(self, key: str, r0: int, r1: int) -> np.ndarray:
        """Rows ``[r0, r1)`` of array ``key``: a view, no copy."""
        return self.arrays[key][r0:r1]

    def whole(self, key: str) -> np.ndarray:
        """Array ``key`` whole (the small arrays read once: the links' endpoints)."""
        return self.arrays[key]

    def close(self) -> None:
        """Nothing to release: the arrays belong to the caller."""
        pass


def _header(fh, name: str) -> tuple[tuple[int, ...], bool, np.dtype]:
    """An ``.npy`` header (format 1.0 or 2.0, what ``np.save`` writes): shape, Fortran order, dtype."""
    version = np.lib.format.read_magic(fh)
    if version == (1, 0):
        return np.lib.format.read_array_header_1_0(fh)
    if version == (2, 0):
        return np.lib.format.read_array_header_2_0(fh)
    raise ValueError(f"{name}: .npy format {version[0]}.{version[1]} is not read row by row")


class _Member:
    """One ``.npy`` member of a zip read forwards, rows at a time."""

    def __init__(self, zf: zipfile.ZipFile, name: str):
        self.fh = zf.open(name)
        shape, fortran, dtype = _header(self.fh, name)
        if fortran and len(shape) > 1:
            raise ValueError(f"{name}: Fortran-ordered arrays are not read row by row")
        self.shape, self.dtype = tuple(shape), np.dtype(dtype)
        self.row_items = int(np.prod(shape[1:], dtype=np.int64)) if shape else 1
        self.next = 0

    def rows(self, r0: int, r1: int) -> np.ndarray:
        if r0 != self.next:  # the export reads forwards; anything else is a bug of the caller
            raise ValueError(f"rows {r0}:{r1} asked after row {self.next}")
        n = max(0, min(r1, self.shape[0]) - r0)
        raw = self.fh.read(n * self.row_items * self.dtype.itemsize)
        self.next = r0 + n
        return np.frombuffer(raw, self.dtype).reshape((n, *self.shape[1:]))


class NpzSource:
    """``timeseries.npz`` of a run directory, each member streamed forwards."""

    def __init__(self, path: str | Path):
        self.zf = zipfile.ZipFile(path)
        self.names = {n[:-4]: n for n in self.zf.namelist() if n.endswith(".npy")}
        self.members: dict[str, _Member] = {}
        self._shapes: dict[str, tuple[int, ...]] = {}

    def keys(self) -> set[str]:
        """The names of the npz members (without ``.npy``)."""
        return set(self.names)

    def _member(self, key: str) -> _Member:
        if key not in self.members:
            self.members[key] = _Member(self.zf, self.names[key])
        return self.members[key]

    def shape(self, key: str) -> tuple[int, ...]:
        """The shape of member ``key``, from its ``.npy`` header (the data is not read)."""
        if key not in self._shapes:
            with self.zf.open(self.names[key]) as fh:
                self._shapes[key] = tuple(_header(fh, self.names[key])[0])
        return self._shapes[key]

    def rows(self, key: str, r0: int, r1: int) -> np.ndarray:
        """Rows ``[r0, r1)`` of member ``key``, read on from where the last call stopped (forwards only)."""
        return self._member(key).rows(r0, r1)

    def whole(self, key: str) -> np.ndarray:
        """Member ``key`` read whole (the small arrays read once: the links' endpoints)."""
        with self.zf.open(self.names[key]) as fh:
            return np.lib.format.read_array(fh, allow_pickle=False)

    def close(self) -> None:
        """Close the open members and the zip."""
        for m in self.members.values():
            m.fh.close()
        self.zf.close()
