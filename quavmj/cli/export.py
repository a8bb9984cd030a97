"""``quavmj export DIR --mcap FILE``: a finished run as MCAP (registered in quavmj.cli)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

__all__ = ["add_cli"]


def add_cli(parser) -> None:
    """Arguments of ``quavmj export`` (registered by :mod:`quavmj.cli.entry`)."""
    parser.add_argument("dir", type=Path, help="a finished run directory (quavmj run --out DIR)")
    parser.add_argument("--mcap", type=Path, required=True, metavar="FILE",
                        help="the MCAP file to write (ROS 2 messages, CDR; opens in Foxglove and PlotJuggler)")
    parser.add_argument("--profile", default="crazyswarm2",
                        help="topic names: crazyswarm2 (/cf1/pose ..., default) or px4 (/px4_1/pose ...)")
    parser.add_argument("--quiet", action="store_true", help="no progress line, no message")
    parser.set_defaults(func=_cli)


class _Line:
    """A progress line on a terminal's stderr, redrawn at most 10 times a second."""

    def __init__(self, quiet: bool):
        self.on = not quiet and sys.stderr.isatty()
        self.last = 0.0

    def __call__(self, done: int, total: int) -> None:
        now = time.perf_counter()
        if self.on and (now - self.last > 0.1 or done == total):
            self.last = now
            print(f"\rexport: {done}/{total} rows ({100 * done / max(total, 1):.0f} %)", end="", file=sys.stderr,
                  flush=True)

    def close(self) -> None:
        if self.on:
            print("\r\033[K", end="", file=sys.stderr, flush=True)


def _control_every(run_dir: Path) -> int:
    """The run's controller period in physics steps, from its scenario (a missing file is the export's error)."""
    from quavmj.config.scenario import load_scenario
    from quavmj.simulation.controller_binding import scenario_control_every

    path = Path(run_dir) / "scenario.toml"
    return scenario_control_every(load_scenario(path)) if path.is_file() else 1


def _cli(args) -> int:
    from quavmj.outputs.mcap import check_available

    check_available()
    from quavmj.outputs.mcap.export import ExportError, export_run_dir
    from quavmj.outputs.mcap.topics import UnknownProfile

    line = _Line(args.quiet)
    t0 = time.perf_counter()
    try:
        counts = export_run_dir(args.dir, args.mcap, args.profile, progress=line,
                                control_every=_control_every(args.dir))
    except UnknownProfile as err:
        raise ExportError(f"--profile: {err}") from None
    finally:
        line.close()
    if not args.quiet:
        size = args.mcap.stat().st_size
        print(f"wrote {args.mcap} ({sum(counts.values())} messages on {len(counts)} topics, {size / 1e6:.1f} MB, "
              f"{time.perf_counter() - t0:.2f} s)")
    return 0
