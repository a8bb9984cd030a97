"""The command's error contract: bad input is one line naming the key, exit 2; a bug keeps its traceback in a file."""

from __future__ import annotations

import os
import sys
import tempfile
import traceback
from pathlib import Path

from quavmj.errors import QuavmjError

__all__ = ["CliError", "EXIT_FAILED", "EXIT_INPUT", "EXIT_DIVERGED", "EXIT_VIOLATED", "EXIT_INTERRUPTED",
           "one_line", "one_line_warnings", "os_error_line", "save_traceback"]

#: Exit statuses: a failed write or an internal error, bad input, a diverged run, a constraint crossed
#: under --strict, a run stopped by Ctrl-C / SIGTERM / SIGHUP.
EXIT_FAILED, EXIT_INPUT, EXIT_DIVERGED, EXIT_VIOLATED, EXIT_INTERRUPTED = 1, 2, 3, 4, 130


class CliError(QuavmjError):
    """Bad command-line input; the message is printed as one line."""


def one_line_warnings() -> None:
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


def one_line(err: BaseException) -> str:
    """The first line of an error's message (a failed child process: its own last line), what the command
    prints."""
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


def os_error_line(err: OSError) -> str:
    """``cannot read FILE: No such file or directory`` and the like, from any OSError."""
    from quavmj.outputs.rundir.files import OutputWriteError

    if isinstance(err, OutputWriteError) or not err.filename:
        return one_line(err) if err.strerror is None or isinstance(err, OutputWriteError) else err.strerror
    return f"{err.filename}: {err.strerror or one_line(err)}"


def save_traceback() -> str | None:
    """Write the current exception's traceback to a new file in the temp directory; its path."""
    try:
        fd, path = tempfile.mkstemp(prefix="quavmj-internal-error-", suffix=".txt")
        with os.fdopen(fd, "w") as fh:
            fh.write(f"quavmj {' '.join(sys.argv[1:])}\n\n")
            traceback.print_exc(file=fh)
        return path
    except OSError:
        return None


