"""A run's time series as a rerun recording (``DIR/recording.rrd``).

The recording holds the same arrays as ``timeseries.npz`` (README.md, section "Running"),
sent with ``send_columns`` (whole columns per entity): per-step ``rr.log`` costs ~35 us a call,
which would be seconds for a 40 s run. Continuous signals are
decimated; trigger instants and held commands are logged at exactly the rows where they happen,
so the transmission counts in the file equal the run's counts. rerun files are read only by the
viewer of the same (or next) minor version, hence the pin ``rerun-sdk>=0.41,<0.42`` and
:func:`view`'s hint.

:class:`Recorder` takes the rows window by window, in order: the runner hands it each finished
chunk while the loop is still stepping (``quavmj.outputs.recorder_thread``), so that writing the
recording overlaps the simulation; :func:`write_recording` hands it a whole series at once.
Either way the file appears atomically when it is complete.

Entity tree (``i`` the agent, 0-based; ``P`` = ``plots/quad_i``)::

    world                                  view coordinates, z up
    world/axes                             world x/y/z arrows (0.5 m)
    world/quad_i                           pose (Transform3D), every logged row
    world/quad_i/geom/<geom>               the MJCF geoms of body ``core`` (static)
    world/quad_i/thrust                    thrust F e3 in the body frame (THRUST_ARROW_M per m g)
    world/quad_i/disturbance               applied disturbance force (DIST_ARROW_M_PER_N)
    world/leader                           the virtual leader (point)
    world/reference                        formation reference points p_ref of all agents
    world/constraints/quad_i               position-constraint box [lo_p1, hi_p1]
    world/trails/<quad_i|leader>/past      trajectory so far, updated every TRAIL_UPDATE_S
    world/trails/<quad_i|leader>/head      trajectory since that update, every TRAIL_DT_S
    P/position                             p, p_ref, lo_p1, hi_p1 per axis; e = p - p_ref
    P/velocity, P/attitude, P/rates        v / euler / omega with lo_*, hi_* per component
    P/disturbance                          D1, D2: true and estimated (TGESO), per axis
    P/commands/thrust, P/commands/torque   held commands (exact staircase when cheaper)
    P/commands/{thrust,torque}/sent        transmission instants, exact (SeriesPoints)
    P/triggers                             trigger error and adaptive threshold, both loops
    P/triggers/count/{position,attitude}   cumulative transmissions
    P/barrier                              eps_p, eps_att and the ``margin_*`` arrays
    P/controller                           any other continuous (T,N) / (T,N,k) array
    P/controller/<name>                    any other held (piecewise-constant) array
    plots/run/<name>                       any other (T,) / (T,k) array
    log                                    notes (e.g. where a diverged run was cut)

A plot entity holds a figure family (e.g. all of ``P/velocity``); the saved blueprint has one
panel per component or signal (``visible_series`` overrides), so a panel shows, e.g., v_x with
its bounds. Hidden series stay in the panel's legend, a click away (``quavmj.outputs.recording_layout``).

Held signals (commands, counts, piecewise-constant controller arrays) are drawn as staircases
(step interpolation). Within each window they are logged at exactly their change rows (and the
window's first row) when that is no more rows than decimating, else at the decimated rows: a
command that changes every step is then a staircase sampled like the continuous signals. Which
generic controller arrays count as held is decided on the first window.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path

import numpy as np
import pyarrow as pa
import rerun as rr
from numpy.typing import NDArray

from quavmj.outputs.recording_geometry import GeomShape, QuadGeometry, log_geometry, xyzw
from quavmj.outputs.recording_layout import (
    AGENT, AXES, AXIS_COLORS, AXIS_DARK, DARK_GREY, LEADER_COLOR, Wide, agent_color, blueprint,
    known, layout, per_agent,
)  # fmt: skip

__all__ = [
    "RERUN_VERSION",
    "GeomShape",
    "QuadGeometry",
    "Recorder",
    "write_recording",
    "logged_rows",
    "held_rows",
    "view",
]

#: The rerun-sdk version that writes (and whose viewer opens) the recordings.
RERUN_VERSION: str = rr.__version__

#: Thrust arrow length [m] for the hover thrust m |g|.
THRUST_ARROW_M = 0.3
#: Disturbance-force arrow length per newton [m/N].
DIST_ARROW_M_PER_N = 0.2
#: Spacing of the trajectory trail's points [s], and how often its full past is re-sent [s].
TRAIL_DT_S = 0.05
TRAIL_UPDATE_S = 1.0

#: State arrays whose first non-finite row ends the recording (a diverged run).
_STATE_KEYS = ("t", "pos", "quat", "vel", "euler", "omega", "leader", "ref_pos")

#: A window's arrays: ``source(r0, r1)`` returns rows [r0, r1) of every array of the series.
Source = Callable[[int, int], Mapping[str, NDArray]]


# --------------------------------------------------------------------------------------------------
# Rows and checks
# --------------------------------------------------------------------------------------------------


def logged_rows(T: int, decimation: int) -> NDArray[np.int64]:
    """Rows of the continuous signals: every ``decimation``-th row, and always the last one."""
    rows = np.arange(0, T, decimation, dtype=np.int64)
    if T and rows[-1] != T - 1:
        rows = np.append(rows, T - 1)
    return rows


def held_rows(values: NDArray) -> NDArray[np.int64]:
    """Rows where a held (piecewise-constant) signal changes, plus the first and the last row.

    With step interpolation these rows draw the exact staircase of a zero-order-hold command.
    """
    return np.flatnonzero(_changes(np.asarray(values).reshape(len(values), 1, -1))[:, 0])


def _changes(values: NDArray, last: bool = True) -> NDArray[np.bool_]:
    """(T, N) mask of the rows where agent n's (T, N, ...) signal differs from the row before.

    The first row (and, if ``last``, the last row) counts as a change, so that a staircase
    starts and ends with its window.
    """
    v = values.reshape(values.shape[0], values.shape[1], -1)
    change = np.empty(v.shape[:2], dtype=bool)
    change[0] = True
    np.not_equal(v[1:, :, 0], v[:-1, :, 0], out=change[1:])
    for j in range(1, v.shape[2]):  # an OR per component: numpy's any() over a short axis is slow
        change[1:] |= v[1:, :, j] != v[:-1, :, j]
    if last:
        change[-1] = True
    return change


def _check_shapes(series: Mapping[str, NDArray]) -> tuple[dict[str, NDArray], int, int]:
    """Names, dtypes and shapes; returns the arrays, T and N."""
    for key in ("t", "pos", "quat"):
        if key not in series:
            raise ValueError(f"series: missing {key!r} (the recording needs t, pos and quat)")
    out = {k: np.asarray(v) for k, v in series.items()}
    t = out["t"]
    if t.ndim != 1 or len(t) < 1:
        raise ValueError(f"series['t']: expected shape (T,) with T >= 1, got {t.shape}")
    T = len(t)
    pos = out["pos"]
    if pos.ndim != 3 or pos.shape[0] != T or pos.shape[2] != 3:
        raise ValueError(f"series['pos']: expected shape ({T}, N, 3), got {pos.shape}")
    N = pos.shape[1]
    if N < 1:
        raise ValueError("series['pos']: no agent (N = 0)")
    fixed = {"quat": (T, N, 4), "leader": (T, 3), "thrust": (T, N), "trigger_p": (T, N),
             "trigger_att": (T, N)}
    for key, a in out.items():
        if not np.issubdtype(a.dtype, np.number) and a.dtype != bool:
            raise ValueError(f"series[{key!r}]: not numeric (dtype {a.dtype})")
        if key == "t":
            continue
        if a.ndim == 0 or a.shape[0] != T:
            raise ValueError(f"series[{key!r}]: first axis must be T = {T} (len(t)), got {a.shape}")
        if key in fixed and a.shape != fixed[key]:
            raise ValueError(f"series[{key!r}]: expected shape {fixed[key]}, got {a.shape}")
        if key in ("vel", "euler", "omega", "ref_pos", "torque", "dist_force") or key.startswith(
            ("dist_", "lo_", "hi_")
        ):
            if a.shape != (T, N, 3):
                raise ValueError(f"series[{key!r}]: expected shape {(T, N, 3)}, got {a.shape}")
    return out, T, N


def _check_time(t: NDArray, r0: int, before: float) -> None:
    """``t`` (rows r0, r0+1, ...) strictly increasing, and after ``before`` (the previous row)."""
    if t[0] <= before:
        raise ValueError(f"series['t']: not strictly increasing at row {r0} (t = {t[0]!r})")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if len(bad):
        k = int(bad[0]) + 1
        raise ValueError(f"series['t']: not strictly increasing at row {r0 + k} (t = {t[k]!r})")


def _first_bad_row(series: Mapping[str, NDArray], T: int) -> int:
    """First row whose state is non-finite (a diverged run), or T."""
    good = np.ones(T, dtype=bool)
    for key in _STATE_KEYS:
        if key in series:
            a = series[key].reshape(T, -1)
            for j in range(a.shape[1]):  # column by column: all() over a short axis is slow
                good &= np.isfinite(a[:, j])
    bad = np.flatnonzero(~good)
    return int(bad[0]) if len(bad) else T


def _with_last(rows: NDArray, n: int, last: bool) -> NDArray:
    """``rows`` of a window of ``n`` rows, plus its last row when it ends the recording."""
    if last and (not len(rows) or rows[-1] != n - 1):
        rows = np.append(rows, n - 1)
    return rows


# --------------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------------


class Recorder:
    """Writes a recording window by window; ``path`` appears, atomically, on :meth:`close`.

    Call :meth:`write` with growing row counts, then :meth:`close` (or :meth:`abort`). A call that
    is not ``final`` holds its last row back for the next one, because only the caller knows which
    row is the run's last, and the last row is always logged. A non-finite state ends the
    recording before that row (a diverged run), noted on the ``log`` entity.

    Args:
        path: the ``.rrd`` to write.
        n_agents: N, the agent axis of every per-agent array.
        decimation: continuous signals are logged every ``decimation``-th row (and the last).
        geometry: what to draw of each quadrotor (default: the packaged airframe).
        camera_points: (K, 3) points the 3D view should frame (default: the first window's
            positions and leader).
        row_dt: seconds between rows, for the trails (default: from the first window).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        n_agents: int,
        *,
        decimation: int = 10,
        geometry: QuadGeometry | None = None,
        camera_points: NDArray | None = None,
        row_dt: float | None = None,
        application_id: str = "quavmj",
        recording_id: str | None = None,
    ) -> None:
        if isinstance(decimation, bool) or not isinstance(decimation, (int, np.integer)) or decimation < 1:
            raise ValueError(f"decimation: expected an integer >= 1, got {decimation!r}")
        self.path = Path(path)
        self.n = int(n_agents)
        self.decimation = int(decimation)
        self.geometry = QuadGeometry.from_mjcf() if geometry is None else geometry
        self.next_row = 0  #: the first row not yet written
        self.done = False  #: the last row is written (or the run was cut)
        self.windows = 0  #: how many windows were written
        self._tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        self._camera, self._row_dt = camera_points, row_dt
        self._ids = (application_id, recording_id)
        self._rec: rr.RecordingStream | None = None
        self._t_before = -np.inf  # time of the row before next_row
        self._styled: set[str] = set()
        self._counts: dict[str, NDArray[np.int64]] = {}  # loop -> (N,) transmissions so far
        self._trails: dict[str, NDArray[np.float32]] = {}  # trail entity -> its samples so far
        self._held: list[str] = []
        self._entities: list[Wide] = []

    # -- the public protocol ------------------------------------------------------------------

    def write(self, source: Source, end: int, final: bool = False) -> None:
        """Write rows ``[next_row, end)`` of ``source`` (the last held back unless ``final``)."""
        for _ in self.steps(source, end, final):
            pass

    def steps(self, source: Source, end: int, final: bool = False) -> Iterator[None]:
        """:meth:`write` in pieces of a few ``send_columns`` each (one agent's entities, say),
        yielding between them, so that a background writer can pause where it likes."""
        if self.done:
            return
        r0 = self.next_row
        if end - r0 < (1 if final else 2):
            if final and end == 0:
                raise ValueError("series: no row to record (T = 0)")
            return
        s, L, N = _check_shapes(source(r0, end))
        if L != end - r0 or N != self.n:
            raise ValueError(f"series: window of rows [{r0}, {end}) has {L} rows and {N} agents, "
                             f"expected {end - r0} and {self.n}")
        bad = _first_bad_row(s, L)
        if bad == 0 and r0 == 0:
            raise ValueError("series: the first row already has a non-finite state (t/pos/quat/...)")
        n = bad if bad < L else (L if final else L - 1)
        t = s["t"][:n].astype(np.float64)
        _check_time(t, r0, self._t_before)
        last = final or bad < L
        if self._rec is None:
            self._open(s, t, n)
        yield
        yield from self._window(s, r0, n, last, t)
        if bad < L:
            self._rec.set_time("sim_time", duration=float(t[-1]))
            self._rec.set_time("step", sequence=r0 + n - 1)
            self._rec.log("log", rr.TextLog(
                f"run diverged: state non-finite at row {r0 + bad}; recording ends at t = {t[-1]:.4f} s",
                level=rr.TextLogLevel.WARN))
        self.next_row, self._t_before, self.done = r0 + n, float(t[-1]), last
        self.windows += 1
        if not last:  # let rerun's own threads encode and write this window meanwhile
            self._rec.flush(timeout_sec=0)

    def close(self) -> Path:
        """Finish the file (after the ``final`` write) and move it into place."""
        if not self.done:
            raise RuntimeError(f"recording: close() before the last row (rows written: {self.next_row})")
        self._rec.disconnect()  # writes the footer; flush() alone does not
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Drop the partial file."""
        if self._rec is not None:
            self._rec.disconnect()
        self._tmp.unlink(missing_ok=True)

    # -- the first window: layout, blueprint, static entities ---------------------------------

    def _open(self, s: Mapping[str, NDArray], t: NDArray, n: int) -> None:
        """The file, its saved blueprint and static entities, from the first window's arrays."""
        N, geometry = self.n, self.geometry
        budget = len(logged_rows(n, self.decimation))
        generic = sorted(k for k in s if not known(k) and per_agent(k, s[k], N))
        # held (piecewise-constant) arrays: no more changes than decimated rows in this window
        self._held = [k for k in generic if (_changes(s[k][:n]).sum(axis=0) <= budget).all()]
        continuous = [k for k in generic if k not in self._held]
        probe = {k: v[:1] for k, v in s.items() if per_agent(k, v, N)}
        if "ref_pos" in probe:
            probe["_track_err"] = probe["pos"]
        self._entities = layout(probe, continuous)
        camera = self._camera
        if camera is None:  # the extent is all the camera needs
            camera = np.concatenate([s["pos"][:n].reshape(-1, 3)]
                                    + ([s["leader"][:n]] if "leader" in s else []))[::7]
        bp = blueprint(N, camera, geometry.extent, self._entities, self._held)
        rec = self._rec = rr.RecordingStream(self._ids[0], recording_id=self._ids[1])
        rec.save(self._tmp, default_blueprint=bp)
        row_dt = self._row_dt or (float(np.median(np.diff(t))) if n > 1 else 1.0)
        self._stride = max(1, int(round(TRAIL_DT_S / row_dt)))
        self._per_update = max(1, int(round(TRAIL_UPDATE_S / (self._stride * row_dt))))
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("world/axes", rr.Arrows3D(vectors=0.5 * np.eye(3), colors=AXIS_COLORS, radii=0.008,
                                          labels=["x", "y", "z"]), static=True)
        for i in range(N):
            log_geometry(rec, f"world/quad_{i}", geometry)

    def _style(self, path: str, make: Callable[[], object]) -> None:
        """An entity's static style, built and logged once (building one costs ~0.1 ms)."""
        if path not in self._styled:
            self._rec.log(path, make(), static=True)
            self._styled.add(path)

    def _times(self, t: NDArray, r0: int, rows: NDArray) -> list[rr.TimeColumn]:
        return [rr.TimeColumn("sim_time", duration=t[rows]), rr.TimeColumn("step", sequence=r0 + rows)]

    def _scalars(self, path: str, idx, values: NDArray, names: list[str], colors: list,
                 widths: list[float] | None = None, step: bool = False) -> None:
        """One entity, ``values`` (R, k) -> k series with static names and colors."""
        mode = rr.components.InterpolationMode.StepAfter if step else None
        self._style(path, lambda: rr.SeriesLines(names=names, colors=colors, widths=widths, interpolation_mode=mode))
        if len(values):
            vals = np.ascontiguousarray(values, dtype=np.float64).reshape(len(values), -1)
            self._rec.send_columns(path, indexes=idx, columns=rr.Scalars.columns(scalars=vals))

    def _events(self, path: str, idx, values: NDArray, names: list[str], colors: list) -> None:
        """Exact instants as markers (SeriesPoints), one series per column of ``values``."""
        self._style(path, lambda: rr.SeriesPoints(names=names, colors=colors, marker_sizes=[3.0] * len(names),
                                          markers=[rr.components.MarkerShape.Circle] * len(names)))
        if len(values):
            vals = np.ascontiguousarray(values, dtype=np.float64).reshape(len(values), -1)
            self._rec.send_columns(path, indexes=idx, columns=rr.Scalars.columns(scalars=vals))

    # -- one window ---------------------------------------------------------------------------

    def _window(self, s: Mapping[str, NDArray], r0: int, n: int, last: bool, t: NDArray) -> Iterator[None]:
        """Rows ``[r0, r0 + n)`` (local ``[0, n)``); ``last``: the window ends the recording."""
        g0 = -r0 % self.decimation  # first local row that is a multiple of the decimation
        rows = _with_last(np.arange(g0, n, self.decimation), n, last)
        yield from self._world(s, r0, n, last, t, rows)
        yield from self._plots(s, r0, n, last, t, rows)

    def _world(self, s, r0: int, n: int, last: bool, t: NDArray, r: NDArray) -> Iterator[None]:
        rec, N = self._rec, self.n
        idx = self._times(t, r0, r)
        pos, quat = s["pos"], s["quat"]
        hover = self.geometry.mass * self.geometry.gravity
        some = len(r) > 0
        for i in range(N):
            root = f"world/quad_{i}"
            if some:
                rec.send_columns(root, indexes=idx, columns=rr.Transform3D.columns(
                    translation=pos[r, i], quaternion=xyzw(quat[r, i])))
            self._trail(f"world/trails/quad_{i}", pos[:n, i], agent_color(i), r0, n, last, t)
            # Arrows live in the body frame: thrust is F e3 there, the world force is rotated in.
            if "thrust" in s:
                self._style(f"{root}/thrust", lambda: rr.Arrows3D.from_fields(colors=[(230, 160, 0)], radii=[0.008]))
                if some:
                    vec = np.zeros((len(r), 3))
                    vec[:, 2] = s["thrust"][r, i] * (THRUST_ARROW_M / hover)
                    rec.send_columns(f"{root}/thrust", indexes=idx, columns=rr.Arrows3D.columns(vectors=vec))
            if "dist_force" in s:
                self._style(f"{root}/disturbance", lambda: rr.Arrows3D.from_fields(colors=[(200, 0, 200)], radii=[0.008]))
                if some:
                    vec = _rotate_to_body(quat[r, i], s["dist_force"][r, i] * DIST_ARROW_M_PER_N)
                    rec.send_columns(f"{root}/disturbance", indexes=idx,
                                     columns=rr.Arrows3D.columns(vectors=vec))
            yield
        if "leader" in s:
            self._style("world/leader", lambda: rr.Points3D.from_fields(colors=[LEADER_COLOR], radii=[0.04],
                                                                labels=["leader"]))
            if some:
                rec.send_columns("world/leader", indexes=idx,
                                 columns=rr.Points3D.columns(positions=s["leader"][r]))
            self._trail("world/trails/leader", s["leader"][:n], LEADER_COLOR, r0, n, last, t)
        if "ref_pos" in s:
            self._style("world/reference", lambda: rr.Points3D.from_fields(
                colors=[agent_color(i) for i in range(N)], radii=[0.025]))
            if some:
                rec.send_columns("world/reference", indexes=idx, columns=rr.Points3D.columns(
                    positions=s["ref_pos"][r].reshape(-1, 3)).partition(np.full(len(r), N)))
        if "lo_p1" in s and "hi_p1" in s:
            for i in range(N):
                path = f"world/constraints/quad_{i}"
                c = agent_color(i)
                self._style(path, lambda: rr.Boxes3D.from_fields(colors=[(c[0], c[1], c[2], 160)], radii=[0.004],
                                                         fill_mode=rr.components.FillMode.MajorWireframe))
                if some:
                    lo, hi = s["lo_p1"][r, i], s["hi_p1"][r, i]
                    rec.send_columns(path, indexes=idx, columns=rr.Boxes3D.columns(
                        centers=0.5 * (lo + hi), half_sizes=0.5 * (hi - lo)))
        yield

    def _trail(self, root: str, p: NDArray, color, r0: int, n: int, last: bool, t: NDArray) -> None:
        """A growing trajectory: ``past`` (the path so far, re-sent every TRAIL_UPDATE_S) and
        ``head`` (the path since the last update, at every trail sample).

        Re-sending the whole path at every sample would cost O(T^2) bytes; this costs
        ~T^2 / (2 K) points for K samples per update, and two ``send_columns`` calls a window.
        """
        stride, K = self._stride, self._per_update
        rows = _with_last(np.arange(-r0 % stride, n, stride), n, last)
        for name in ("past", "head"):
            self._style(f"{root}/{name}", lambda: rr.LineStrips3D.from_fields(colors=[color], radii=[0.006]))
        if not len(rows):
            return
        old = self._trails.get(root, np.empty((0, 3), np.float32))
        pts = self._trails[root] = np.concatenate([old, p[rows].astype(np.float32)])
        j = np.arange(len(old), len(pts))
        upd = np.flatnonzero(j % K == 0)
        for name, sel, start in (("past", upd, np.zeros(len(upd), np.int64)),
                                 ("head", np.arange(len(j)), (j // K) * K)):
            if len(sel):
                self._rec.send_columns(f"{root}/{name}", indexes=self._times(t, r0, rows[sel]),
                                       columns=rr.LineStrips3D.columns(strips=_strips(pts, start, j[sel] + 1)))

    def _held_rows(self, changed: NDArray[np.bool_], rows: NDArray) -> NDArray:
        """A held signal's rows in this window: its change rows when that is no more rows than
        decimating (the exact staircase; the window's first row, always a "change", is not
        counted), else the decimated ``rows``."""
        return np.flatnonzero(changed) if np.count_nonzero(changed) <= len(rows) + 1 else rows

    def _plots(self, s, r0: int, n: int, last: bool, t: NDArray, r: NDArray) -> Iterator[None]:
        N = self.n
        chg: dict[str, NDArray] = {}
        counts: dict[str, NDArray] = {}
        for loop in ("p", "att"):
            if f"trigger_{loop}" in s:  # the count changes exactly at the trigger rows
                trig = s[f"trigger_{loop}"][:n]
                m = trig.astype(bool)
                m[0] = True
                m[-1] |= last
                chg[f"count_{loop}"] = m
                c = np.cumsum(trig, axis=0, dtype=np.int64)
                c += self._counts.get(loop, 0)
                counts[loop], self._counts[loop] = c, c[-1]
        for key in self._held + ["thrust", "torque"]:
            if key in s:
                chg[key] = _changes(s[key][:n], last)
        dec = {k: v[r] for k, v in s.items() if per_agent(k, v, N)}  # one gather per array
        if "ref_pos" in dec:
            dec["_track_err"] = dec["pos"] - dec["ref_pos"]
        idx_dec = self._times(t, r0, r)
        for i in range(N):
            P, c = f"plots/quad_{i}", agent_color(i)
            a = {k: v[:n, i] for k, v in s.items() if per_agent(k, v, N)}  # every row
            ch = {k: m[:, i] for k, m in chg.items()}
            for wd in self._entities if len(r) else ():
                vals = np.empty((len(r), len(wd.cols)))
                for j, col in enumerate(wd.cols):
                    vals[:, j] = dec[col.key][:, i].reshape(len(r), -1)[:, 0 if col.comp is None else col.comp]
                self._scalars(f"{P}/{wd.path}", idx_dec, vals, [col.name for col in wd.cols],
                              [c if col.color == AGENT else col.color for col in wd.cols],
                              [col.width for col in wd.cols])
            self._commands(a, ch, P, c, t, r0, r)
            for loop, grp in (("p", "position"), ("att", "attitude")):
                if loop in counts:
                    rows = self._held_rows(ch[f"count_{loop}"], r)
                    self._scalars(f"{P}/triggers/count/{grp}", self._times(t, r0, rows),
                                  counts[loop][rows, i].astype(float), [f"{grp} transmissions"],
                                  [c if loop == "p" else DARK_GREY], step=True)
            for key in self._held:
                rows = self._held_rows(ch[key], r)
                if not len(rows):
                    continue
                v = a[key][rows].astype(np.float64).reshape(len(rows), -1)
                names = [key] if v.shape[1] == 1 else [f"{key}[{j}]" for j in range(v.shape[1])]
                self._scalars(f"{P}/controller/{key}", self._times(t, r0, rows), v, names,
                              [agent_color(j) for j in range(len(names))], step=True)
            yield
        for key in sorted(k for k in s if len(r) and not known(k) and not per_agent(k, s[k], N)):
            v = s[key][r].astype(np.float64).reshape(len(r), -1)
            names = [key] if v.shape[1] == 1 else [f"{key}[{j}]" for j in range(v.shape[1])]
            self._scalars(f"plots/run/{key}", idx_dec, v, names, [agent_color(j) for j in range(len(names))])

    def _commands(self, a, ch, P: str, c, t: NDArray, r0: int, r: NDArray) -> None:
        """Held thrust and torques with the transmission instants marked (paper Figs 18-19)."""
        for key, loop, names, colors, sent_colors in (
            ("thrust", "p", ["F (N)"], [c], [(214, 39, 40, 255)]),
            ("torque", "att", [f"tau_{x} (N m)" for x in AXES], AXIS_COLORS, AXIS_DARK),
        ):
            if key not in a:
                continue
            u = a[key]
            rows = self._held_rows(ch[key], r)
            self._scalars(f"{P}/commands/{key}", self._times(t, r0, rows), u[rows], names, colors, step=True)
            if f"trigger_{loop}" in a:
                k = np.flatnonzero(a[f"trigger_{loop}"])
                sent = ["transmitted"] if key == "thrust" else [f"tau_{x} transmitted" for x in AXES]
                self._events(f"{P}/commands/{key}/sent", self._times(t, r0, k), u[k], sent, sent_colors)


def write_recording(
    path: str | os.PathLike,
    series: Mapping[str, NDArray],
    *,
    geometry: QuadGeometry | None = None,
    decimation: int = 10,
    application_id: str = "quavmj",
    recording_id: str | None = None,
) -> Path:
    """Write ``series`` (the arrays of ``timeseries.npz``) to a .rrd file, atomically; return its path.

    Continuous signals are logged every ``decimation``-th row (and the last); held commands at the
    rows where they change; trigger instants and counts at every row where ``trigger_p`` /
    ``trigger_att`` is true. A diverged run (non-finite state) is cut before its first non-finite
    row, noted on the ``log`` entity. Everything is checked before a file is created (by the
    :class:`Recorder`, whose one final window this is). Headless: no viewer, no network.
    """
    s, T, N = _check_shapes(series)
    # one window: the camera and the trails' time step come from the whole (finite) series
    rec = Recorder(path, N, decimation=decimation, geometry=geometry,
                   application_id=application_id, recording_id=recording_id)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    try:
        rec.write(lambda r0, r1: {k: v[r0:r1] for k, v in s.items()}, T, final=True)
        return rec.close()
    except BaseException:
        rec.abort()
        raise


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
    return pa.ListArray.from_arrays(pa.array(offs), inner, type=_STRIPS)  # columns(): a row each


# --------------------------------------------------------------------------------------------------
# Viewing
# --------------------------------------------------------------------------------------------------


def _rerun_exe() -> str | None:
    local = Path(sys.executable).parent / "rerun"
    return str(local) if local.is_file() else shutil.which("rerun")


def _has_display() -> bool:
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def view(run_dir: str | os.PathLike) -> Path:
    """Open ``run_dir/recording.rrd`` (or a .rrd path) in the rerun viewer, or print how to.

    The viewer is spawned detached when a ``rerun`` executable and a display exist; otherwise the
    exact command is printed, with the viewer version that reads the file.
    """
    p = Path(run_dir)
    path = p if p.suffix == ".rrd" else p / "recording.rrd"
    if not path.is_file():
        raise FileNotFoundError(f"view: no recording at {path} (run with --record)")
    exe = _rerun_exe()
    if exe is not None and _has_display():
        subprocess.Popen([exe, str(path)], start_new_session=True,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    else:
        why = "no display" if exe is not None else "no rerun executable found"
        print(f"rerun {path}\n# ({why}) run the command above on a machine with the rerun viewer "
              f"{RERUN_VERSION} (pip install 'rerun-sdk=={RERUN_VERSION}')")
    return path
