"""``quavmj run``: one scenario headless, its files, its one-screen summary."""

from __future__ import annotations

import argparse
import sys
import time
import tomllib
from pathlib import Path
from typing import Any, Sequence

from quavmj.cli.errors import EXIT_DIVERGED, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_VIOLATED, CliError
from quavmj.cli.progress import Progress
from quavmj.cli.render import VIDEO_HEIGHT, VIDEO_WIDTH, render


def parse_set(items: Sequence[str]) -> dict[str, Any]:
    """``["a.b=1", "c=fixed"]`` -> ``{"a.b": 1, "c": "fixed"}``; values are TOML, bare words strings."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise CliError(f"--set {item!r}: expected key.path=value")
        try:
            value = tomllib.loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()
        out[key] = value
    return out


def _fmt(x: float | None, scale: float = 1.0, spec: str = ".2f") -> str:
    return "-" if x is None else format(x * scale, spec)


def format_summary(summary: dict[str, Any], out_dir: Path | None) -> str:
    """The one-screen report printed after a run."""
    lines = [
        f"{summary['scenario']}: {summary['status']}"
        + (f" - {summary['message']}" if summary["message"] else "")
        + f"  ({summary['sim_s']:.2f} s simulated in {summary['wall_s']:.2f} s wall"
        + (f" after {summary['compile_s']:.1f} s compiling" if (summary.get("compile_s") or 0) >= 1 else "") + ", "
        f"{_fmt(summary['real_time_factor'], spec='.1f')}x real time, {summary['loop']} loop)",
        f"tracking error after {summary.get('settle_s_used', summary['settle_s']):g} s and the tightest constraint "
        "margins (SI units, as in summary.json):",
        "  agent (QUAV)   rms [m]   max [m] | pos [m] vel [m/s] att [rad] rate [rad/s] | tx_p  tx_att | sat [steps]",
    ]
    for a in summary["agents"]:
        m = a["min_margin"]
        lines.append(
            f"  {a['agent']:>5} ({a['agent'] + 1:>2}) {_fmt(a['rms_track_err'], spec='.5f'):>9}"
            f" {_fmt(a['max_track_err'], spec='.5f'):>9} | {_fmt(m['p1'], spec='.3f'):>7} {_fmt(m['p2'], spec='.3f'):>9}"
            f" {_fmt(m['att1'], spec='.3f'):>9} {_fmt(m['att2'], spec='.3f'):>11} |"
            f" {a['triggers_p'] if a['triggers_p'] is not None else '-':>5} {a['triggers_att'] if a['triggers_att'] is not None else '-':>7}"
            f" | {a['saturated_steps']}"
        )
    lines.append("constraints held" if summary["constraints_held"] else "constraints VIOLATED (see summary.json)")
    if summary.get("saturated"):
        lines.append("actuator saturation occurred (sat = clipped steps per agent)")
    if out_dir is not None:
        lines.append(f"wrote {out_dir}/")
    return "\n".join(lines)


def settle_warning(summary: dict[str, Any]) -> str:
    """What to say when the run ended before ``output.settle_s`` (empty when it did not)."""
    used, asked = summary.get("settle_s_used"), summary["settle_s"]
    if used is None or used == asked:
        return ""
    return (f"output.settle_s = {asked:g} s is not shorter than the run ({summary['sim_s']:g} s): the tracking "
            f"metrics are over its second half, from t = {used:g} s (settle_s_used in summary.json)")


def default_out_dir(name: str, root: Path = Path("runs")) -> Path:
    """``runs/<scenario>-<YYYYmmdd-HHMMSS>`` (``-2``, ``-3`` … when that second is taken)."""
    base = root / f"{Path(name).stem}-{time.strftime('%Y%m%d-%H%M%S')}"
    out, i = base, 1
    while out.exists():
        i += 1
        out = base.with_name(f"{base.name}-{i}")
    return out


def cmd_run(args: argparse.Namespace) -> int:
    """``quavmj run``: one scenario with the flags applied as overrides; the files, the summary and the exit
    code of the run's status (0 ok, 3 diverged, 4 violated, 130 interrupted, 1 a recording failed)."""
    from quavmj.config.scenario import load_scenario
    from quavmj.simulation.result import RecordingFailed
    from quavmj.simulation.runner import run

    overrides = parse_set(args.set or [])
    for flag, key in (("trigger", "controller.trigger"), ("observer", "controller.observer"),
                      ("init", "controller.init"), ("duration", "duration"), ("seed", "seed")):
        value = getattr(args, flag)
        if value is not None:
            overrides[key] = value
    if args.record:
        overrides["output.record"] = True
    if args.strict:
        overrides["safety.strict"] = True
    if args.mcap:
        overrides["output.mcap"] = True
    scenario = load_scenario(args.scenario, overrides)
    out = args.out
    if out is None:  # never compute for nothing: a default directory, said before the run starts
        out = default_out_dir(scenario.name)
        print(f"quavmj: writing to {out}/ (no --out given)", file=sys.stderr)
    if args.video:  # bad video input (and a missing encoder) before the run, not after it
        from quavmj.outputs.video.render import check_encoder, check_view

        check_view(scenario, VIDEO_WIDTH, VIDEO_HEIGHT, "formation")
        check_encoder()
    from quavmj.simulation.run_budget import scene_build_note

    note = scene_build_note(scenario.n)
    if note:  # the scene builds silently for minutes at such sizes
        print(f"quavmj: {note}", file=sys.stderr)
    display = Progress(scenario.steps, args.quiet, scenario.name)
    recording_failed = ""
    try:
        result = run(scenario, out_dir=out, force=args.force, progress=display.tick, phase=display.phase)
    except RecordingFailed as err:  # removed; the npz and summary are written: report them, then fail
        result, recording_failed = err.result, str(err)
    finally:
        display.close()
    warning = settle_warning(result.summary)
    if warning:
        print(f"quavmj: warning: {warning}", file=sys.stderr)
    if not args.quiet:
        print(format_summary(result.summary, result.out_dir))
    if recording_failed:
        print(f"quavmj: error: {recording_failed}", file=sys.stderr)
        return EXIT_FAILED
    if args.video and result.status != "interrupted":
        path = render(result.out_dir, result.out_dir / "video.mp4", VIDEO_WIDTH, VIDEO_HEIGHT, "formation", 30.0, 1.0,
                       args.quiet)
        if not args.quiet:
            print(f"wrote {path}")
    if result.status == "diverged":
        print(f"quavmj: error: {result.message}", file=sys.stderr)
        return EXIT_DIVERGED
    if result.status == "interrupted":
        print(f"quavmj: {result.message} (partial results written)", file=sys.stderr)
        return EXIT_INTERRUPTED
    if result.status == "violated":
        print(f"quavmj: error: {result.message}", file=sys.stderr)
        return EXIT_VIOLATED
    return 0


def add_cli(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``quavmj run`` (registered by :mod:`quavmj.cli.entry`)."""
    parser.add_argument("scenario", nargs="?", default="paper", help="a TOML file or a built-in name (paper, hover); default paper")
    parser.add_argument("--out", type=Path, default=None,
                   help="output directory (scenario.toml, timeseries.npz, summary.json); default runs/<scenario>-<time>")
    parser.add_argument("--force", action="store_true", help="write into an existing non-empty directory")
    parser.add_argument("--trigger", choices=["aetm", "fixed", "time"],
                   help="when both loops transmit: aetm (the paper's adaptive event trigger), fixed (a fixed "
                        "threshold) or time (every control step); sets controller.trigger")
    parser.add_argument("--observer", choices=["tgeso", "eso"],
                   help="disturbance observer of both loops: tgeso (the paper's time-varying gain) or eso "
                        "(fixed gain); sets controller.observer")
    parser.add_argument("--init", choices=["warm", "cold"],
                   help="observer initialisation: warm (from the measured state) or cold (from zero); sets "
                        "controller.init")
    parser.add_argument("--duration", type=float, help="simulated seconds; sets duration")
    parser.add_argument("--seed", type=int, help="seed of every random draw of the run (wind turbulence); sets seed")
    parser.add_argument("--record", action="store_true", help="also write recording.rrd (rerun)")
    parser.add_argument("--strict", action="store_true", help="a constraint violation is fatal (exit 4)")
    parser.add_argument("--mcap", action="store_true", help="also write run.mcap (ROS 2 messages; see quavmj export)")
    parser.add_argument("--set", action="append", metavar="KEY.PATH=VALUE", help="override any scenario value (repeatable)")
    parser.add_argument("--video", action="store_true",
                   help="also render DIR/video.mp4 (640x480, 30 fps, real time; needs quavmj[video]); see quavmj render")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    parser.set_defaults(func=cmd_run)
