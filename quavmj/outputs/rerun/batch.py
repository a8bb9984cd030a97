"""Many entities in one call: an arrow record batch per set of logged rows, and one for the statics.

A ``send_columns`` or ``log`` call costs ~0.3 ms of the SDK's Python (conversions, checks) and a
binding call, whatever it carries; a recording of the paper run has ~130 entities, most of them
logged at the same decimated rows. :class:`Rows` collects the columns of every entity logged at one
set of rows (the index columns built once), :class:`Statics` every static component, and
:func:`send` hands them to rerun with ``send_record_batch`` (rerun splits a batch into one chunk
per entity: the file holds the same chunks as with one ``send_columns`` per entity). The arrays
are built here from numpy, in the datatypes rerun's own conversions produce
(:func:`component`), so the viewer reads them as it reads what ``rr.log`` writes.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from functools import cache

import numpy as np
import pyarrow as pa
import rerun as rr
from numpy.typing import NDArray

__all__ = ["Rows", "Statics", "send", "component", "components", "as_list", "fixed", "packed", "TIME", "STEP"]

TIME, STEP = "sim_time", "step"
_INDEX_NS = pa.duration("ns")


@cache
def _descriptors() -> dict[str, tuple[str, str, pa.DataType]]:
    """component -> (archetype, component type, datatype of one instance), from rerun's own
    conversions (once a process, ~2 ms)."""
    z3, z4 = np.zeros((1, 3)), np.zeros((1, 4))
    strip = [np.zeros((2, 3))]
    batches = [
        *rr.Scalars.columns(scalars=[0.0]),
        *rr.SeriesLines.columns(names=[["a"]], colors=[[0]], widths=[[1.0]], interpolation_mode=["StepAfter"]),
        *rr.SeriesPoints.columns(names=[["a"]], colors=[[0]], markers=["Circle"], marker_sizes=[[1.0]]),
        *rr.Transform3D.columns(translation=z3, quaternion=z4),
        *rr.Arrows3D.columns(vectors=z3),
        *rr.Points3D.columns(positions=z3),
        *rr.Boxes3D.columns(centers=z3, half_sizes=z3),
        *rr.LineStrips3D.columns(strips=strip, colors=[0]),
    ]
    out = {}
    for b in batches:
        d = b.component_descriptor()
        out[d.component] = (d.archetype, d.component_type, b.as_arrow_array().type.value_type)
    return out


def component(name: str) -> tuple[str, str, pa.DataType]:
    """(archetype, component type, instance datatype) of a component, e.g. ``"Scalars:scalars"``."""
    return _descriptors()[name]


def components(arch: rr.AsComponents) -> list[tuple[str, pa.Array, tuple[str, str]]]:
    """An SDK archetype as ``(component, arrow array, (archetype, component type))`` for :meth:`Statics.add`."""
    out = []
    for b in arch.as_component_batches():
        d = b.component_descriptor()
        out.append((d.component, b.as_arrow_array(), (d.archetype, d.component_type)))
    return out


def _field(path: str, name: str, archetype: str, ctype: str, dtype: pa.DataType) -> pa.Field:
    return pa.field(f"{path}:{name}", dtype, metadata={
        b"rerun:kind": b"data", b"rerun:entity_path": path.encode(), b"rerun:archetype": archetype.encode(),
        b"rerun:component": name.encode(), b"rerun:component_type": ctype.encode()})


def as_list(values: pa.Array, lengths: int | NDArray, n: int) -> pa.ListArray:
    """``values`` cut into ``n`` rows of ``lengths`` instances (an int: every row as many)."""
    if np.isscalar(lengths):
        offsets = np.arange(n + 1, dtype=np.int32) * np.int32(lengths)
    else:
        offsets = np.zeros(n + 1, dtype=np.int32)
        np.cumsum(lengths, out=offsets[1:])
    if offsets[-1] != len(values):
        raise ValueError(f"{len(values)} instances do not make {n} rows of {lengths}")
    return pa.ListArray.from_arrays(pa.array(offsets), values)


def fixed(values: NDArray, name: str) -> pa.Array:
    """(R, k) numbers -> R instances of the fixed-size-list component ``name`` (a vector, a quaternion)."""
    dtype = component(name)[2]
    flat = np.ascontiguousarray(values, dtype=np.float32).reshape(-1)
    return pa.FixedSizeListArray.from_arrays(pa.array(flat), type=dtype)


def packed(colors: Sequence) -> NDArray[np.uint32]:
    """RGB(A) 0-255 colours -> rerun's packed 0xRRGGBBAA."""
    c = np.asarray(colors, dtype=np.uint32).reshape(-1, np.shape(colors)[-1])
    if c.shape[1] == 3:
        c = np.concatenate([c, np.full((len(c), 1), 255, np.uint32)], axis=1)
    return (c[:, 0] << 24) | (c[:, 1] << 16) | (c[:, 2] << 8) | c[:, 3]


class Rows:
    """The entities logged at one set of rows: index columns ``sim_time`` (s) and ``step``."""

    def __init__(self, times_s: NDArray, steps: NDArray) -> None:
        self.n = len(steps)
        self._fields = [pa.field(TIME, _INDEX_NS, metadata={b"rerun:kind": b"index", b"rerun:index_name": TIME.encode()}),
                        pa.field(STEP, pa.int64(), metadata={b"rerun:kind": b"index", b"rerun:index_name": STEP.encode()})]
        # as rr.TimeColumn converts seconds
        self._arrays: list[pa.Array] = [pa.array((np.asarray(times_s) * 1e9).astype("timedelta64[ns]"), _INDEX_NS),
                                        pa.array(np.asarray(steps, dtype=np.int64), pa.int64())]

    def add(self, path: str, name: str, values: pa.Array, per_row: int | NDArray = 1) -> None:
        """Component ``name`` of entity ``path``: ``values`` cut into rows of ``per_row`` instances
        (an int: every row as many; an array: each row's count)."""
        archetype, ctype, _ = component(name)
        col = as_list(values, per_row, self.n)
        self._fields.append(_field(path, name, archetype, ctype, col.type))
        self._arrays.append(col)

    def scalars(self, path: str, values: NDArray) -> None:
        """(R, k) numbers -> k series of ``path`` at these rows."""
        v = np.ascontiguousarray(values, dtype=np.float64).reshape(self.n, -1)
        self.add(path, "Scalars:scalars", pa.array(v.reshape(-1)), v.shape[1])

    def batch(self) -> pa.RecordBatch | None:
        """The rows as one Arrow record batch for ``rr.send_record_batch`` (None when nothing was added)."""
        if len(self._arrays) == 2 or not self.n:
            return None
        return pa.RecordBatch.from_arrays(self._arrays, schema=pa.schema(self._fields))


class Statics:
    """Static components of any number of entities, sent as one batch."""

    def __init__(self) -> None:
        self._fields: list[pa.Field] = []
        self._arrays: list[pa.Array] = []

    def add(self, path: str, name: str, values: pa.Array, descriptor: tuple[str, str] | None = None) -> None:
        """All instances ``values`` of component ``name`` of entity ``path``."""
        archetype, ctype = descriptor or component(name)[:2]
        self._fields.append(_field(path, name, archetype, ctype, pa.list_(values.type)))
        self._arrays.append(as_list(values, len(values), 1))

    def archetype(self, path: str, arch: rr.AsComponents) -> None:
        """Every component of an archetype built by the SDK (geometry: a few, once)."""
        for name, values, descriptor in components(arch):
            self.add(path, name, values, descriptor)

    def series_lines(self, path: str, names: list[str], colors: list, widths: list[float] | None, step: bool) -> None:
        """A series' static line style (names, colours, widths; ``step``: drawn as a staircase)."""
        self.add(path, "SeriesLines:names", pa.array(names, pa.utf8()))
        self.add(path, "SeriesLines:colors", pa.array(packed(colors), pa.uint32()))
        if widths is not None:
            self.add(path, "SeriesLines:widths", pa.array(np.asarray(widths, np.float32), pa.float32()))
        if step:
            self.add(path, "SeriesLines:interpolation_mode", _step_after())

    def series_points(self, path: str, names: list[str], colors: list, size: float, marker: str) -> None:
        """A series' static point style (names, colours, marker size and shape)."""
        self.add(path, "SeriesPoints:names", pa.array(names, pa.utf8()))
        self.add(path, "SeriesPoints:colors", pa.array(packed(colors), pa.uint32()))
        self.add(path, "SeriesPoints:marker_sizes", pa.array(np.full(len(names), size, np.float32), pa.float32()))
        self.add(path, "SeriesPoints:markers", pa.concat_arrays([_marker(marker)] * len(names)))

    def batch(self) -> pa.RecordBatch | None:
        """The static components as one record batch of a single row (None when nothing was added)."""
        if not self._arrays:
            return None
        out = pa.RecordBatch.from_arrays(self._arrays, schema=pa.schema(self._fields))
        self._fields, self._arrays = [], []
        return out


@cache
def _step_after() -> pa.Array:
    return rr.components.InterpolationModeBatch([rr.components.InterpolationMode.StepAfter]).as_arrow_array()


@cache
def _marker(name: str) -> pa.Array:
    return rr.components.MarkerShapeBatch([getattr(rr.components.MarkerShape, name)]).as_arrow_array()


def send(rec: rr.RecordingStream, rows: Iterable[Rows], statics: Statics | None = None) -> None:
    """Everything collected, in one call to rerun."""
    chunks = []
    if statics is not None and (b := statics.batch()) is not None:
        chunks += rr.chunk.Chunk.from_record_batch(b, index=None)
    for r in rows:
        if (b := r.batch()) is not None:
            chunks += rr.chunk.Chunk.from_record_batch(b)
    if chunks:
        rr.send_chunks(chunks, recording=rec)
