"""The plot half of a recording's window: per-agent time series, held commands, transmissions.

:class:`PlotEntities` is mixed into :class:`~quavmj.outputs.rerun.recorder.Recorder` (whose stream,
styles and time columns it uses); the entities it fills are chosen by ``layout`` on
the first window. Transmissions are logged at exactly their steps: as the raster
``plots/transmissions/quad_i/<loop>`` (one marker per transmission, at y = i +- 0.2) and as the
cumulative counts ``plots/quad_i/triggers/count/<loop>`` (ending at the run's last step); and as
a rate, ``plots/transmission_rate/<loop>`` (per agent, over a sliding :data:`RATE_WINDOW_S`).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from numpy.typing import NDArray

from quavmj.outputs.rerun.layout import AGENT, AXES, AXIS_COLORS, agent_color, dark, derive, known, per_agent
from quavmj.outputs.rerun.rows import changes

__all__ = ["PlotEntities", "LOOPS", "RASTER_OFFSET", "RATE_WINDOW_S"]

#: The paper's controller's loops: flag array suffix and the name they are shown by.
LOOPS = (("p", "position"), ("att", "attitude"))
#: Raster rows: agent i's position loop at y = i + offset, its attitude loop at y = i - offset.
RASTER_OFFSET = 0.2
#: A command packet the radio lost (``network.command_link = "radio"``), on the raster: a black
#: cross on a row of its own, between the loop's transmissions and the agent's line (at 5 % loss the
#: attitude loop loses ~50 packets a second: crosses on the transmissions' row covered them, and
#: red ones read as agent 3's transmissions).
LOST_COLOR, LOST_OFFSET = (0, 0, 0, 255), 0.1
#: The transmission rate is counted over this much of the run before each logged row [s] (a raster
#: cannot show a rate: over 40 s, 2 % and 72 % of the steps both draw as solid lines).
RATE_WINDOW_S = 1.0


class PlotEntities:
    """``plots/...`` of one window (a part of :class:`~quavmj.outputs.rerun.recorder.Recorder`)."""

    def _held_rows(self, changed: NDArray[np.bool_], rows: NDArray) -> NDArray:
        """A held signal's rows in this window: its change rows when that is no more rows than
        decimating (the exact staircase; the window's first row, always a "change", is not
        counted), else the decimated ``rows``."""
        return np.flatnonzero(changed) if np.count_nonzero(changed) <= len(rows) + 1 else rows

    def _exact(self, key: str, r0: int, n: int, t: NDArray):
        """The physics steps of rows ``[r0, r0 + n)`` (``[r0 s, (r0 + n) s)``, ``s`` steps per row)
        in the run's every-step array ``key`` (``transmit_<loop>``, ``lost_<loop>``, ``link_lost``):
        ``(flags (K, M) bool, steps (K,), times (K,))``, or None when the recorder has no such array."""
        if self._transmissions is None:
            return None
        spr = self._spr
        k0 = r0 * spr
        f = self._transmissions(k0, (r0 + n) * spr).get(key)
        if f is None:
            return None
        steps = k0 + np.arange(len(f))
        h = (t[1] - t[0]) / spr if n > 1 else (self._row_dt or spr) / spr
        return np.asarray(f, bool), steps, steps * h

    def _loop_flags(self, s, loop: str, r0: int, n: int, t: NDArray):
        """This window's transmissions of ``loop``: ``(flags (K, N), steps (K,), times (K,), step of
        each row (n,) as an index into flags)``, or None. From the run's every-step flags when the
        recorder has them (rows ``[r0, r0 + n)`` cover physics steps ``[r0 s, (r0 + n) s)``, ``s``
        steps per row), else from the rows' own ``trigger_<loop>``."""
        got = self._exact(f"transmit_{loop}", r0, n, t)
        if got is not None:
            f, steps, times = got
            return f, steps, times, np.minimum(np.arange(n) * self._spr, len(f) - 1)
        if f"trigger_{loop}" not in s:
            return None
        f = s[f"trigger_{loop}"][:n].astype(bool)
        return f, (r0 + np.arange(n)) * self._spr, t[:n], np.arange(n)

    def _plots(self, s, r0: int, n: int, last: bool, t: NDArray, r: NDArray) -> Iterator[None]:
        N = self.n
        chg: dict[str, NDArray] = {}
        counts: dict[str, NDArray] = {}
        sent: dict[str, tuple] = {}
        for loop, _ in LOOPS:
            got = self._loop_flags(s, loop, r0, n, t)
            if got is None:
                continue
            f, steps, times, row_at = got  # the count at a row: transmissions up to its step
            c = np.cumsum(f, axis=0, dtype=np.int64)[row_at] + self._counts.get(loop, 0)
            m = np.ones_like(c, dtype=bool)
            m[1:] = c[1:] != c[:-1]
            m[-1] |= last
            chg[f"count_{loop}"] = m
            counts[loop] = c
            if len(r):
                self._rate(loop, f, steps, np.zeros(N, np.int64) + self._counts.get(loop, 0), t, r0, r)
            self._counts[loop] = self._counts.get(loop, 0) + f.sum(axis=0, dtype=np.int64)
            sent[loop] = (f, steps, times)
        lost_steps = {loop: got for loop, _ in LOOPS if (got := self._exact(f"lost_{loop}", r0, n, t)) is not None}
        for key in self._held + ["thrust", "torque"]:
            if key in s:
                chg[key] = changes(s[key][:n], last)
        dec = {k: v[r] for k, v in s.items() if per_agent(k, v, N)}  # one gather per array
        dec.update(derive(dec))
        idx_dec = self._times(t, r0, r)
        for i in range(N):
            P, c = f"plots/quad_{i}", agent_color(i)
            a = {k: v[:n, i] for k, v in s.items() if per_agent(k, v, N)}  # every row
            ch = {k: m[:, i] for k, m in chg.items()}
            for p in self._entities if len(r) else ():
                vals = np.empty((len(r), len(p.cols)))
                for j, col in enumerate(p.cols):
                    vals[:, j] = dec[col.key][:, i].reshape(len(r), -1)[:, 0 if col.comp is None else col.comp]
                self._scalars(f"{P}/{p.path}", idx_dec, vals, [col.name for col in p.cols],
                              [c if col.color == AGENT else col.color for col in p.cols],
                              [col.width for col in p.cols])
            self._commands(a, ch, P, c, t, r0, r)
            for loop, grp in LOOPS:
                if loop in counts:
                    rows = self._held_rows(ch[f"count_{loop}"], r)
                    self._scalars(f"{P}/triggers/count/{grp}", self._times(t, r0, rows),
                                  counts[loop][rows, i].astype(float), [f"{grp} transmissions"],
                                  [c if loop == "p" else dark(c)], step=True)
                    f, steps, times = sent[loop]
                    if last and len(steps) and steps[-1] > (r0 + n - 1) * self._spr:  # the steps after the last row
                        self._scalars(f"{P}/triggers/count/{grp}", self._rows(times[-1:], steps[-1:]),
                                      self._counts[loop][i:i + 1, None].astype(float), [], [])
                    k = np.flatnonzero(f[:, i])
                    y = i + (RASTER_OFFSET if loop == "p" else -RASTER_OFFSET)
                    exact = self._rows(times[k], steps[k])
                    self._events(f"plots/transmissions/quad_{i}/{grp}", exact, np.full(len(k), y),
                                 [f"agent {i} {grp}"], [c if loop == "p" else dark(c)], size=1.5)
                    where = self._lost_at(a, lost_steps.get(loop), loop, i, t, r0)
                    if where is not None:  # the radio command link lost some: a cross at each
                        y_lost = i + (LOST_OFFSET if loop == "p" else -LOST_OFFSET)
                        self._events(f"plots/transmissions/quad_{i}/{grp}_lost", where,
                                     np.full(where.n, y_lost), [f"agent {i} {grp} lost"], [LOST_COLOR], size=2.5,
                                     marker="Cross")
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

    def _rate(self, loop: str, f: NDArray, steps: NDArray, before: NDArray, t: NDArray, r0: int, r: NDArray) -> None:
        """``plots/transmission_rate/<loop>``: each agent's transmissions of the last
        :data:`RATE_WINDOW_S` over that window, per second, at the decimated rows ``r`` (the first
        second counts from t = 0: a ramp, not a spike). ``f`` (K, N): this window's flags at
        ``steps``; ``before`` (N,): the transmissions before them; the cumulative counts of the last
        window's tail are kept for the next."""
        spr = self._spr
        if "window" not in self._rate_tail:  # fixed on the first window: every window divides alike
            h = (t[1] - t[0]) / spr if len(t) > 1 else (self._row_dt or spr) / spr
            W = max(1, int(round(RATE_WINDOW_S / h)))  # the window in physics steps
            self._rate_tail["window"] = (W, W * h)
        W, span = self._rate_tail["window"]
        prev_steps, prev_cum = self._rate_tail.get(loop, (np.zeros(0, np.int64), np.zeros((0, self.n), np.int64)))
        all_steps = np.concatenate([prev_steps, steps])
        all_cum = np.concatenate([prev_cum, before + np.cumsum(f, axis=0, dtype=np.int64)])
        at = (r0 + np.asarray(r, np.int64)) * spr

        def upto(k: NDArray) -> NDArray:  # transmissions at steps <= k
            j = np.searchsorted(all_steps, k, side="right") - 1
            return np.where((j >= 0)[:, None], all_cum[np.maximum(j, 0)], 0)

        rate = (upto(at) - upto(at - W)) / span
        keep = all_steps > all_steps[-1] - W - 2 * spr if len(all_steps) else all_steps.astype(bool)
        self._rate_tail[loop] = (all_steps[keep], all_cum[keep])
        grp = dict(LOOPS)[loop]
        colors = [agent_color(i) if loop == "p" else dark(agent_color(i)) for i in range(self.n)]
        self._scalars(f"plots/transmission_rate/{grp}", self._times(t, r0, r), rate,
                      [f"agent {i} {grp} (1/s)" for i in range(self.n)], colors, [1.5] * self.n)

    def _lost_at(self, a, exact, loop: str, i: int, t: NDArray, r0: int):
        """Agent i's lost command packets of ``loop`` in this window, as the rows to log them at:
        each at its physics step from the run's every-step ``lost_<loop>`` (``exact``), else at each
        logged row where the cumulative ``dropped_<loop>`` grew (one cross for all the packets lost
        since the row before: fewer than lost when rows are several steps apart). None: no radio."""
        if exact is not None:
            f, steps, times = exact
            k = np.flatnonzero(f[:, i])
            return self._rows(times[k], steps[k])
        lost = a.get(f"dropped_{loop}")
        if lost is None:
            return None
        k = np.flatnonzero(np.diff(lost, prepend=self._dropped.get(loop, {}).get(i, 0)) > 0)
        self._dropped.setdefault(loop, {})[i] = int(lost[-1])
        return self._times(t, r0, k)

    def _commands(self, a, ch, P: str, c, t: NDArray, r0: int, r: NDArray) -> None:
        """Held thrust and torques (paper Figs 18-19); their transmissions are the raster's."""
        for key, names, colors in (("thrust", ["F (N)"], [c]),
                                   ("torque", [f"tau_{x} (N m)" for x in AXES], AXIS_COLORS)):
            if key in a:
                rows = self._held_rows(ch[key], r)
                self._scalars(f"{P}/commands/{key}", self._times(t, r0, rows), a[key][rows], names, colors, step=True)

