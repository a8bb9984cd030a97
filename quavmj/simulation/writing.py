"""What a run writes: its directory's files (each atomically, ``summary.json`` last as the mark of a complete run)
and the recording written while it steps."""

from __future__ import annotations

import importlib
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from quavmj.config.scenario import dump_scenario
from quavmj.outputs.rundir.files import write_atomic, write_npz_atomic
from quavmj.simulation import metrics
from quavmj.simulation.prepared import PreparedRun
from quavmj.simulation.result import Result

if TYPE_CHECKING:  # rerun is imported only by a run that records (start-up time)
    from quavmj.outputs.rerun.writer_thread import BackgroundRecorder


def insert_after(summary: dict[str, Any], key: str, **more: Any) -> dict[str, Any]:
    """``summary`` with ``more`` right after ``key`` (summary.json reads in the order it is written)."""
    out: dict[str, Any] = {}
    for k, v in summary.items():
        out[k] = v
        if k == key:
            out.update(more)
    out.update({k: v for k, v in more.items() if k not in out})
    return out


def stage_events(r: PreparedRun, k_end: int | None = None) -> dict[str, np.ndarray]:
    """The enabled stages' full-rate arrays (a report module's ``events``: each lost packet at its
    step), rows ``[0, k_end)``; without ``k_end`` every step's row, filled as the run steps."""
    out: dict[str, np.ndarray] = {}
    for stage, state in r.plan.with_states(r.states):
        fn = getattr(importlib.import_module(stage.report), "events", None) if stage.report else None
        if fn is not None:
            out.update(fn(r, state, r.sc.steps if k_end is None else k_end))
    return out


def background_recorder(r: PreparedRun, path: Path) -> BackgroundRecorder:
    """The recording, written while the run steps (see quavmj.outputs.rerun.writer_thread)."""
    from quavmj.outputs.rerun.recorder import Recorder
    from quavmj.outputs.rerun.writer_thread import BackgroundRecorder

    sc = r.sc
    every = sc.output.log_every
    leader = r.leader_pos[::200]  # where the formation will be: all the camera needs
    ref = leader[:, None, :] + r.idx.offsets[None]
    transmit = metrics.measured(r).transmit  # every step's flags: the rows handed over are complete
    lost = stage_events(r)  # views of the stages' every-step loss flags, filled as the loop steps
    loops = tuple(getattr(r.controller, "loops", ()))
    rec = Recorder(path, sc.n, decimation=sc.output.record_every, row_dt=every * sc.physics.timestep,
                   settle_s=min(sc.output.settle_s, sc.duration / 2),  # the settled views, as summary's settle_s_used
                   camera_points=np.concatenate([ref.reshape(-1, 3), leader]), steps_per_row=every,
                   control_hz=1.0 / (r.w.control_every * sc.physics.timestep),
                   transmissions=lambda k0, k1: {**{f"transmit_{loop}": transmit[k0:k1, :, j] for j, loop in enumerate(loops)},
                                                 **{k: v[k0:k1] for k, v in lost.items()}})
    return BackgroundRecorder(rec, lambda r0, r1: metrics.series(r, r0, r1), total_rows=r.log.pos.shape[0])


def write_outputs(result: Result, *, control_every: int, recording: bool = True) -> None:
    """Write a Result's files into ``result.out_dir``, each atomically.

    With ``recording`` (and ``output.record``) the recording is written from the series, beside
    the npz (both spend most of their time outside the GIL); ``run`` writes it while it steps
    instead. summary.json comes last, as the mark of a complete run. ``control_every``: the
    controller's period in physics steps (the MCAP export's control rate), as the run used it.
    """
    from concurrent.futures import ThreadPoolExecutor

    out = result.out_dir
    sc = result.scenario
    write_atomic(out / "scenario.toml", dump_scenario(sc))
    with ThreadPoolExecutor(max_workers=2) as pool:
        jobs = [pool.submit(write_npz_atomic, out / "timeseries.npz", {**result.series, **result.events})]
        if sc.output.record and recording:
            from quavmj.outputs.rerun.file import write_recording

            jobs.append(pool.submit(write_recording, out / "recording.rrd", result.series, decimation=sc.output.record_every,
                                    settle_s=min(sc.output.settle_s, sc.duration / 2),
                                    steps_per_row=sc.output.log_every, events=result.events))
        if sc.output.mcap:  # quavmj.outputs.mcap: the run as ROS 2 messages, from the same arrays
            from quavmj.outputs.mcap.export import MCAP_NAME, write_result

            jobs.append(pool.submit(write_result, result, out / MCAP_NAME, control_every))
        for job in jobs:
            job.result()
    write_atomic(out / "summary.json", json.dumps(result.summary, indent=2, allow_nan=False) + "\n")


