"""``quavmj render``: a finished run's video, offscreen from its logged states."""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

VIDEO_WIDTH, VIDEO_HEIGHT = 640, 480  # quavmj run --video; quavmj render takes any size



def render(run_dir: Path, out: Path, width: int, height: int, camera: str, fps: float, speed: float,
            quiet: bool, overlay: bool = True) -> Path:
    """Render ``run_dir`` into ``out`` (a tqdm bar of frames on a terminal unless ``quiet``); the mp4's
    path. Shared by ``quavmj render`` and ``quavmj run --video``."""
    from quavmj.outputs.video.render import render_run

    bar = None
    if not quiet and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(desc="video", unit="frame", leave=False, dynamic_ncols=True)

    def tick(done: int, total: int) -> None:
        bar.total = total
        bar.update(done - bar.n)

    from quavmj.outputs.rundir.lock import locked_dir

    try:  # the video's directory is locked while it is written (a run writing there refuses it, and back)
        with locked_dir(out.parent) if out.parent.is_dir() else contextlib.nullcontext():
            return render_run(run_dir, out, width=width, height=height, camera=camera, fps=fps, speed=speed,
                              overlay=overlay, progress=tick if bar is not None else None)
    finally:
        if bar is not None:
            bar.close()


def cmd_render(args: argparse.Namespace) -> int:
    """``quavmj render``: the video next to the run (``DIR/video.mp4``) unless ``--out``; exit 0."""
    out = args.out if args.out is not None else Path(args.dir) / "video.mp4"
    path = render(Path(args.dir), out, args.width, args.height, args.camera, args.fps, args.speed, args.quiet,
                   not args.no_overlay)
    if not args.quiet:
        print(f"wrote {path}")
    return 0


def add_cli(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``quavmj render`` (registered by :mod:`quavmj.cli.entry`)."""
    parser.add_argument("dir", type=Path, help="a run directory (quavmj run --out DIR)")
    parser.add_argument("--out", type=Path, default=None, help="the mp4 to write (default DIR/video.mp4)")
    parser.add_argument("--camera", default="formation",
                   help="formation (frames the whole formation, default), top, or agent:<i> (follows agent i)")
    parser.add_argument("--width", type=int, default=640, help="frame width in px (even; default 640)")
    parser.add_argument("--height", type=int, default=480, help="frame height in px (even; default 480)")
    parser.add_argument("--fps", type=float, default=30.0, help="frames per second of video (default 30)")
    parser.add_argument("--speed", type=float, default=1.0, help="simulated seconds per second of video (default 1: real time)")
    parser.add_argument("--no-overlay", action="store_true",
                   help="no text on the frames (default: time, worst tracking error, the run's events)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no message")
    parser.set_defaults(func=cmd_render)
