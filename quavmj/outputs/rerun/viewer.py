"""Opening a recording in the rerun viewer, or printing the command that does.

Apart from the writer because it touches the machine, not the file: a ``rerun`` executable, a
display, a detached process.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import rerun as rr

__all__ = ["RERUN_VERSION", "VIEWER_BIND", "view"]

#: The rerun-sdk version that writes (and whose viewer opens) the recordings.
RERUN_VERSION: str = rr.__version__
#: Where the viewer ``quavmj view`` starts listens: this machine only.
VIEWER_BIND = "127.0.0.1"


def _rerun_exe() -> str | None:
    local = Path(sys.executable).parent / "rerun"
    return str(local) if local.is_file() else shutil.which("rerun")


def _has_display() -> bool:
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def view(run_dir: str | os.PathLike) -> Path:
    """Open ``run_dir/recording.rrd`` (or a .rrd path) in the rerun viewer, or print how to.

    The viewer is spawned detached when a ``rerun`` executable and a display exist; otherwise the
    exact command is printed, with the viewer version that reads the file.
    """
    p = Path(run_dir)
    path = p if p.suffix == ".rrd" else p / "recording.rrd"
    if not path.is_file():
        raise FileNotFoundError(f"view: no recording at {path} (run with --record)")
    exe = _rerun_exe()
    if exe is not None and _has_display():
        # The viewer also serves gRPC (for SDKs to connect to it), unauthenticated and by default on
        # every interface: bind it to loopback.
        subprocess.Popen([exe, "--bind", VIEWER_BIND, str(path)], start_new_session=True,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    else:
        why = "no display" if exe is not None else "no rerun executable found"
        print(f"rerun {path}\n# ({why}) run the command above on a machine with the rerun viewer "
              f"{RERUN_VERSION} (pip install 'rerun-sdk=={RERUN_VERSION}')")
    return path
