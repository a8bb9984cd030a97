"""Every directory quavmj writes code or caches into is private and checked, whatever the
environment says (issue 38, item 6).

Before: with ``NUMBA_CACHE_DIR`` set but empty the generated pipeline modules were written to and
imported from ``$TMPDIR/quavmj-cache/pipelines``, which another local user could own and fill
(their ``__pycache__`` and numba's index there are code that runs); a ``NUMBA_CACHE_DIR`` the user
set was used unchecked. Each test plants a foreign directory where quavmj would write and checks
it is refused. Planting "another user's" directory needs root (os.chown to uid 65534).
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

WHERE = ("import json, os, quavmj; from quavmj.simulation import pipeline; "
         "dirs = [os.environ['NUMBA_CACHE_DIR'], str(pipeline._generated_dir())]; "
         "print(json.dumps([dirs, [[os.lstat(d).st_uid, os.lstat(d).st_mode] for d in dirs]]))")
#: (uid, st_mode) of each directory, taken in that process (a temporary one is gone after it)
_seen: dict[Path, tuple[int, int]] = {}

root_only = pytest.mark.skipif(os.geteuid() != 0, reason="planting another user's directory needs root")


def _where(tmp_path: Path, numba_cache_dir: str) -> tuple[Path, Path, str]:
    """(NUMBA_CACHE_DIR, the generated-code directory) of a new process, and its stderr."""
    env = dict(os.environ, NUMBA_CACHE_DIR=numba_cache_dir, XDG_CACHE_HOME=str(tmp_path / "xdg"),
               TMPDIR=str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir(exist_ok=True)
    proc = subprocess.run([sys.executable, "-c", WHERE], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    (cache, generated), modes = json.loads(proc.stdout)
    _seen.update({Path(cache): tuple(modes[0]), Path(generated): tuple(modes[1])})
    return Path(cache), Path(generated), proc.stderr


def _plant(path: Path, uid: int | None = 65534, mode: int = 0o777) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    (path / "quavmj_pipeline_planted.py").write_text("import os  # another user's code\n")
    path.chmod(mode)
    if uid is not None:
        os.chown(path, uid, uid)
    return path


def _private(path: Path) -> bool:
    uid, mode = _seen[path]
    return stat.S_ISDIR(mode) and uid == os.getuid() and not mode & 0o022


@root_only
def test_an_empty_numba_cache_dir_does_not_use_a_planted_shared_pipelines_dir(tmp_path):
    planted = _plant(tmp_path / "tmp" / "quavmj-cache" / "pipelines")
    _plant(tmp_path / "tmp" / "quavmj-cache")
    cache, generated, _ = _where(tmp_path, "")
    assert planted != generated and planted not in generated.parents
    assert _private(generated) and _private(cache)


@root_only
def test_a_numba_cache_dir_owned_by_another_user_is_refused(tmp_path):
    planted = _plant(tmp_path / "shared-cache", mode=0o755)
    cache, generated, err = _where(tmp_path, str(planted))
    assert planted not in (cache, *cache.parents) and planted not in generated.parents
    assert err == (f"quavmj: warning: NUMBA_CACHE_DIR refused ({planted}: owned by another user (uid 65534)); "
                   f"using {cache} for this process only\n")
    assert _private(cache) and _private(generated)


def test_a_world_writable_numba_cache_dir_is_refused(tmp_path):
    planted = _plant(tmp_path / "shared-cache", uid=None, mode=0o777)
    cache, generated, err = _where(tmp_path, str(planted))
    assert planted not in (cache, *cache.parents) and planted not in generated.parents
    assert f"NUMBA_CACHE_DIR refused ({planted}: writable by other users (mode 0777))" in err


@root_only
def test_a_planted_pipelines_dir_inside_a_private_cache_is_refused(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir(mode=0o700)
    planted = _plant(mine / "pipelines")
    cache, generated, err = _where(tmp_path, str(mine))
    assert cache == mine  # the user's own cache is used
    assert generated != planted and _private(generated)
    assert f"generated-code directory refused ({planted}: owned by another user (uid 65534))" in err


def test_a_private_numba_cache_dir_is_used_with_a_private_pipelines_dir(tmp_path):
    mine = tmp_path / "mine"
    cache, generated, err = _where(tmp_path, str(mine))
    assert (cache, generated, err) == (mine, mine / "pipelines", "")
    assert stat.S_IMODE(mine.stat().st_mode) == 0o700 and stat.S_IMODE(generated.stat().st_mode) == 0o700
