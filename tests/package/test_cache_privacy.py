"""The compiled-kernel cache is private: numba unpickles its index, so a cache directory another
user can write into would run their code in every quavmj process (issue 20, item 6)."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

PRINT_CACHE = "import os, quavmj; print(os.environ['NUMBA_CACHE_DIR'])"


def _cache_dir_of_a_new_process(tmp_path: Path) -> tuple[Path, str]:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env.update(XDG_CACHE_HOME=str(tmp_path / "xdg"), TMPDIR=str(tmp_path / "tmp"))
    proc = subprocess.run([sys.executable, "-c", PRINT_CACHE], capture_output=True, text=True, env=env, timeout=120,
                          check=True)
    return Path(proc.stdout.strip()), proc.stderr


def _plant(path: Path, mode: int = 0o777) -> Path:
    path.mkdir(parents=True)
    path.chmod(mode)
    (path / "planted.txt").write_text("a pickled index would go here")
    return path


def test_the_cache_is_created_private_and_used(tmp_path):
    (tmp_path / "tmp").mkdir()
    cache, err = _cache_dir_of_a_new_process(tmp_path)
    root = tmp_path / "xdg" / "quavmj"
    assert cache.parent == root and err == ""
    assert stat.S_IMODE(root.stat().st_mode) == 0o700


def test_a_planted_world_writable_cache_directory_is_refused(tmp_path):
    planted = [_plant(tmp_path / "xdg" / "quavmj"), _plant(tmp_path / "tmp" / f"quavmj-cache-{os.getuid()}")]
    (tmp_path / "tmp").chmod(0o755)
    cache, err = _cache_dir_of_a_new_process(tmp_path)
    for p in planted:
        assert p not in cache.parents
        assert f"{p}: writable by other users (mode 0777)" in err
    assert err.startswith("quavmj: warning: compiled-kernel cache refused") and err.count("\n") == 1
    assert cache.parent.parent == tmp_path / "tmp" and cache.parent.name.startswith("quavmj-cache-")
    assert not cache.parent.exists()  # a fresh directory (mkdtemp: 0700) for that process, removed at its exit


def test_a_world_writable_home_cache_falls_back_to_the_private_temp_cache(tmp_path):
    _plant(tmp_path / "xdg" / "quavmj", 0o757)
    (tmp_path / "tmp").mkdir()
    cache, err = _cache_dir_of_a_new_process(tmp_path)
    assert cache.parent == tmp_path / "tmp" / f"quavmj-cache-{os.getuid()}"
    assert stat.S_IMODE(cache.parent.stat().st_mode) == 0o700
    assert err == ""


@pytest.mark.skipif(os.geteuid() != 0, reason="planting a directory owned by another user needs root")
def test_a_cache_directory_owned_by_another_user_is_refused(tmp_path):
    planted = _plant(tmp_path / "xdg" / "quavmj", 0o700)
    os.chown(planted, 65534, 65534)
    (tmp_path / "tmp").mkdir()
    cache, _ = _cache_dir_of_a_new_process(tmp_path)
    assert planted not in cache.parents
