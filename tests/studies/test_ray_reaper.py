"""The Ray reaper ends what a local Ray left behind, and nothing else of its driver's (no Ray needed)."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from quavmj.processes import ray_reaper

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the reaper reads /proc (Linux only)")


def _alive(proc: subprocess.Popen) -> bool:
    return proc.poll() is None


def test_a_normal_stop_ends_rays_processes_and_leaves_the_drivers_others():
    """Before the fix, a sweep's ``ray.shutdown`` killed every child of the driver the reaper had seen:
    in a pytest run, multiprocessing's resource tracker, so that the next local pool failed."""
    earlier = subprocess.Popen(["sleep", "60"])  # a child of the driver's from before Ray
    reaper = ray_reaper.start()
    later = subprocess.Popen(["sleep", "60"])  # one of the driver's own, started while Ray runs
    fake_ray = subprocess.Popen(["bash", "-c", 'exec -a "ray::IDLE" sleep 60'])  # a Ray worker's title
    try:
        time.sleep(3 * ray_reaper.LOOK_S)  # the reaper looks at the driver's descendants
        assert ray_reaper.is_ray(fake_ray.pid) and not ray_reaper.is_ray(later.pid)
        ray_reaper.stop(reaper)
        fake_ray.wait(5)  # killed by the reaper
        assert fake_ray.returncode == -9
        assert _alive(earlier) and _alive(later)
    finally:
        for p in (earlier, later, fake_ray):
            p.kill()
            p.wait()
