"""The quavmj command: run, view, render, reproduce, compare, sweep, study, bench, cache, export, scenario.

Each subcommand is a thin layer over a Python function that the tests call
directly. Errors are one line on stderr (``quavmj: error: <key path>: ...``)
with a non-zero exit status and no traceback: 2 for bad input (argparse's
own errors included, and only the project's own input errors: ConfigError, CliError,
OutputDirError), 1 for a file that could not be written (a full disk) or an internal error (its
traceback saved to a file whose path is printed), 3 for a run that diverged, 4 for a constraint
violation under ``--strict``, 130 for a run stopped by Ctrl-C, SIGTERM or SIGHUP (partial results
written). Help texts are plain text: ``--help`` prints them as written.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
import tempfile
import time
import tomllib
import traceback
from pathlib import Path
from typing import Any, Callable, Sequence

from quavmj.errors import QuavmjError

__all__ = ["main", "parse_set"]

EXIT_FAILED, EXIT_INPUT, EXIT_DIVERGED, EXIT_VIOLATED, EXIT_INTERRUPTED = 1, 2, 3, 4, 130


class CliError(QuavmjError):
    """Bad command-line input; the message is printed as one line."""


class _Parser(argparse.ArgumentParser):
    """argparse with our error contract: one line, no usage block above it, exit 2."""

    def error(self, message: str):  # type: ignore[override]
        line = message.splitlines()[0] if message else "bad arguments"
        self.exit(EXIT_INPUT, f"quavmj: error: {line}; see {self.prog} --help\n")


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


class _Progress:
    """A tqdm bar on a terminal (nothing when quiet or when stderr is not a TTY) that can also say
    what happens after the loop (``phase``), where the bar would otherwise sit still."""

    def __init__(self, total: int, quiet: bool, desc: str):
        self.desc = desc
        self.bar = None
        if not quiet and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=desc, unit="step", unit_scale=True, leave=False, dynamic_ncols=True)
        self.tick = self.bar.update if self.bar is not None else None
        self.phase = self._phase if self.bar is not None else None

    def _phase(self, what: str) -> None:
        self.bar.set_description_str(f"{self.desc}: {what}")
        self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _progress(total: int, quiet: bool, desc: str) -> tuple[Callable[[int], None] | None, Callable[[], None]]:
    """``(tick, close)`` of a :class:`_Progress` (reproduce and sweep)."""
    shown = _Progress(total, quiet, desc)
    return shown.tick, shown.close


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


# --------------------------------------------------------------------------------------------


def default_out_dir(name: str, root: Path = Path("runs")) -> Path:
    """``runs/<scenario>-<YYYYmmdd-HHMMSS>`` (``-2``, ``-3`` … when that second is taken)."""
    base = root / f"{Path(name).stem}-{time.strftime('%Y%m%d-%H%M%S')}"
    out, i = base, 1
    while out.exists():
        i += 1
        out = base.with_name(f"{base.name}-{i}")
    return out


def cmd_run(args: argparse.Namespace) -> int:
    from quavmj.config.scenario import load_scenario
    from quavmj.simulation.runner import RecordingFailed, run

    overrides = parse_set(args.set or [])
    for flag, key in (("trigger", "controller.trigger"), ("observer", "controller.observer"),
                      ("init", "controller.init"), ("duration", "duration"), ("seed", "seed")):  # fmt: skip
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
        from quavmj.outputs.video import check_encoder, check_view

        check_view(scenario, VIDEO_WIDTH, VIDEO_HEIGHT, "formation")
        check_encoder()
    from quavmj.simulation.run_budget import scene_build_note

    note = scene_build_note(scenario.n)
    if note:  # the scene builds silently for minutes at such sizes
        print(f"quavmj: {note}", file=sys.stderr)
    display = _Progress(scenario.steps, args.quiet, scenario.name)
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
        path = _render(result.out_dir, result.out_dir / "video.mp4", VIDEO_WIDTH, VIDEO_HEIGHT, "formation", 30.0, 1.0,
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


def cmd_view(args: argparse.Namespace) -> int:
    path = Path(args.dir)
    if not path.exists():
        raise CliError(f"view: no such directory: {path}")
    recording = path if path.suffix == ".rrd" else path / "recording.rrd"
    if not recording.is_file():
        raise CliError(f"view: no recording at {recording} (run with --record)")
    from quavmj.outputs.recording import view

    view(path)
    return 0


VIDEO_WIDTH, VIDEO_HEIGHT = 640, 480  # quavmj run --video; quavmj render takes any size


def _render(run_dir: Path, out: Path, width: int, height: int, camera: str, fps: float, speed: float,
            quiet: bool, overlay: bool = True) -> Path:
    from quavmj.outputs.video import render_run

    bar = None
    if not quiet and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(desc="video", unit="frame", leave=False, dynamic_ncols=True)

    def tick(done: int, total: int) -> None:
        bar.total = total
        bar.update(done - bar.n)

    from quavmj.outputs.run_lock import locked_dir

    try:  # the video's directory is locked while it is written (a run writing there refuses it, and back)
        with locked_dir(out.parent) if out.parent.is_dir() else contextlib.nullcontext():
            return render_run(run_dir, out, width=width, height=height, camera=camera, fps=fps, speed=speed,
                              overlay=overlay, progress=tick if bar is not None else None)
    finally:
        if bar is not None:
            bar.close()


def cmd_render(args: argparse.Namespace) -> int:
    out = args.out if args.out is not None else Path(args.dir) / "video.mp4"
    path = _render(Path(args.dir), out, args.width, args.height, args.camera, args.fps, args.speed, args.quiet,
                   not args.no_overlay)
    if not args.quiet:
        print(f"wrote {path}")
    return 0


def cmd_scenario_keys(args: argparse.Namespace) -> int:
    from quavmj.config import reference

    if args.update is None:
        print(reference.markdown(), end="")
        return 0
    try:
        changed = reference.update_readme(args.update)
    except (OSError, ValueError) as err:
        raise CliError(f"--update: {err}") from None
    print(f"{args.update}: {'updated' if changed else 'up to date'}")
    return 0


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    from quavmj import __version__

    parser = _Parser(prog="quavmj", description=__doc__.split("\n")[0])
    parser.add_argument("--version", action="version", version=f"quavmj {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("run", help="run one scenario headless and write its results")
    p.add_argument("scenario", nargs="?", default="paper", help="a TOML file or a built-in name (paper, hover); default paper")
    p.add_argument("--out", type=Path, default=None,
                   help="output directory (scenario.toml, timeseries.npz, summary.json); default runs/<scenario>-<time>")
    p.add_argument("--force", action="store_true", help="write into an existing non-empty directory")
    p.add_argument("--trigger", choices=["aetm", "fixed", "time"],
                   help="when both loops transmit: aetm (the paper's adaptive event trigger), fixed (a fixed "
                        "threshold) or time (every control step); sets controller.trigger")
    p.add_argument("--observer", choices=["tgeso", "eso"],
                   help="disturbance observer of both loops: tgeso (the paper's time-varying gain) or eso "
                        "(fixed gain); sets controller.observer")
    p.add_argument("--init", choices=["warm", "cold"],
                   help="observer initialisation: warm (from the measured state) or cold (from zero); sets "
                        "controller.init")
    p.add_argument("--duration", type=float, help="simulated seconds; sets duration")
    p.add_argument("--seed", type=int, help="seed of every random draw of the run (wind turbulence); sets seed")
    p.add_argument("--record", action="store_true", help="also write recording.rrd (rerun)")
    p.add_argument("--strict", action="store_true", help="a constraint violation is fatal (exit 4)")
    p.add_argument("--mcap", action="store_true", help="also write run.mcap (ROS 2 messages; see quavmj export)")
    p.add_argument("--set", action="append", metavar="KEY.PATH=VALUE", help="override any scenario value (repeatable)")
    p.add_argument("--video", action="store_true",
                   help="also render DIR/video.mp4 (640x480, 30 fps, real time; needs quavmj[video]); see quavmj render")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("render", help="render a finished run's video offscreen from its logged states")
    p.add_argument("dir", type=Path, help="a run directory (quavmj run --out DIR)")
    p.add_argument("--out", type=Path, default=None, help="the mp4 to write (default DIR/video.mp4)")
    p.add_argument("--camera", default="formation",
                   help="formation (frames the whole formation, default), top, or agent:<i> (follows agent i)")
    p.add_argument("--width", type=int, default=640, help="frame width in px (even; default 640)")
    p.add_argument("--height", type=int, default=480, help="frame height in px (even; default 480)")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second of video (default 30)")
    p.add_argument("--speed", type=float, default=1.0, help="simulated seconds per second of video (default 1: real time)")
    p.add_argument("--no-overlay", action="store_true",
                   help="no text on the frames (default: time, worst tracking error, the run's events)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no message")
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("view", help="open a run's recording.rrd in the rerun viewer")
    p.add_argument("dir", type=Path, help="a run directory written with --record (or a .rrd file)")
    p.set_defaults(func=cmd_view)

    # reproduce, sweep and bench live in their own modules; only the one asked for is imported
    # (a CLI start stays light, and one subcommand's dependencies never break another's).
    chosen = _chosen_command(argv)
    for name, (module, help_) in _EXTRA_COMMANDS.items():
        sp = sub.add_parser(name, help=help_)
        if name == chosen:
            importlib.import_module(module).add_cli(sp)

    p = sub.add_parser("scenario", help="about scenario files: 'quavmj scenario keys' lists every key")
    what = p.add_subparsers(dest="what", required=True, metavar="WHAT")
    k = what.add_parser("keys", help="every scenario key with its type, default, unit and meaning, and the "
                                     "allowed kinds (Markdown, generated from the dataclasses)")
    k.add_argument("--update", type=Path, metavar="PAGE", nargs="?", const=Path("docs/scenario.md"), default=None,
                   help="rewrite the generated block of this page instead of printing (default docs/scenario.md, "
                        "from the repository root)")
    k.set_defaults(func=cmd_scenario_keys)
    return parser


#: Subcommands defined by other modules: name -> (module with add_cli(parser), help).
_EXTRA_COMMANDS = {
    "reproduce": ("quavmj.studies.reproduce", "regenerate the paper's figures 3-19, Table 1 and the errata report"),
    "sweep": ("quavmj.studies.sweep", "run a Monte-Carlo or parameter sweep (local process pool or Ray)"),
    "bench": ("quavmj.studies.benchmark", "measure speed against bare MuJoCo"),
    "compare": ("quavmj.studies.compare", "the paper's controller beside the SE(3) and PID baselines"),
    "study": ("quavmj.studies.robustness", "the robustness atlas: where each controller breaks (resumable)"),
    "cache": ("quavmj.cache", "show the compiled-kernel cache; --prune removes unused versions"),
    "export": ("quavmj.outputs.mcap.cli", "write a finished run as MCAP (ROS 2 messages: Foxglove, PlotJuggler, rosbag)"),
}


def _chosen_command(argv: Sequence[str] | None) -> str | None:
    args = sys.argv[1:] if argv is None else list(argv)
    return next((a for a in args if not a.startswith("-")), None)


def main(argv: Sequence[str] | None = None) -> int:
    """The ``quavmj`` command (``argv`` default: the process's own arguments); its exit status."""
    code = _main(argv)
    if argv is None:  # the process ends next: spare it the final collections over numba's and scipy's
        import gc  # objects (1.5-2 s of a study's error exit here, 0.3 s frozen)

        gc.freeze()
    return code


def _main(argv: Sequence[str] | None) -> int:
    # Line by line even into a pipe or a file: a long command (bench, sweep) shows its rows as they come.
    reconfigure = getattr(sys.stdout, "reconfigure", None)
    if reconfigure is not None:
        reconfigure(line_buffering=True)
    os.environ.setdefault("RUST_LOG", "off")  # rerun's write errors are reported here, in one line
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    _one_line_warnings()
    from quavmj.config.schema import ConfigError
    from quavmj.outputs.files import OutputDirError
    from quavmj.stop_signals import stop_on_signals

    try:
        with stop_on_signals():  # SIGTERM, SIGHUP: as Ctrl-C (partial results, exit 130)
            return args.func(args)
    except (CliError, ConfigError, OutputDirError) as err:
        print(f"quavmj: error: {_one_line(err)}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt as err:
        why = f" by {err}" if str(err).startswith("SIG") else ""
        print(f"quavmj: interrupted{why}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as err:  # a full disk, an unreadable file: the file and the reason, no traceback
        print(f"quavmj: error: {_os_error_line(err)}", file=sys.stderr)
        return EXIT_FAILED
    except Exception as err:  # a bug of quavmj's, not the user's input: say so, keep the traceback
        where = _save_traceback()
        print(f"quavmj: internal error: {type(err).__name__}: {_one_line(err)}"
              f"{f' (traceback in {where})' if where else ''}; please report it", file=sys.stderr)
        return EXIT_FAILED


def _one_line_warnings() -> None:
    """quavmj's own warnings about the user's input (an ignored key) as ``quavmj: warning: ...``."""
    import warnings

    from quavmj.config.inert import InertKeyWarning

    shown = warnings.showwarning
    if getattr(shown, "quavmj", False):  # installed by an earlier main() of this process
        return

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, InertKeyWarning):
            print(f"quavmj: warning: {message}", file=sys.stderr)
        else:
            shown(message, category, filename, lineno, file, line)

    show.quavmj = True  # type: ignore[attr-defined]
    warnings.showwarning = show


def _one_line(err: BaseException) -> str:
    import subprocess

    if isinstance(err, subprocess.CalledProcessError):  # the child's own last words, not "returned 1"
        return _child_line(err)
    text = str(err)
    return text.splitlines()[0] if text else type(err).__name__


def _child_line(err) -> str:
    """``a subprocess (python -c …) exited 1: ModuleNotFoundError: No module named 'x'``: the last
    non-blank line the child wrote on stderr (a traceback's last line is its error)."""
    cmd = err.cmd if isinstance(err.cmd, (list, tuple)) else [str(err.cmd)]
    prog = Path(str(cmd[0])).name if cmd else "?"
    shown = " ".join([prog, *(str(c) for c in cmd[1:2])]) + (" …" if len(cmd) > 2 else "")
    stderr = err.stderr.decode(errors="replace") if isinstance(err.stderr, bytes) else (err.stderr or "")
    last = next((line.strip() for line in reversed(stderr.splitlines()) if line.strip()), "")
    return f"a subprocess ({shown}) exited {err.returncode}" + (f": {last}" if last else " (no message on stderr)")


def _os_error_line(err: OSError) -> str:
    """``cannot read FILE: No such file or directory`` and the like, from any OSError."""
    from quavmj.outputs.files import OutputWriteError

    if isinstance(err, OutputWriteError) or not err.filename:
        return _one_line(err) if err.strerror is None or isinstance(err, OutputWriteError) else err.strerror
    return f"{err.filename}: {err.strerror or _one_line(err)}"


def _save_traceback() -> str | None:
    """Write the current exception's traceback to a new file in the temp directory; its path."""
    try:
        fd, path = tempfile.mkstemp(prefix="quavmj-internal-error-", suffix=".txt")
        with os.fdopen(fd, "w") as fh:
            fh.write(f"quavmj {' '.join(sys.argv[1:])}\n\n")
            traceback.print_exc(file=fh)
        return path
    except OSError:
        return None

if __name__ == "__main__":
    sys.exit(main())
