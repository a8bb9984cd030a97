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
import importlib
import os
import sys
from typing import Sequence

from quavmj import __version__
from quavmj.cli.errors import (
    EXIT_FAILED,
    EXIT_INPUT,
    EXIT_INTERRUPTED,
    CliError,
    one_line,
    one_line_warnings,
    os_error_line,
    save_traceback,
)

__all__ = ["COMMANDS", "build_parser", "main"]


class _Parser(argparse.ArgumentParser):
    """argparse with our error contract: one line, no usage block above it, exit 2."""

    def error(self, message: str):  # type: ignore[override]
        line = message.splitlines()[0] if message else "bad arguments"
        self.exit(EXIT_INPUT, f"quavmj: error: {line}; see {self.prog} --help\n")


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The ``quavmj`` parser; only the subcommand named in ``argv`` gets its arguments (its module
    imported): the start stays light and one command's dependencies never break another."""
    parser = _Parser(prog="quavmj", description=__doc__.split("\n")[0])
    parser.add_argument("--version", action="version", version=f"quavmj {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    # One module per command, and only the one asked for is imported: a CLI start stays light, and
    # one command's dependencies never break another's (the reason these imports are at call time).
    chosen = _chosen_command(argv)
    for name, help_ in COMMANDS.items():
        sp = sub.add_parser(name, help=help_)
        if name == chosen:
            importlib.import_module(f"quavmj.cli.{name}").add_cli(sp)
    return parser


#: The commands, in the order ``--help`` lists them: name -> help; ``quavmj.cli.<name>.add_cli`` defines
#: each one's arguments.
COMMANDS = {
    "run": "run one scenario headless and write its results",
    "render": "render a finished run's video offscreen from its logged states",
    "view": "open a run's recording.rrd in the rerun viewer",
    "reproduce": "regenerate the paper's figures 3-19, Table 1 and the errata report",
    "sweep": "run a Monte-Carlo or parameter sweep (local process pool or Ray)",
    "bench": "measure speed against bare MuJoCo",
    "compare": "the paper's controller beside the SE(3) and PID baselines",
    "study": "the robustness atlas: where each controller breaks (resumable)",
    "cache": "show the compiled-kernel cache; --prune removes unused versions",
    "export": "write a finished run as MCAP (ROS 2 messages: Foxglove, PlotJuggler, rosbag)",
    "scenario": "about scenario files: 'quavmj scenario keys' lists every key",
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
    one_line_warnings()
    from quavmj.config.schema import ConfigError
    from quavmj.outputs.rundir.files import OutputDirError
    from quavmj.processes.stop_signals import stop_on_signals

    try:
        with stop_on_signals():  # SIGTERM, SIGHUP: as Ctrl-C (partial results, exit 130)
            return args.func(args)
    except (CliError, ConfigError, OutputDirError) as err:
        print(f"quavmj: error: {one_line(err)}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt as err:
        why = f" by {err}" if str(err).startswith("SIG") else ""
        print(f"quavmj: interrupted{why}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as err:  # a full disk, an unreadable file: the file and the reason, no traceback
        print(f"quavmj: error: {os_error_line(err)}", file=sys.stderr)
        return EXIT_FAILED
    except Exception as err:  # a bug of quavmj's, not the user's input: say so, keep the traceback
        where = save_traceback()
        print(f"quavmj: internal error: {type(err).__name__}: {one_line(err)}"
              f"{f' (traceback in {where})' if where else ''}; please report it", file=sys.stderr)
        return EXIT_FAILED
