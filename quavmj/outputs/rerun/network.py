"""The network half of a recording's window (runs with ``network.enabled``): the neighbour links.

From the neighbour stage's per-link arrays (``quavmj.simulation.stages.neighbour``): ``link_from``
and ``link_to`` (E,) name each directed link j -> i, and ``link_sent``, ``link_delivered``,
``link_dropped`` (T, E) are its cumulative packet counts at the logged rows. Cumulative counts
survive any decimation: the recent delivery ratio is the delivered over the sent packets of the
last :data:`RATIO_WINDOW_S`, and a loss is a row where ``link_dropped`` grows.

* ``world/links``: one line per link between the two agents, coloured by its recent delivery
  ratio (green 1, red 0, grey: nothing sent in the window), at the decimated rows;
* ``plots/network/delivery``: that ratio per link;
* ``plots/network/losses/link_e``: a marker at y = e for every packet link e lost (lost, out of
  range, over capacity) at its physics step, from the run's every-step ``link_lost``; without it
  (a series alone) at every logged row where ``link_dropped`` grew (fewer markers than losses when
  rows are several steps apart).

:class:`NetworkEntities` is mixed into :class:`~quavmj.outputs.rerun.recorder.Recorder`; without the
link arrays it logs nothing.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping

import numpy as np
import pyarrow as pa
import rerun as rr
from numpy.typing import NDArray

from quavmj.outputs.rerun.batch import packed
from quavmj.outputs.rerun.layout import PALETTE

__all__ = ["NetworkEntities", "RATIO_WINDOW_S", "ratio_colors"]

#: The delivery ratio is taken over this much of the run before each logged row [s].
RATIO_WINDOW_S = 1.0
_COUNTS = ("link_sent", "link_delivered", "link_dropped")
_STRIPS = rr.components.LineStrip3DBatch._ARROW_DATATYPE


def ratio_colors(ratio: NDArray) -> NDArray[np.uint8]:
    """(K,) delivery ratios in [0, 1] (NaN: nothing sent) -> (K, 4) colours, red 0 to green 1."""
    r = np.clip(np.nan_to_num(ratio, nan=0.0), 0.0, 1.0)
    out = np.empty((len(r), 4), np.uint8)
    out[:, 0] = (230 * (1 - r)).astype(np.uint8)
    out[:, 1] = (40 + 160 * r).astype(np.uint8)
    out[:, 2] = 40
    out[:, 3] = 255
    out[np.isnan(ratio)] = (150, 150, 150, 255)
    return out


class NetworkEntities:
    """``world/links`` and ``plots/network/...`` of one window (module docstring)."""

    @staticmethod
    def _has_links(s: Mapping[str, NDArray]) -> bool:
        return all(k in s for k in ("link_from", "link_to", *_COUNTS))

    def _network(self, s, r0: int, n: int, last: bool, t: NDArray, r: NDArray) -> Iterator[None]:
        if not self._has_links(s):
            return
        if "from" not in self._links:  # the first window holds the whole (E,) arrays
            self._links["from"] = np.asarray(s["link_from"], np.int64).copy()
            self._links["to"] = np.asarray(s["link_to"], np.int64).copy()
            row_dt = self._row_dt or (float(np.median(np.diff(t))) if n > 1 else 1.0)
            self._links["window"] = np.array(max(1, int(round(RATIO_WINDOW_S / row_dt))))
        src, dst, W = self._links["from"], self._links["to"], int(self._links["window"])
        E = len(src)
        if E == 0:
            return
        # The counts of the window, after the last W rows of the windows before it.
        hist = {k: np.concatenate([self._links.get(k, np.zeros((0, E), np.int64)),
                                   np.asarray(s[k][:n], np.int64).reshape(n, E)]) for k in _COUNTS}
        off = len(hist["link_sent"]) - n
        j = r + off
        base = j - W  # before the run's first W rows the window starts at t = 0 (count 0)
        has = (base >= 0)[:, None]
        sent = hist["link_sent"][j] - np.where(has, hist["link_sent"][np.maximum(base, 0)], 0)
        got = hist["link_delivered"][j] - np.where(has, hist["link_delivered"][np.maximum(base, 0)], 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(sent > 0, np.minimum(got / np.maximum(sent, 1), 1.0), np.nan)
        names = [f"link {a} -> {b}" for a, b in zip(src, dst)]
        if len(r):
            idx = self._times(t, r0, r)
            self._scalars("plots/network/delivery", idx, ratio, [f"{x} (delivered / sent)" for x in names],
                          [PALETTE[e % len(PALETTE)] for e in range(E)])
            pos = s["pos"][r].astype(np.float32)  # (R, N, 3)
            seg = np.stack([pos[:, src], pos[:, dst]], axis=2).reshape(-1, 3)  # (R*E*2, 3)
            strips = pa.ListArray.from_arrays(
                pa.array(np.arange(0, len(seg) + 1, 2, dtype=np.int32)),
                pa.FixedSizeListArray.from_arrays(pa.array(seg.reshape(-1)), type=_STRIPS.value_type), type=_STRIPS)
            self._style("world/links", lambda: rr.LineStrips3D.from_fields(radii=[rr.Radius.ui_points(2.0)]))
            idx.add("world/links", "LineStrips3D:strips", strips, E)
            idx.add("world/links", "LineStrips3D:colors", pa.array(packed(ratio_colors(ratio.reshape(-1))), pa.uint32()), E)
        yield
        exact = self._exact("link_lost", r0, n, t)  # every lost packet at its step
        if exact is None:  # else a marker at each logged row where the count grew
            drop = hist["link_dropped"]
            grew = np.diff(drop[max(off - 1, 0):], axis=0) > 0 if off else np.diff(drop, axis=0, prepend=0) > 0
        for e in range(E):
            if exact is not None:
                k = np.flatnonzero(exact[0][:, e])
                where = self._rows(exact[2][k], exact[1][k])
            else:
                where = self._times(t, r0, np.flatnonzero(grew[:, e]))
            self._events(f"plots/network/losses/link_{e}", where, np.full(where.n, float(e)),
                         [f"{names[e]} lost"], [PALETTE[e % len(PALETTE)]], size=2.0)
        for k in _COUNTS:
            self._links[k] = hist[k][-W:]
        yield
