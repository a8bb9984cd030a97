"""Headless video of a formation: MuJoCo's offscreen ``Renderer`` draws each frame, imageio encodes it.

``render_run`` renders a finished run directory from its logged states (``timeseries.npz``: no
re-simulation) into an mp4; ``FrameRenderer`` draws one frame of any state (the environments'
``render()``). The GL backend is MuJoCo's ``MUJOCO_GL``: ``egl`` (the default quavmj sets; Mesa's EGL
renders on the CPU without a GPU) or ``osmesa`` (Debian ``libosmesa6``). The offscreen buffer is sized to
the requested frame (``<visual><global offwidth offheight>``). Markers: the leader (red sphere), each
agent's reference y₀ + χ_i (green), and each agent's trail (the last two seconds of video); the text
overlay of ``quavmj.outputs.video.overlay`` (time, worst tracking error, the run's events).
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Callable

import numpy as np

from quavmj.config.scenario import Scenario, load_scenario
from quavmj.config.schema import ConfigError
from quavmj.outputs.rundir.files import finish_mp4
from quavmj.outputs.video.cameras import parse_camera
from quavmj.outputs.video.overlay import draw_overlay, overlay_lines, run_events
from quavmj.physics.scene import build_scene

__all__ = ["MAX_SIZE", "VideoError", "check_view", "check_encoder", "FrameRenderer", "finished_run", "render_run",
           "gl_backend"]

#: Largest frame side [px] quavmj asks of an offscreen buffer (Mesa's llvmpipe allows 8192; 4096 keeps a
#: frame's buffer under 100 MB).
MAX_SIZE = 4096

_LEADER_RGBA = np.array([0.9, 0.15, 0.1, 1.0], np.float32)
_REF_RGBA = np.array([0.1, 0.8, 0.2, 0.6], np.float32)
_TRAIL_RGBA = np.array([1.0, 0.85, 0.2, 0.9], np.float32)


class VideoError(ConfigError):
    """A video that cannot be made as asked (bad input, a missing GL backend or encoder): one line,
    the user's to fix (the CLI's exit 2, as for a bad scenario key)."""

    def __init__(self, message: str):
        super().__init__("", message)


def gl_backend() -> str:
    """The GL backend MuJoCo will use (``MUJOCO_GL``, empty when unset), read when checked, not at import."""
    return os.environ.get("MUJOCO_GL", "")


def check_view(sc: Scenario, width: int, height: int, camera: str) -> None:
    """VideoError for a frame size ≤ 0, above :data:`MAX_SIZE` or odd (H.264), or an unknown camera."""
    for name, v in (("width", width), ("height", height)):
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v <= 0:
            raise VideoError(f"{name}: must be a whole number of pixels > 0, got {v!r}")
        if v > MAX_SIZE:
            raise VideoError(f"{name}: {v} px is above the offscreen buffer's limit of {MAX_SIZE} px")
        if v % 2:
            raise VideoError(f"{name}: {v} px is odd (H.264 needs even frame sizes)")
    try:
        parse_camera(camera, sc.n)
    except ValueError as err:
        raise VideoError(str(err)) from None


def _missing_backend(err: Exception) -> VideoError:
    gl = gl_backend() or "(unset)"
    # MuJoCo fixes its backend when it is first imported: imported before quavmj set MUJOCO_GL, it took
    # its own default (GLFW, which needs a display) whatever MUJOCO_GL says now.
    chosen = getattr(sys.modules.get("mujoco.rendering.classic.gl_context"), "_MUJOCO_GL", None)
    if chosen is not None and chosen != gl_backend().lower().strip():
        return VideoError(f"no OpenGL for offscreen rendering: mujoco was imported with MUJOCO_GL="
                          f"{chosen or '(unset)'} before quavmj set MUJOCO_GL={gl}; import quavmj before "
                          f"mujoco, or set MUJOCO_GL in the environment")
    hint = {"egl": "install Mesa's EGL (apt-get install libegl1 libgl1-mesa-dri) or a GPU driver, or use MUJOCO_GL=osmesa",
            "osmesa": "install OSMesa (apt-get install libosmesa6)",
            }.get(gl, "set MUJOCO_GL=egl (Mesa EGL) or MUJOCO_GL=osmesa (apt-get install libosmesa6)")
    first = str(err).splitlines()[0] if str(err) else type(err).__name__
    return VideoError(f"no OpenGL for offscreen rendering with MUJOCO_GL={gl} ({first}): {hint}")


class FrameRenderer:
    """Frames of a scenario's formation at any state, offscreen.

    Args:
        sc: the scenario (its agents and airframe; the quads are drawn with their visual geoms).
        width, height: frame size [px]; camera: see :func:`quavmj.outputs.video.cameras.parse_camera`.
        trail: frames of trail behind each agent (the last ``trail`` calls of :meth:`frame`); extent: the
            formation camera's framing radius [m] (``None``: what it sees in each frame).
    """

    def __init__(self, sc: Scenario, width: int, height: int, camera: str = "formation", trail: int = 60,
                 extent: float | None = None) -> None:
        check_view(sc, width, height, camera)
        import mujoco

        from quavmj.simulation.scenario_scene import scene_config

        cfg = dataclasses.replace(scene_config(sc), visuals=True, actuation="actuators", collision=None)
        self.scene = build_scene(cfg)
        m = self.scene.model
        m.vis.global_.offwidth = max(int(width), int(m.vis.global_.offwidth))
        m.vis.global_.offheight = max(int(height), int(m.vis.global_.offheight))
        try:
            self.renderer = mujoco.Renderer(m, height=int(height), width=int(width), max_geom=10000)
        except Exception as err:  # GL platform missing or failing: say what to install
            raise _missing_backend(err) from None
        self.camera = parse_camera(camera, sc.n)
        self.cam = mujoco.MjvCamera()
        self.extent = extent
        self.trail_len = max(2, int(trail))
        self.trail: list[np.ndarray] = []
        self.width, self.height = int(width), int(height)
        self._mujoco = mujoco

    def _pose(self, pos: np.ndarray, quat: np.ndarray) -> None:
        s, d = self.scene, self.scene.data
        idx = s.qpos_adr[:, None] + np.arange(7)
        d.qpos[idx[:, :3]] = pos
        d.qpos[idx[:, 3:]] = quat
        self._mujoco.mj_kinematics(s.model, d)

    def _marker(self, kind, size, pos, rgba, mat=None) -> None:
        scn = self.renderer.scene
        if scn.ngeom >= scn.maxgeom:
            return
        g = scn.geoms[scn.ngeom]
        self._mujoco.mjv_initGeom(g, kind, np.asarray(size, float), np.asarray(pos, float),
                                  np.eye(3).reshape(-1) if mat is None else mat, rgba)
        scn.ngeom += 1

    def _line(self, a: np.ndarray, b: np.ndarray, width: float, rgba) -> None:
        scn = self.renderer.scene
        if scn.ngeom >= scn.maxgeom:
            return
        g = scn.geoms[scn.ngeom]
        mj = self._mujoco
        mj.mjv_initGeom(g, mj.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.eye(3).reshape(-1), rgba)
        mj.mjv_connector(g, mj.mjtGeom.mjGEOM_LINE, width, a, b)
        scn.ngeom += 1

    def frame(self, pos: np.ndarray, quat: np.ndarray, leader: np.ndarray, offsets: np.ndarray,
              t: float | None = None) -> np.ndarray:
        """The frame ``(height, width, 3) uint8`` of agents at ``pos (N,3)``, ``quat (N,4)`` with the leader at
        ``leader (3,)`` (references ``leader + offsets``); successive calls extend the trails."""
        pos, quat = np.asarray(pos, float), np.asarray(quat, float)
        self._pose(pos, quat)
        refs = leader[None, :] + offsets
        self.trail.append(pos.copy())
        del self.trail[:-self.trail_len]
        self.camera.place(self.cam, np.concatenate([pos, refs, leader[None]]), self.extent)
        r, mj = self.renderer, self._mujoco
        r.update_scene(self.scene.data, camera=self.cam)
        # the floor's reflection pass triples a frame's cost on a CPU renderer (llvmpipe: 96 -> 35 ms at 640x480)
        r.scene.flags[mj.mjtRndFlag.mjRND_REFLECTION] = False
        sphere = mj.mjtGeom.mjGEOM_SPHERE
        self._marker(sphere, [0.15, 0, 0], leader, _LEADER_RGBA)
        for ref in refs:
            self._marker(sphere, [0.08, 0, 0], ref, _REF_RGBA)
        for a, b in zip(self.trail[:-1], self.trail[1:]):
            for i in range(pos.shape[0]):
                self._line(a[i], b[i], 2.0, _TRAIL_RGBA)
        return r.render()

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel coordinates ``(M, 2)`` (column, row) of world ``points (M, 3)`` in the last frame's camera."""
        cam = self.renderer.scene.camera[0]  # the left eye of the stereo pair: the mono camera
        fwd = np.asarray(cam.forward, float)
        up = np.asarray(cam.up, float)
        right = np.cross(fwd, up)
        rel = np.asarray(points, float) - np.asarray(cam.pos, float)
        z = rel @ fwd
        half_h = cam.frustum_top  # at frustum_near
        half_w = half_h * self.width / self.height
        x = (rel @ right) / z * cam.frustum_near
        y = (rel @ up) / z * cam.frustum_near
        col = (x / half_w + 1) * 0.5 * self.width
        row = (1 - (y / half_h + 1) * 0.5) * self.height
        return np.stack([col, row], axis=1)

    def close(self) -> None:
        """Free the offscreen GL context."""
        self.renderer.close()


def check_encoder() -> None:
    """VideoError naming the extra to install when imageio or its ffmpeg is missing."""
    try:
        import imageio.v2  # noqa: F401
        import imageio_ffmpeg
    except ImportError:
        raise VideoError("video needs imageio and imageio-ffmpeg: pip install 'quavmj[video]'") from None
    try:
        imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError as err:
        raise VideoError(f"video: imageio-ffmpeg has no ffmpeg binary ({err})") from None


def _writer(path: Path, fps: float):
    check_encoder()
    import imageio.v2 as imageio

    return imageio.get_writer(path, format="FFMPEG", mode="I", fps=fps, codec="libx264", quality=7,
                              macro_block_size=2, ffmpeg_log_level="fatal")  # errors: finish_mp4


def finished_run(run_dir: Path) -> tuple[Scenario, dict[str, np.ndarray], dict]:
    """The scenario, the arrays a video needs and the summary of a finished run directory (VideoError if it is not one)."""

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise VideoError(f"render: no such directory: {run_dir}")
    missing = [f for f in ("summary.json", "scenario.toml", "timeseries.npz") if not (run_dir / f).is_file()]
    if missing:
        raise VideoError(f"render: {run_dir} is not a finished run (no {missing[0]}; quavmj run --out DIR writes one)")
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
        sc = load_scenario(run_dir / "scenario.toml")
        with np.load(run_dir / "timeseries.npz") as z:
            series = {k: np.asarray(z[k]) for k in ("t", "pos", "quat", "leader")}
    except (OSError, ValueError, KeyError) as err:
        raise VideoError(f"render: {run_dir}: cannot read the run ({str(err).splitlines()[0]})") from None
    return sc, series, summary


def render_run(run_dir: str | Path, out: str | Path | None = None, *, width: int = 640, height: int = 480,
               camera: str = "formation", fps: float = 30.0, speed: float = 1.0, overlay: bool = True,
               progress: Callable[[int, int], None] | None = None) -> Path:
    """Render a finished run from its logged states into ``out`` (default ``DIR/video.mp4``), atomically.

    ``fps`` frames per second of video, each ``speed / fps`` simulated seconds apart (``speed = 1``:
    real time). ``overlay``: time, the worst tracking error and the run's events (first violation, how
    it ended) on each frame (``quavmj.outputs.video.overlay``). ``progress(done, total)`` after each
    frame. Returns the path written.
    """
    run_dir = Path(run_dir)
    sc, s, summary = finished_run(run_dir)
    if not (np.isfinite(fps) and fps > 0):
        raise VideoError(f"fps: must be a number > 0, got {fps!r}")
    if not (np.isfinite(speed) and speed > 0):
        raise VideoError(f"speed: must be a number > 0, got {speed!r}")
    check_view(sc, width, height, camera)
    check_encoder()
    out = run_dir / "video.mp4" if out is None else Path(out)
    if not out.parent.is_dir():
        raise VideoError(f"--out {out}: no such directory: {out.parent}")
    t = s["t"]
    if t.size == 0:
        raise VideoError(f"render: {run_dir} has no logged states")
    times = np.arange(t[0], t[-1] + 1e-12, speed / fps)
    rows = np.minimum(np.searchsorted(t, times - 1e-12), t.size - 1)
    offsets = np.asarray(sc.agents.offsets, float)
    refs = s["leader"][:, None, :] + offsets[None]
    # the formation camera's framing radius: the farthest agent or reference from the leader over the run
    spread = np.linalg.norm(np.concatenate([s["pos"], refs], axis=1) - s["leader"][:, None, :], axis=2)
    extent = float(np.max(spread[np.isfinite(spread)], initial=1.0))
    renderer = FrameRenderer(sc, width, height, camera, trail=int(round(2.0 * fps)), extent=extent)  # 2 s of video
    events = run_events(summary)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.stem}.", suffix=".mp4")
    os.close(fd)
    try:
        writer = _writer(Path(tmp), fps)
        try:
            for i, r in enumerate(rows):
                pos = np.nan_to_num(s["pos"][r])
                image = renderer.frame(pos, s["quat"][r], s["leader"][r], offsets, t=float(t[r]))
                if overlay:
                    image = draw_overlay(image, overlay_lines(sc.name, float(t[r]), s["pos"][r], refs[r], speed, events))
                writer.append_data(image)
                if progress is not None:
                    progress(i + 1, len(rows))
        finally:
            writer.close()
        finish_mp4(Path(tmp), out)  # checked complete (a full disk is an error, not a truncated video), FILE_MODE
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    finally:
        renderer.close()
    return out
