"""The 3D half of a recording's window: poses, arrows, leader, references, constraint boxes, trails.

:class:`WorldEntities` is mixed into :class:`~quavmj.outputs.rerun.recorder.Recorder` (whose stream,
styles and time columns it uses), so that the writer's module holds only the protocol and the
entity logging is split by view: this module the ``world/...`` entities, ``plots`` the
``plots/...`` ones.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pyarrow as pa
import rerun as rr
from numpy.typing import NDArray

from quavmj.outputs.rerun.batch import fixed
from quavmj.outputs.rerun.geometry import xyzw
from quavmj.outputs.rerun.layout import LEADER_COLOR, agent_color
from quavmj.outputs.rerun.rows import with_last

__all__ = ["WorldEntities", "THRUST_ARROW_M", "DIST_ARROW_M_PER_N", "TRAIL_DT_S", "TRAIL_UPDATE_S"]

#: Thrust arrow length [m] for the hover thrust m |g|.
THRUST_ARROW_M = 0.3
#: Disturbance-force arrow length per newton [m/N].
DIST_ARROW_M_PER_N = 0.2
#: Spacing of the trajectory trail's points [s], and how often its full past is re-sent [s].
TRAIL_DT_S = 0.05
TRAIL_UPDATE_S = 1.0
#: Arrow and line widths in UI points: they stay thin at any zoom (world-unit radii do not).
LINE_PT = rr.Radius.ui_points(1.5)
#: Half size of the wireframe cube drawn around each agent's reference, in airframe extents.
REF_BOX = 0.6


class WorldEntities:
    """``world/...`` of one window (a part of :class:`~quavmj.outputs.rerun.recorder.Recorder`)."""

    def _world(self, s, r0: int, n: int, last: bool, t: NDArray, r: NDArray) -> Iterator[None]:
        N = self.n
        idx = self._times(t, r0, r)
        pos, quat = s["pos"], s["quat"]
        hover = self.geometry.mass * self.geometry.gravity
        some = len(r) > 0
        for i in range(N):
            root = f"world/quad_{i}"
            if some:
                idx.add(root, "Transform3D:translation", fixed(pos[r, i], "Transform3D:translation"))
                idx.add(root, "Transform3D:quaternion", fixed(xyzw(quat[r, i]), "Transform3D:quaternion"))
            self._trail(f"world/trails/quad_{i}", pos[:n, i], agent_color(i), r0, n, last, t)
            # Arrows live in the body frame: thrust is F e3 there, the world force is rotated in.
            if "thrust" in s:
                self._style(f"{root}/thrust", lambda: rr.Arrows3D.from_fields(colors=[(230, 160, 0)], radii=[LINE_PT]))
                if some:
                    vec = np.zeros((len(r), 3))
                    vec[:, 2] = s["thrust"][r, i] * (THRUST_ARROW_M / hover)
                    idx.add(f"{root}/thrust", "Arrows3D:vectors", fixed(vec, "Arrows3D:vectors"))
            if "dist_force" in s:
                self._style(f"{root}/disturbance", lambda: rr.Arrows3D.from_fields(colors=[(200, 0, 200)], radii=[LINE_PT]))
                if some:
                    vec = _rotate_to_body(quat[r, i], s["dist_force"][r, i] * DIST_ARROW_M_PER_N)
                    idx.add(f"{root}/disturbance", "Arrows3D:vectors", fixed(vec, "Arrows3D:vectors"))
            yield
        if "leader" in s:
            self._style("world/leader", lambda: rr.Points3D.from_fields(colors=[LEADER_COLOR], radii=[rr.Radius.ui_points(6.0)],
                                                                labels=["leader"]))
            if some:
                idx.add("world/leader", "Points3D:positions", fixed(s["leader"][r], "Points3D:positions"))
            self._trail("world/trails/leader", s["leader"][:n], LEADER_COLOR, r0, n, last, t)
        if "ref_pos" in s:  # a wireframe cube around each reference: visible around its quad
            half = REF_BOX * self.geometry.extent
            self._style("world/reference", lambda: rr.Boxes3D.from_fields(
                half_sizes=[[half, half, half]] * N, colors=[agent_color(i) for i in range(N)],
                radii=[rr.Radius.ui_points(1.0)], fill_mode=rr.components.FillMode.MajorWireframe))
            if some:
                idx.add("world/reference", "Boxes3D:centers", fixed(s["ref_pos"][r].reshape(-1, 3), "Boxes3D:centers"), N)
        if "lo_p1" in s and "hi_p1" in s:
            for i in range(N):
                path = f"world/constraints/quad_{i}"
                c = agent_color(i)
                self._style(path, lambda: rr.Boxes3D.from_fields(colors=[(c[0], c[1], c[2], 90)], radii=[rr.Radius.ui_points(0.75)],
                                                         fill_mode=rr.components.FillMode.MajorWireframe))
                if some:
                    lo, hi = s["lo_p1"][r, i], s["hi_p1"][r, i]
                    idx.add(path, "Boxes3D:centers", fixed(0.5 * (lo + hi), "Boxes3D:centers"))
                    idx.add(path, "Boxes3D:half_sizes", fixed(0.5 * (hi - lo), "Boxes3D:half_sizes"))
        yield

    def _trail(self, root: str, p: NDArray, color, r0: int, n: int, last: bool, t: NDArray) -> None:
        """A growing trajectory: ``past`` (the path so far, re-sent every TRAIL_UPDATE_S) and
        ``head`` (the path since the last update, at every trail sample).

        Re-sending the whole path at every sample would cost O(T^2) bytes; this costs
        ~T^2 / (2 K) points for K samples per update (every trail at the same rows: one batch).
        """
        stride, K = self._stride, self._per_update
        rows = with_last(np.arange(-r0 % stride, n, stride), n, last)
        for name in ("past", "head"):
            self._style(f"{root}/{name}", lambda: rr.LineStrips3D.from_fields(colors=[color], radii=[rr.Radius.ui_points(1.0)]))
        if not len(rows):
            return
        old = self._trails.get(root, np.empty((0, 3), np.float32))
        pts = self._trails[root] = np.concatenate([old, p[rows].astype(np.float32)])
        j = np.arange(len(old), len(pts))
        upd = np.flatnonzero(j % K == 0)
        for name, sel, start in (("past", upd, np.zeros(len(upd), np.int64)),
                                 ("head", np.arange(len(j)), (j // K) * K)):
            if len(sel):
                self._times(t, r0, rows[sel]).add(f"{root}/{name}", "LineStrips3D:strips",
                                                  _strips(pts, start, j[sel] + 1))


def _rotate_to_body(q_wxyz: NDArray, v: NDArray) -> NDArray:
    """R^T v for (R, 4) quaternions and (R, 3) world vectors."""
    w, u = q_wxyz[:, :1], -q_wxyz[:, 1:]
    return v + 2.0 * np.cross(u, np.cross(u, v) + w * v)


_STRIPS = rr.components.LineStrip3DBatch._ARROW_DATATYPE


def _strips(pts: NDArray[np.float32], start: NDArray, stop: NDArray) -> pa.Array:
    """One line strip per row, pts[start[j]:stop[j]], built as one arrow array.

    The SDK's own conversion walks the strips in Python (~20 us each); this is one gather.
    """
    lengths = stop - start
    offs = np.zeros(len(lengths) + 1, dtype=np.int32)
    np.cumsum(lengths, out=offs[1:])
    flat = np.repeat(start - offs[:-1], lengths) + np.arange(offs[-1])
    inner = pa.FixedSizeListArray.from_arrays(pa.array(pts[flat].reshape(-1)),
                                              type=_STRIPS.value_type)
    return pa.ListArray.from_arrays(pa.array(offs), inner, type=_STRIPS)  # one strip a row
