"""Where numba keeps quavmj's compiled kernels, and the explicit command that prunes old ones.

numba invalidates a cached function only when *its own* file changes; the compiled closed loop
inlines kernels from a dozen files, so an edit elsewhere would silently run stale machine code.
:func:`numba_cache_dir` therefore keys the directory on the sources of every module that compiles
kernels (all of ``controllers/``, and the testbed's modules that import numba), and
``quavmj/__init__`` points ``NUMBA_CACHE_DIR`` there before numba is imported.

Importing quavmj never deletes anything. Each source version leaves a folder of tens of MB:
``quavmj cache --prune`` removes those not used for a week (a folder is marked as used each time
a process selects it), and only folders named ``numba-*`` inside quavmj's own cache root.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import shutil
import stat
import sys
import tempfile
import time
from pathlib import Path

from quavmj.errors import QuavmjError

__all__ = ["cache_root", "generated_code_dir", "numba_cache_dir", "numba_cache_env", "prune"]

_PACKAGE = Path(__file__).resolve().parent
#: Folders whose modules are hashed: the testbed (recursively) and the controllers.
_SOURCES = (_PACKAGE, _PACKAGE / "controllers", _PACKAGE.parent / "controllers")
KEEP_DAYS = 7.0


class UnsafeCacheDir(QuavmjError):
    """A cache directory another user could write into (numba unpickles what it finds there)."""


def _private(path: Path) -> Path:
    """Create ``path`` (mode 0700) if needed and check it is ours alone; else :class:`UnsafeCacheDir`.

    Why: numba unpickles its cache index, so whoever can write into the cache runs code in every
    later quavmj process. A directory that is a symlink, owned by another user, or writable by the
    group or others is refused (never chmod-ed: its contents may already be planted).
    """
    try:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
        st = path.lstat()
    except OSError as err:
        raise UnsafeCacheDir(f"{path}: cannot create ({err.strerror or err})") from None
    if not stat.S_ISDIR(st.st_mode):
        raise UnsafeCacheDir(f"{path}: not a directory (a symlink?)")
    if st.st_uid != os.getuid():
        raise UnsafeCacheDir(f"{path}: owned by another user (uid {st.st_uid})")
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        raise UnsafeCacheDir(f"{path}: writable by other users (mode {stat.S_IMODE(st.st_mode):04o})")
    if not os.access(path, os.W_OK | os.X_OK):
        raise UnsafeCacheDir(f"{path}: not writable")
    return path


_fallback: Path | None = None


def _private_temp_dir() -> Path:
    """A fresh private directory for this process's kernels, removed when the process exits."""
    global _fallback
    if _fallback is None:
        _fallback = Path(tempfile.mkdtemp(prefix="quavmj-cache-"))  # 0700, a new name: nobody planted it
        atexit.register(shutil.rmtree, _fallback, True)
    return _fallback


def cache_root() -> Path:
    """``$XDG_CACHE_HOME/quavmj`` (default ``~/.cache/quavmj``), created 0700 and checked to be ours.

    If that cannot be used, ``$TMPDIR/quavmj-cache-<uid>`` under the same checks; if neither is
    safe, a fresh private temporary directory (the kernels compile again in each process), with a
    warning on stderr naming what was refused.
    """
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "quavmj"
    refused = []
    for candidate in (base, Path(tempfile.gettempdir()) / f"quavmj-cache-{os.getuid()}"):
        try:
            return _private(candidate)
        except UnsafeCacheDir as why:
            refused.append(str(why))
    fallback = _private_temp_dir()
    print(f"quavmj: warning: compiled-kernel cache refused ({'; '.join(refused)}); using {fallback} for this "
          "process only", file=sys.stderr)
    return fallback


def _refused(what: str, why: UnsafeCacheDir, fallback: Path) -> None:
    print(f"quavmj: warning: {what} refused ({why}); using {fallback} for this process only", file=sys.stderr)


def numba_cache_env(version: str) -> Path:
    """The directory for ``NUMBA_CACHE_DIR``: quavmj's own (:func:`numba_cache_dir`) when the
    variable is unset or empty; the user's when it passes :func:`_private`; otherwise a private
    temporary one, with a warning. Why: numba unpickles its index from there and the generated
    pipeline modules are imported from it (:func:`generated_code_dir`): whoever can write into it
    runs code in this process, whatever the environment names."""
    chosen = os.environ.get("NUMBA_CACHE_DIR", "")
    if not chosen:
        return numba_cache_dir(version)
    try:
        return _private(Path(chosen))
    except UnsafeCacheDir as why:
        fallback = _private_temp_dir() / "numba"
        fallback.mkdir(mode=0o700, exist_ok=True)
        _refused("NUMBA_CACHE_DIR", why, fallback)
        return fallback


def generated_code_dir() -> Path:
    """Where the generated pipeline modules are written and imported from (and Python's
    ``__pycache__`` and numba's index of them): ``$NUMBA_CACHE_DIR/pipelines``, checked private
    like the kernel cache; when it is not (or no cache is set), a private temporary directory."""
    base = os.environ.get("NUMBA_CACHE_DIR", "")
    if base:
        try:
            _private(Path(base))
            return _private(Path(base) / "pipelines")
        except UnsafeCacheDir as why:
            fallback = _private_temp_dir() / "pipelines"
            if not fallback.is_dir():
                _refused("generated-code directory", why, fallback)
    else:
        fallback = _private_temp_dir() / "pipelines"
    fallback.mkdir(mode=0o700, exist_ok=True)
    return fallback


def _source_digest(version: str) -> str:
    digest = hashlib.sha256(version.encode())
    seen: set[Path] = set()
    for folder in _SOURCES:
        if not folder.is_dir():
            continue
        for path in sorted(folder.rglob("*.py")):
            path = path.resolve()
            if path in seen or ".venv" in path.parts:
                continue
            seen.add(path)
            source = path.read_bytes()
            # every controllers module (kernels and the constants they read); of the testbed, the
            # modules that compile kernels (editing the CLI recompiles nothing)
            if "controllers" in path.parts or b"numba" in source:
                digest.update(str(path.relative_to(folder)).encode() + source)
    return digest.hexdigest()[:16]


def numba_cache_dir(version: str) -> Path:
    """The cache folder of this source version (created lazily by numba), marked as used."""
    here = cache_root() / f"numba-{_source_digest(version)}"
    if here.is_dir():
        os.utime(here)  # mark as used, so that pruning keeps it
    return here


def prune(keep_days: float = KEEP_DAYS, *, now: float | None = None) -> list[Path]:
    """Remove the ``numba-*`` folders of quavmj's cache root unused for ``keep_days``; returns them.

    The folder the running sources use is always kept.
    """
    root = cache_root()
    current = Path(os.environ.get("NUMBA_CACHE_DIR", "")).resolve()
    cutoff = (time.time() if now is None else now) - keep_days * 86400
    removed = []
    for old in sorted(root.glob("numba-*")):
        try:
            if old.resolve() != current and old.is_dir() and old.stat().st_mtime < cutoff:
                shutil.rmtree(old)
                removed.append(old)
        except OSError:
            pass
    return removed


