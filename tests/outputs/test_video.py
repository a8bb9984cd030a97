"""Headless video (issue 19): frames drawn offscreen from a run's logged states with whatever ``MUJOCO_GL``
says (CI runs this file with ``osmesa`` too), encoded by imageio. The frame tests need only MuJoCo; the mp4
tests need the ``video`` extra and skip, saying so, without it; the bad-input tests need neither."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import quavmj
from quavmj.config.scenario import load_scenario
from quavmj.outputs.video.render import FrameRenderer, VideoError, check_view


def _encoder_installed() -> bool:
    try:
        import imageio  # noqa: F401
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return False
    return True


needs_encoder = pytest.mark.skipif(not _encoder_installed(), reason="the mp4 needs the video extra: pip install -e '.[video]'")


def quavmj_cli(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "quavmj.cli", *args], capture_output=True, text=True, timeout=600,
                          env=env)


def read_frames(path: Path, width: int, height: int) -> np.ndarray:
    """Decoded RGB frames ``(T, height, width, 3)``, by imageio-ffmpeg's own ffmpeg binary (imageio's readers
    leave their pipes open: a ResourceWarning, an error under this suite's filterwarnings)."""
    import imageio_ffmpeg

    raw = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-i", str(path), "-f", "rawvideo",
                          "-pix_fmt", "rgb24", "-"], capture_output=True, check=True, timeout=120).stdout
    return np.frombuffer(raw, np.uint8).reshape(-1, height, width, 3)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run") / "paper"
    quavmj.run("paper", overrides={"duration": 1.0}, out_dir=out)
    return out


def hidden_quads(fr: FrameRenderer, pos, quat, leader, offsets) -> np.ndarray:
    """The same frame (same camera, markers) with the quads' geoms hidden: the background behind them."""
    import mujoco

    opt = mujoco.MjvOption()
    opt.geomgroup[1] = 0  # the quad's visual geoms (assets/quadrotor.xml, group 1)
    update = fr.renderer.update_scene
    fr.renderer.update_scene = lambda d, camera=None: update(d, camera=camera, scene_option=opt)
    try:
        fr.trail.pop()  # the frame before drew the same trail point
        return fr.frame(pos, quat, leader, offsets)
    finally:
        fr.renderer.update_scene = update


@pytest.mark.parametrize("camera", ["formation", "top", "agent:2"])
def test_each_quads_projected_position_shows_the_quad(run_dir, camera):
    sc = load_scenario(run_dir / "scenario.toml")
    with np.load(run_dir / "timeseries.npz") as npz:  # closed: an open one warns when collected, in any later test
        z = {k: npz[k] for k in ("t", "pos", "quat", "leader")}
    offsets = np.asarray(sc.agents.offsets, float)
    fr = FrameRenderer(sc, 320, 240, camera)
    r = int(np.searchsorted(z["t"], 0.5))  # t = 0.5 s
    pos, quat, leader = z["pos"][r], z["quat"][r], z["leader"][r]
    with_quads = fr.frame(pos, quat, leader, offsets).astype(int)
    cols_rows = fr.project(pos)
    without = hidden_quads(fr, pos, quat, leader, offsets).astype(int)
    fr.close()
    assert with_quads.std() > 5  # not blank
    seen = 0
    for i, (c, rr) in enumerate(np.round(cols_rows).astype(int)):
        if not (0 <= c < 320 and 0 <= rr < 240):
            assert camera == "agent:2", f"agent {i} projects outside the {camera} frame at {(c, rr)}"
            continue
        win = (slice(max(rr - 3, 0), rr + 4), slice(max(c - 3, 0), c + 4))
        diff = np.abs(with_quads[win] - without[win]).sum(axis=2)
        assert diff.max() > 60, f"{camera}: nothing of agent {i} at its projected pixel {(c, rr)}"
        seen += 1
    assert seen == 4 or (camera == "agent:2" and seen >= 1)
    # and the hidden-quad frame is the background there: a frame with nothing differs from one with quads
    assert np.abs(with_quads - without).sum() > 0


@needs_encoder
def test_render_a_finished_run_to_mp4_frames_not_blank(run_dir, tmp_path):
    out = tmp_path / "video.mp4"
    proc = quavmj_cli("render", str(run_dir), "--out", str(out), "--width", "320", "--height", "240", "--quiet")
    assert proc.returncode == 0, proc.stderr
    frames = read_frames(out, 320, 240)
    assert frames.shape == (30, 240, 320, 3)  # 1 s at 30 fps, real time
    assert all(f.std() > 5 for f in frames)  # none blank
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 0.5  # the formation moved
    # the video shows what the renderer draws (up to H.264's losses)
    sc = load_scenario(run_dir / "scenario.toml")
    with np.load(run_dir / "timeseries.npz") as npz:
        z = {k: npz[k] for k in ("t", "pos", "quat", "leader")}
    fr = FrameRenderer(sc, 320, 240)
    rows = np.searchsorted(z["t"], np.arange(30) / 30.0 - 1e-12)
    for r in rows:
        drawn = fr.frame(z["pos"][r], z["quat"][r], z["leader"][r], np.asarray(sc.agents.offsets, float))
    fr.close()
    below = slice(240 // 4, None)  # under the text overlay (four lines at most, top-left)
    assert np.abs(drawn[below].astype(int) - frames[-1][below].astype(int)).mean() < 6
    corner = (slice(0, 30), slice(0, 160))  # the overlay's first two lines: time, tracking error
    assert np.abs(drawn[corner].astype(int) - frames[-1][corner].astype(int)).mean() > 6
    assert not list(tmp_path.glob(".video*"))  # written atomically: no temporary left
    from quavmj.outputs.rundir.files import FILE_MODE

    # the mode of every other run file (mkstemp alone gives 0600)
    assert out.stat().st_mode & 0o777 == FILE_MODE == (run_dir / "summary.json").stat().st_mode & 0o777


@needs_encoder
def test_speed_up_and_run_with_video(tmp_path):
    out = tmp_path / "run"
    proc = quavmj_cli("run", "paper", "--duration", "0.4", "--video", "--out", str(out), "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert read_frames(out / "video.mp4", 640, 480).shape[0] == 12  # 0.4 s at 30 fps
    proc = quavmj_cli("render", str(out), "--out", str(out / "fast.mp4"), "--speed", "2", "--width", "160",
                      "--height", "120", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert read_frames(out / "fast.mp4", 160, 120).shape == (6, 120, 160, 3)


@pytest.mark.parametrize("args, message", [
    (["{tmp}"], "is not a finished run (no summary.json"),
    (["{tmp}/nope"], "render: no such directory"),
    (["{run}", "--camera", "side"], "camera 'side': unknown (cameras: formation, top, agent:<i>)"),
    (["{run}", "--camera", "agent:9"], "camera 'agent:9': agent must be an index 0 … 3"),
    (["{run}", "--width", "0"], "width: must be a whole number of pixels > 0, got 0"),
    (["{run}", "--height", "-4"], "height: must be a whole number of pixels > 0"),
    (["{run}", "--width", "8192"], "width: 8192 px is above the offscreen buffer's limit of 4096 px"),
    (["{run}", "--width", "321"], "width: 321 px is odd"),
])
def test_render_bad_input_is_one_line_exit_2(run_dir, tmp_path, capsys, args, message):
    """In process: exit code 2 and one line (the first case also through the console script)."""
    from quavmj.cli import main

    argv = ["render", *[a.format(tmp=tmp_path, run=run_dir) for a in args]]
    if message.startswith("is not a finished run"):
        proc = quavmj_cli(*argv)
        code, err = proc.returncode, proc.stderr
    else:
        code, err = main(argv), capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("quavmj: error: ") and message in lines[0], err
    assert not list(run_dir.glob("*.mp4"))


@needs_encoder
def test_run_video_without_out_goes_into_the_default_directory(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "quavmj.cli", "run", "paper", "--duration", "0.1", "--video", "--quiet"],
                          capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    (made,) = (tmp_path / "runs").iterdir()
    assert f"writing to runs/{made.name}/" in proc.stderr and (made / "video.mp4").stat().st_size > 0


@needs_encoder
def test_a_missing_gl_backend_says_what_to_set_or_install(run_dir):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "PYOPENGL_PLATFORM")}
    env["MUJOCO_GL"] = "glfw"  # no display: no OpenGL context can be made
    proc = quavmj_cli("render", str(run_dir), "--out", str(run_dir / "x.mp4"), "--quiet", env=env)
    if proc.returncode == 0:
        pytest.skip("this machine has a display: GLFW renders")
    assert proc.returncode == 2
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("quavmj: error: no OpenGL for offscreen rendering with MUJOCO_GL=glfw") and \
        "MUJOCO_GL=egl" in last and "libosmesa6" in last, proc.stderr


def test_mujoco_imported_before_quavmj_is_named_as_the_cause():
    """MuJoCo fixes its GL backend at its first import: imported before quavmj set MUJOCO_GL=egl, it takes
    GLFW, which has no display here; the error says so rather than blaming the EGL install."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL",
                                                             "PYOPENGL_PLATFORM")}
    code = ("import mujoco, quavmj\n"
            "from quavmj.config.scenario import load_scenario\n"
            "from quavmj.outputs.video.render import FrameRenderer, VideoError\n"
            "try:\n    FrameRenderer(load_scenario('paper'), 64, 48)\nexcept VideoError as e:\n    print(e)\n"
            "else:\n    print('rendered')\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    if proc.stdout.strip() == "rendered":
        pytest.skip("GLFW made a context here (a display or a headless GLFW)")
    assert "mujoco was imported with MUJOCO_GL=(unset) before quavmj set MUJOCO_GL=egl" in proc.stdout, proc.stdout


def test_check_view_in_process():
    sc = load_scenario("paper")
    check_view(sc, 320, 240, "agent:3")
    with pytest.raises(VideoError, match="height: must be a whole number"):
        check_view(sc, 320, 0, "formation")


def test_overlay_writes_time_error_and_events_in_the_top_left_only():
    pytest.importorskip("PIL", reason="the overlay needs Pillow (a dependency of the video extra)")
    from quavmj.outputs.video.overlay import draw_overlay, overlay_lines, run_events

    sc = load_scenario("paper")
    fr = FrameRenderer(sc, 320, 240)
    try:
        offsets = np.asarray(sc.agents.offsets, float)
        pos = offsets + [0.0, 0.0, 0.003]
        frame = fr.frame(pos, np.tile([1.0, 0, 0, 0], (sc.n, 1)), np.zeros(3), offsets)
    finally:
        fr.close()
    summary = {"status": "diverged", "message": "agent 2 left the envelope at t = 3.100 s", "sim_s": 3.1,
               "agents": [{"agent": 0, "first_violation_s": {"p1": None, "att1": 2.5}},
                          {"agent": 1, "first_violation_s": {"p1": 1.25, "att1": None}}]}
    events = run_events(summary)
    assert events == [(1.25, "p1 bound broken at 1.25 s (agent 1)"),
                      (3.1, "diverged: agent 2 left the envelope at t = 3.100 s")]
    early = overlay_lines("paper", 1.0, pos, offsets, 1.0, events)
    late = overlay_lines("paper", 3.2, pos, offsets, 4.0, events)
    assert [text for text, _ in early] == ["paper   t =   1.00 s", "tracking error max 3.0 mm (agent 0)"]
    assert late[0][0].endswith("x4") and [text for text, _ in late[2:]] == [e[1] for e in events]
    drawn = draw_overlay(frame, late)
    changed = np.any(drawn != frame, axis=2)
    rows, cols = np.nonzero(changed)
    assert changed.sum() > 200  # text was drawn
    assert rows.max() < 240 // 2 and cols.min() < 320 // 4  # in the top-left, four lines high
    assert np.array_equal(drawn[150:], frame[150:])  # the rest of the frame untouched
