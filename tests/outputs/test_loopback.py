"""What quavmj starts listens on this machine only (issue 20, item 7): the rerun viewer of
``quavmj view`` and a local Ray of ``quavmj sweep --backend ray``."""

from __future__ import annotations

import ipaddress
import subprocess

import pytest


def test_view_starts_the_viewer_bound_to_loopback(tmp_path, monkeypatch):
    """The viewer's gRPC server is unauthenticated and listens on 0.0.0.0 unless told otherwise."""
    from quavmj.outputs.rerun import viewer as recording_viewer

    (tmp_path / "recording.rrd").write_bytes(b"")
    started = []

    class Spawned:
        def __init__(self, argv, **kwargs):
            started.append(argv)

    monkeypatch.setattr(recording_viewer, "_rerun_exe", lambda: "/usr/bin/rerun")
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr(subprocess, "Popen", Spawned)
    recording_viewer.view(tmp_path)
    (argv,) = started
    assert argv[argv.index("--bind") + 1] == "127.0.0.1"
    assert argv[-1] == str(tmp_path / "recording.rrd")


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="Ray 2.61 binds its GCS, raylet and workers to :: whatever "
                   "_node_ip_address (ray-project/ray PR 59852 binds the node address, after 2.61); docs/studies/sweeps.md")
def test_a_local_ray_listens_on_loopback_only():
    ray = pytest.importorskip("ray", reason="ray is not installed (pip install 'quavmj[ray]')")
    psutil = pytest.importorskip("psutil")
    from quavmj.processes.backends import RayBackend

    backend = RayBackend(workers=1)
    try:
        pids = {p.pid for p in psutil.Process().children(recursive=True)}
        listening = [c for c in psutil.net_connections("inet") if c.status == psutil.CONN_LISTEN and c.pid in pids]
        assert listening, "no Ray process found listening"
        for c in listening:
            assert ipaddress.ip_address(c.laddr.ip).is_loopback, (c.pid, c.laddr)
    finally:
        backend.close()
        assert not ray.is_initialized()
