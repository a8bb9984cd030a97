"""A run's time series as a rerun recording (``DIR/recording.rrd``).

The recording holds the same arrays as ``timeseries.npz`` (docs/run-directory.md),
sent as whole columns, every entity logged at the same rows in one arrow record batch
(``batch``): per-step ``rr.log`` costs ~35 us a call, which would be seconds for a 40 s
run, and even one ``send_columns`` per entity costs ~0.3 ms (130 entities). Continuous signals are
decimated; trigger instants and held commands are logged at exactly the rows where they happen,
so the transmission counts in the file equal the run's counts. rerun files are read only by the
viewer of the same (or next) minor version, hence the pin ``rerun-sdk>=0.41,<0.42`` and
:func:`view`'s hint.

:class:`Recorder` takes the rows window by window, in order: the runner hands it each finished
chunk while the loop is still stepping (``quavmj.outputs.rerun.writer_thread``), so that writing the
recording overlaps the simulation; :func:`write_recording` hands it a whole series at once.
Either way the file appears atomically when it is complete.

This module is the writer's protocol; the work is split by job beside it: ``rows``
(which rows, and the checks of a series), ``world``, ``plots`` and
``network`` (the ``world/...``, ``plots/...`` and network entities of a window),
``layout`` (which plot entities), ``blueprint`` (the saved layout),
``geometry`` (the airframe drawn) and ``viewer`` (:func:`view`,
re-exported here with everything callers import).

Entity tree (``i`` the agent, 0-based; ``P`` = ``plots/quad_i``)::

    world                                  view coordinates, z up
    world/axes                             world x/y/z arrows (0.5 m)
    world/quad_i                           pose (Transform3D), every logged row
    world/quad_i/geom/<geom>               the MJCF geoms of body ``core`` (static)
    world/quad_i/thrust                    thrust F e3 in the body frame (THRUST_ARROW_M per m g)
    world/quad_i/disturbance               applied disturbance force (DIST_ARROW_M_PER_N)
    world/leader                           the virtual leader (point)
    world/reference                        a wireframe cube around each agent's reference p_ref
    world/constraints/quad_i               position-constraint box [lo_p1, hi_p1] (hidden by default)
    world/trails/<quad_i|leader>/past      trajectory so far, updated every TRAIL_UPDATE_S
    world/trails/<quad_i|leader>/head      trajectory since that update, every TRAIL_DT_S
    world/links                            neighbour links, coloured by delivery ratio (network on)
    plots/transmissions/quad_i/<loop>      every transmission, exact, at y = i +- 0.2 (raster)
    plots/network/delivery                 each link's delivery ratio over the last second
    plots/network/losses/link_e            each packet link e lost, exact (network on)
    P/tracking/error                       e = p - p_ref in mm
    P/constraints/<group>                  each constrained state relative to its bounds (+-1)
    P/observers/D1, D2                     true and estimated lumped disturbance (TGESO)
    P/observers/D1_error, D2_error         estimate - true
    P/triggers/{position,attitude}         trigger error / adaptive threshold (transmits at 1)
    P/triggers/count/{position,attitude}   cumulative transmissions
    P/commands/thrust, P/commands/torque   held commands (exact staircase when cheaper)
    P/barrier/eps, P/barrier/margins       eps_p and eps_att; each group's tightest margin / k
    P/controller/<name>                    any other controller array, one entity each
    plots/run/<name>                       any other (T,) / (T,k) array
    log                                    notes (e.g. where a diverged run was cut)

One entity per view (``layout``): a legend lists every series of the entities its
view shows, so each view shows exactly the entity it draws. The blueprint
(``blueprint``) arranges them.

Held signals (commands, counts, piecewise-constant controller arrays) are drawn as staircases
(step interpolation). Within each window they are logged at exactly their change rows (and the
window's first row) when that is no more rows than decimating, else at the decimated rows: a
command that changes every step is then a staircase sampled like the continuous signals. Which
generic controller arrays count as held is decided on the first window.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import NDArray

from quavmj.outputs.rerun.batch import Rows, Statics, send
from quavmj.outputs.rerun.blueprint import blueprint
from quavmj.outputs.rerun.geometry import GeomShape, QuadGeometry, geometry_statics
from quavmj.outputs.rerun.layout import AXIS_COLORS, Plot, derive, known, layout, per_agent
from quavmj.outputs.rerun.network import NetworkEntities
from quavmj.outputs.rerun.plots import LOOPS, PlotEntities
from quavmj.outputs.rerun.rows import (
    changes,
    check_shapes,
    check_time,
    first_bad_row,
    held_rows,
    logged_rows,
    with_last,
)
from quavmj.outputs.rerun.viewer import RERUN_VERSION, view
from quavmj.outputs.rerun.world import (
    TRAIL_DT_S,
    TRAIL_UPDATE_S,
    WorldEntities,
)
from quavmj.outputs.rundir.files import OutputWriteError

__all__ = [
    "RERUN_VERSION",
    "GeomShape",
    "QuadGeometry",
    "Recorder",
    "logged_rows",
    "held_rows",
    "view",
]

#: A window's arrays: ``source(r0, r1)`` returns rows [r0, r1) of every array of the series.
Source = Callable[[int, int], Mapping[str, NDArray]]


class Recorder(WorldEntities, PlotEntities, NetworkEntities):
    """Writes a recording window by window; ``path`` appears, atomically, on :meth:`close`.

    Call :meth:`write` with growing row counts, then :meth:`close` (or :meth:`abort`). A call that
    is not ``final`` holds its last row back for the next one, because only the caller knows which
    row is the run's last, and the last row is always logged. A non-finite state ends the
    recording before that row (a diverged run), noted on the ``log`` entity. A window's entities
    are logged by the two mixins, :class:`WorldEntities` and :class:`PlotEntities`.

    Args:
        path: the ``.rrd`` to write.
        n_agents: N, the agent axis of every per-agent array.
        decimation: continuous signals are logged every ``decimation``-th row (and the last).
        geometry: what to draw of each quadrotor (default: the packaged airframe).
        camera_points: (K, 3) points the 3D view should frame (default: the first window's
            positions and leader).
        row_dt: seconds between rows, for the trails (default: from the first window).
        settle_s: the settled views show t >= settle_s (default: they show the whole run).
        steps_per_row: physics steps between rows (``output.log_every``): the ``step`` timeline
            is the physics step, row r at step ``r * steps_per_row``.
        transmissions: ``(k0, k1) -> {"transmit_<loop>": (k1 - k0, N) bool}``, every transmission
            of physics steps ``[k0, k1)`` (the run's measure stage): the raster and the counts
            then hold every transmission at its exact step, whatever is logged. Without it they
            come from the rows' ``trigger_<loop>`` flags (exact when every step is a row). Also
            ``lost_<loop>`` and ``link_lost``: every lost command / neighbour packet at its step.
        control_hz: controller calls per second, the time-driven transmission rate the rate
            views name (default: not named).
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
        settle_s: float | None = None,
        steps_per_row: int = 1,
        transmissions: Callable[[int, int], Mapping[str, NDArray]] | None = None,
        control_hz: float | None = None,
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
        self._camera, self._row_dt, self._settle = camera_points, row_dt, settle_s
        self._spr, self._transmissions, self._control_hz = int(steps_per_row), transmissions, control_hz
        self._ids = (application_id, recording_id)
        self._rec: rr.RecordingStream | None = None
        self._t_before = -np.inf  # time of the row before next_row
        self._styled: set[str] = set()
        self._statics = Statics()  # static components not yet sent
        self._pending: dict[tuple, Rows] = {}  # rows -> the entities logged at them, not yet sent
        self._counts: dict[str, NDArray[np.int64]] = {}  # loop -> (N,) transmissions so far
        self._trails: dict[str, NDArray[np.float32]] = {}  # trail entity -> its samples so far
        self._held: list[str] = []
        self._entities: list[Plot] = []
        self._links: dict[str, NDArray] = {}  # the network's per-link history (network)
        self._dropped: dict[str, dict[int, int]] = {}  # loop -> agent -> command packets lost so far
        self._rate_tail: dict[str, tuple] = {}  # loop -> the last second's (steps, counts); "window": (steps, s)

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
        s, L, N = check_shapes(source(r0, end))
        if L != end - r0 or N != self.n:
            raise ValueError(f"series: window of rows [{r0}, {end}) has {L} rows and {N} agents, "
                             f"expected {end - r0} and {self.n}")
        bad = first_bad_row(s, L)
        if bad == 0 and r0 == 0:
            raise ValueError("series: the first row already has a non-finite state (t/pos/quat/...)")
        n = bad if bad < L else (L if final else L - 1)
        t = s["t"][:n].astype(np.float64)
        check_time(t, r0, self._t_before)
        last = final or bad < L
        if self._rec is None:
            yield from self._open(s, t, n)
        yield
        yield from self._window(s, r0, n, last, t)
        if bad < L:
            self._rec.set_time("sim_time", duration=float(t[-1]))
            self._rec.set_time("step", sequence=(r0 + n - 1) * self._spr)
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
        try:
            complete = _has_footer(self._tmp)
        except OSError:
            complete = False
        if not complete:  # rerun only logs its write errors (a full disk): never publish that file
            needed = self._tmp.stat().st_size if self._tmp.exists() else 0
            self._tmp.unlink(missing_ok=True)
            raise OutputWriteError(self.path, _free_space_error(self._tmp.parent), needed or None,
                                   at_least=True)
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Drop the partial file."""
        if self._rec is not None:
            self._rec.disconnect()
        self._tmp.unlink(missing_ok=True)

    def written_bytes(self) -> int:
        """The size of the partial file so far (0 before it exists): the writer's progress."""
        try:
            return self._tmp.stat().st_size
        except OSError:
            return 0

    def stalled_on_full_disk(self) -> OutputWriteError:
        """Give up a writer that rerun left hanging on a full filesystem: drop the partial file
        without calling into rerun (which would wait too), take back rerun's exit hook (which waits
        for every sink), and say what happened."""
        needed = self.written_bytes()
        self._tmp.unlink(missing_ok=True)
        rr.unregister_shutdown()  # rerun's exit hook would wait for the hung writer: the process would never end
        return OutputWriteError(self.path, OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)), needed or None,
                                at_least=True)

    def disk_full(self) -> bool:
        """Whether the partial file's filesystem has (almost) no room left: < 1 MiB available."""
        try:
            st = os.statvfs(self._tmp.parent)
        except OSError:
            return False
        return st.f_bavail * st.f_frsize < (1 << 20)

    # -- the first window: layout, blueprint, static entities ---------------------------------

    def _open(self, s: Mapping[str, NDArray], t: NDArray, n: int) -> Iterator[None]:
        """The file, its saved blueprint and static entities, from the first window's arrays, in
        three pieces (the layout; the blueprint written with the file's header, ~70 ms at N = 4;
        the statics)."""
        N, geometry = self.n, self.geometry
        bp = self._layout(s, n)
        yield
        rec = rr.RecordingStream(self._ids[0], recording_id=self._ids[1])
        rec.save(self._tmp, default_blueprint=bp)
        self._rec = rec
        yield
        row_dt = self._row_dt or (float(np.median(np.diff(t))) if n > 1 else 1.0)
        self._stride = max(1, int(round(TRAIL_DT_S / row_dt)))
        self._per_update = max(1, int(round(TRAIL_UPDATE_S / (self._stride * row_dt))))
        st = self._statics
        st.archetype("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP)
        st.archetype("world/axes", rr.Arrows3D(vectors=0.5 * np.eye(3), colors=AXIS_COLORS, radii=rr.Radius.ui_points(1.5),
                                               labels=["x", "y", "z"]))
        shapes = geometry_statics(geometry)  # converted once, the same for every quad
        for i in range(N):
            for sub, name, values, descriptor in shapes:
                st.add(f"world/quad_{i}/{sub}", name, values, descriptor)

    def _layout(self, s: Mapping[str, NDArray], n: int, **pages) -> rrb.Blueprint:
        """Which entities the first window's arrays make, and the blueprint that shows them
        (``pages``: which tabs it opens on, :func:`~quavmj.outputs.rerun.blueprint.blueprint`)."""
        N = self.n
        budget = len(logged_rows(n, self.decimation))
        generic = sorted(k for k in s if not known(k) and per_agent(k, s[k], N))
        # held (piecewise-constant) arrays: no more changes than decimated rows in this window
        self._held = [k for k in generic if (changes(s[k][:n]).sum(axis=0) <= budget).all()]
        continuous = [k for k in generic if k not in self._held]
        probe = {k: v[:1] for k, v in s.items() if per_agent(k, v, N)}
        probe.update(derive(probe))
        self._entities = layout(probe, continuous)
        camera = self._camera
        if camera is None:  # the extent is all the camera needs
            camera = np.concatenate([s["pos"][:n].reshape(-1, 3)]
                                    + ([s["leader"][:n]] if "leader" in s else []))[::7]
        formation = None
        if "leader" in s and "ref_pos" in s:  # the eye follows the leader, framing the formation
            formation = np.asarray(s["ref_pos"][0] - s["leader"][0], float)
            camera = np.concatenate([np.asarray(s["leader"][:1], float), np.asarray(camera, float).reshape(-1, 3)])
        return blueprint(N, camera, self.geometry.extent, self._entities, self._held, self._settle,
                         network=self._has_links(s), formation=formation,
                         lost=any(k.startswith("dropped_") for k in s), control_hz=self._control_hz,
                         rates=tuple(grp for loop, grp in LOOPS if f"trigger_{loop}" in s or (
                             self._transmissions is not None and f"transmit_{loop}" in self._transmissions(0, 1))),
                         **pages)

    def _style(self, path: str, make: Callable[[], object]) -> None:
        """An entity's static style (an archetype), built once and sent with the next batch."""
        if path not in self._styled:
            self._statics.archetype(path, make())
            self._styled.add(path)

    def _times(self, t: NDArray, r0: int, rows: NDArray) -> Rows:
        """The entities to be logged at local ``rows`` of this window (one batch per set of rows)."""
        rows = np.asarray(rows, dtype=np.int64)
        return self._rows(t[rows], (r0 + rows) * self._spr)

    def _rows(self, times: NDArray, steps: NDArray) -> Rows:
        """The entities to be logged at these times and steps (shared by every entity logged there)."""
        key = np.asarray(steps, dtype=np.int64).tobytes()
        got = self._pending.get(key)
        if got is None:
            got = self._pending[key] = Rows(times, steps)
        return got

    def _flush(self) -> None:
        """Send what is collected, in one call."""
        send(self._rec, self._pending.values(), self._statics)
        self._pending = {}

    def _scalars(self, path: str, idx: Rows, values: NDArray, names: list[str], colors: list,
                 widths: list[float] | None = None, step: bool = False) -> None:
        """One entity, ``values`` (R, k) -> k series with static names and colors."""
        if path not in self._styled:
            self._statics.series_lines(path, names, colors, widths, step)
            self._styled.add(path)
        if len(values):
            idx.scalars(path, values)

    def _events(self, path: str, idx: Rows, values: NDArray, names: list[str], colors: list, size: float = 3.0,
                marker: str = "Circle") -> None:
        """Exact instants as markers (SeriesPoints), one series per column of ``values``."""
        if path not in self._styled:
            self._statics.series_points(path, names, colors, size, marker)
            self._styled.add(path)
        if len(values):
            idx.scalars(path, values)

    # -- one window ---------------------------------------------------------------------------

    def _window(self, s: Mapping[str, NDArray], r0: int, n: int, last: bool, t: NDArray) -> Iterator[None]:
        """Rows ``[r0, r0 + n)`` (local ``[0, n)``); ``last``: the window ends the recording."""
        g0 = -r0 % self.decimation  # first local row that is a multiple of the decimation
        rows = with_last(np.arange(g0, n, self.decimation), n, last)
        yield from self._world(s, r0, n, last, t, rows)
        self._flush()
        yield
        yield from self._plots(s, r0, n, last, t, rows)
        self._flush()
        yield
        yield from self._network(s, r0, n, last, t, rows)
        self._flush()


def _has_footer(path: Path) -> bool:
    """Whether ``path`` ends with rerun's footer, the last thing rerun writes (``rerun rrd verify``
    reports "Missing RRD footer" for a file whose writing failed)."""
    with open(path, "rb") as fh:
        fh.seek(0, os.SEEK_END)
        if fh.tell() < 12:
            return False
        fh.seek(-12, os.SEEK_END)
        return fh.read(8) == RRD_FOOTER_MAGIC


#: How an ``.rrd`` file rerun finished ends: the footer's magic and its version (4 bytes).
RRD_FOOTER_MAGIC = b"RRF2FOOT"


def _free_space_error(folder: Path) -> OSError:
    """What most likely cut the file: a full filesystem when it is (nearly) full, else an I/O error."""
    try:
        st = os.statvfs(folder)
        full = st.f_bavail * st.f_frsize < (64 << 20)
    except OSError:
        full = False
    if full:
        return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    return OSError(errno.EIO, "rerun could not finish the file (no footer: a write failed)")


