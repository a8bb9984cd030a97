"""A recording written in one go from a finished run's arrays (``write_recording``), and what a full disk is
said to be when it stops one."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

from numpy.typing import NDArray

from quavmj.outputs.rerun.geometry import QuadGeometry
from quavmj.outputs.rerun.recorder import Recorder
from quavmj.outputs.rerun.rows import (
    check_shapes,
)


def write_recording(
    path: str | os.PathLike,
    series: Mapping[str, NDArray],
    *,
    geometry: QuadGeometry | None = None,
    decimation: int = 10,
    settle_s: float | None = None,
    steps_per_row: int = 1,
    events: Mapping[str, NDArray] | None = None,
    control_hz: float | None = None,
    application_id: str = "quavmj",
    recording_id: str | None = None,
) -> Path:
    """Write ``series`` (the arrays of ``timeseries.npz``) to a .rrd file, atomically; return its path.

    Continuous signals are logged every ``decimation``-th row (and the last); held commands at the
    rows where they change; trigger instants and counts at every row where ``trigger_p`` /
    ``trigger_att`` is true. A diverged run (non-finite state) is cut before its first non-finite
    row, noted on the ``log`` entity. Everything is checked before a file is created (by the
    :class:`Recorder`, whose one final window this is). Headless: no viewer, no network.
    ``events`` (a run's ``transmit_<loop>`` arrays, one row per physics step) and ``steps_per_row``
    (its ``output.log_every``) give the transmissions at their exact steps (:class:`Recorder`);
    ``control_hz`` the time-driven rate the rate views name.
    """
    s, T, N = check_shapes(series)
    # one window: the camera and the trails' time step come from the whole (finite) series
    tx = None if events is None else (lambda k0, k1: {k: v[k0:k1] for k, v in events.items()})
    rec = Recorder(path, N, decimation=decimation, geometry=geometry, settle_s=settle_s, steps_per_row=steps_per_row,
                   transmissions=tx, control_hz=control_hz, application_id=application_id, recording_id=recording_id)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    try:
        rec.write(lambda r0, r1: {k: v[r0:r1] for k, v in s.items()}, T, final=True)
        return rec.close()
    except BaseException:
        rec.abort()
        raise


