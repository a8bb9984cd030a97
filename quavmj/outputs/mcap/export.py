"""Export a run as MCAP: from a finished run directory, or from a run's Result as it is written.

``export_run_dir`` is ``quavmj export DIR --mcap FILE``; ``write_result`` is ``output.mcap = true``
(``quavmj run --mcap``), which writes ``DIR/run.mcap`` beside ``timeseries.npz``. Both write
through a temporary file renamed into place (quavmj.outputs.rundir.files), so a failure leaves nothing.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from quavmj.outputs.mcap.source import ArraySource, NpzSource
from quavmj.outputs.mcap.topics import RunInfo, profile
from quavmj.outputs.mcap.writer import write_mcap
from quavmj.outputs.rundir.files import OutputDirError, write_stream_atomic

__all__ = ["MCAP_NAME", "ExportError", "check_target", "export_run_dir", "run_info", "write_result"]

MCAP_NAME = "run.mcap"


class ExportError(OutputDirError):
    """The run directory or the target cannot be used; one line naming it."""


def check_target(path: Path) -> Path:
    """Refuse a target that is a directory or whose directory is missing or not writable."""
    path = Path(path)
    if path.is_dir():
        raise ExportError(f"--mcap {path}: is a directory")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ExportError(f"--mcap {path}: no such directory {parent}")
    if not os.access(parent, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        raise ExportError(f"--mcap {path}: not writable")
    return path


def run_info(sc, steps: int, keys: set[str], whole: Callable[[str], np.ndarray], control_every: int) -> RunInfo:
    """The RunInfo of scenario ``sc`` run for ``steps`` steps with arrays ``keys``, its controller
    called every ``control_every`` physics steps (the runner knows it; for a run directory,
    :func:`quavmj.simulation.controller_binding.scenario_control_every`)."""
    h = float(sc.physics.timestep)
    loops = tuple(sorted(k[len("transmit_"):] for k in keys if k.startswith("transmit_")))
    links = {"link_from", "link_to"} <= keys
    return RunInfo(n=int(sc.n), h=h, log_every=int(sc.output.log_every), control_every=int(control_every), steps=int(steps),
                   loops=loops, keys=frozenset(keys),
                   link_from=np.asarray(whole("link_from"), np.int64) if links else None,
                   link_to=np.asarray(whole("link_to"), np.int64) if links else None)


def export_run_dir(run_dir: str | Path, target: str | Path, topic_profile: str = "crazyswarm2",
                   progress: Callable[[int, int], None] | None = None, *, control_every: int) -> dict[str, int]:
    """``run_dir``'s logged run (scenario.toml, summary.json, timeseries.npz) as MCAP at ``target``; its
    controller was called every ``control_every`` physics steps (``scenario_control_every`` of the
    directory's scenario)."""
    from quavmj.config.scenario import load_scenario

    run_dir, target = Path(run_dir), Path(target)
    prof = profile(topic_profile)
    if not run_dir.is_dir():
        raise ExportError(f"export: no such directory: {run_dir}")
    for name in ("timeseries.npz", "summary.json", "scenario.toml"):
        if not (run_dir / name).is_file():
            raise ExportError(f"export: {run_dir} has no {name} (not a finished run directory)")
    check_target(target)
    summary = json.loads((run_dir / "summary.json").read_text())
    sc = load_scenario(run_dir / "scenario.toml")
    source = NpzSource(run_dir / "timeseries.npz")
    try:
        info = run_info(sc, int(summary["steps"]), source.keys(), source.whole, control_every)
        rows = source.shape("t")[0]
        if rows != info.rows:
            raise ExportError(f"export: {run_dir}: timeseries.npz has {rows} rows, summary.json's {info.steps} "
                              f"steps need {info.rows}")
        meta = {"scenario": str(summary.get("scenario", sc.name)), "status": str(summary.get("status", ""))}
        counts: dict[str, int] = {}
        write_stream_atomic(target, lambda fh: counts.update(write_mcap(fh, source, info, prof, metadata=meta,
                                                                         progress=progress)))
    finally:
        source.close()
    return counts


def write_result(result, path: str | Path, control_every: int) -> dict[str, int]:
    """A Result's run (its series and full-rate events, in memory) as MCAP at ``path``; its controller
    was called every ``control_every`` physics steps."""
    sc = result.scenario
    arrays = {**result.series, **result.events}
    source = ArraySource(arrays)
    info = run_info(sc, int(result.summary["steps"]), source.keys(), source.whole, control_every)
    prof = profile(sc.output.mcap_profile)
    meta = {"scenario": sc.name, "status": result.status}
    counts: dict[str, int] = {}
    write_stream_atomic(Path(path), lambda fh: counts.update(write_mcap(fh, source, info, prof, metadata=meta)))
    return counts
