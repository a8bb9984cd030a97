"""Run directories and atomic file writes (a crash never leaves half a file behind)."""

from __future__ import annotations

import errno
import os
import tempfile
import zipfile
import zlib
from pathlib import Path

import numpy as np

from quavmj.errors import QuavmjError

__all__ = ["OutputDirError", "OutputWriteError", "check_out_dir", "finish_mp4", "prepare_out_dir", "write_atomic", "write_npz_atomic",
           "write_png_atomic", "write_stream_atomic"]


class OutputDirError(QuavmjError, ValueError):
    """The output directory cannot be used; the message names it."""


class OutputWriteError(QuavmjError, OSError):
    """An output could not be written (disk full, quota, I/O error): one line naming the file and
    the space it needed. Nothing is left under its name or as a temporary file."""

    def __init__(self, path: Path, err: OSError, needed: int | None = None, at_least: bool = False) -> None:
        what = err.strerror or str(err) or type(err).__name__
        size = f" (it needs {'more than' if at_least else 'about'} {_megabytes(needed)})" if needed else ""
        super().__init__(err.errno, f"cannot write {path}: {what}{size}")
        self.path, self.needed = path, needed

    def __str__(self) -> str:
        return str(self.strerror)


def _megabytes(n: int) -> str:
    return f"{n / 1e6:.1f} MB" if n >= 100_000 else f"{max(n, 1) / 1e3:.0f} kB"


def disk_full(err: BaseException) -> bool:
    """Whether ``err`` says the filesystem (or the user's quota, or a file-size limit) is full."""
    return isinstance(err, OSError) and err.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


def check_out_dir(path: str | Path, force: bool = False) -> Path:
    """Refuse an existing ``path`` (unless ``force``) or one that cannot be created; no side effects.

    Called before a run is built, so a bad directory costs nothing and leaves nothing behind.
    """
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise OutputDirError(f"--out {path}: exists and is not a directory")
        if not force:
            raise OutputDirError(f"--out {path}: directory exists (use --force to write into it)")
        if not os.access(path, os.W_OK):
            raise OutputDirError(f"--out {path}: not writable")
        return path
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise OutputDirError(f"--out {path}: {parent} is not a directory")
    if not os.access(parent, os.W_OK):
        raise OutputDirError(f"--out {path}: {parent} is not writable")
    return path


def prepare_out_dir(path: str | Path, force: bool = False) -> Path:
    """:func:`check_out_dir`, then create the directory."""
    path = check_out_dir(path, force)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputDirError(f"--out {path}: cannot create ({err.strerror or err})") from None
    return path


def _read_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


#: The mode of every output file: what ``open`` gives under the user's umask (0644 for 022), as for
#: the recording rerun writes — ``mkstemp`` alone would make the npz and summary 0600. Read once, at
#: import (setting the umask to read it is not thread-safe, and the writers run in threads).
FILE_MODE = 0o666 & ~_read_umask()


def _replace_into(path: Path, write, needed: int | None = None) -> None:
    """``write(fh)`` into a temporary file beside ``path``, then rename it into place.

    Any failure removes the temporary file; an ``OSError`` (a full disk, typically) becomes an
    :class:`OutputWriteError` naming ``path`` and the ``needed`` bytes, not a traceback.
    """
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as err:
        raise OutputWriteError(path, err, needed) from err
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fchmod(fh.fileno(), FILE_MODE)
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(err, OSError) and not isinstance(err, OutputWriteError):
            raise OutputWriteError(path, err, needed) from err
        raise


def write_atomic(path: str | Path, data: str | bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, then rename it into place."""
    payload = data.encode() if isinstance(data, str) else data
    _replace_into(Path(path), lambda fh: fh.write(payload), len(payload))


def write_stream_atomic(path: str | Path, write, needed: int | None = None) -> None:
    """``write(fh)`` streams into a temporary file beside ``path``, then it is renamed into place
    (for outputs too large to hold whole in memory, such as an MCAP export)."""
    _replace_into(Path(path), write, needed)


#: A large member is deflated only if a sample of it shrinks below this fraction of its size.
DEFLATE_BELOW = 0.8
_SAMPLE = 1 << 15  # bytes, taken at the start, middle and end of a member


def _worth_deflating(a: np.ndarray) -> bool:
    """Whether deflating ``a`` pays: small arrays always; large ones when a sample compresses well.

    Why: float64 states and controller signals barely compress (a sample shrinks to 0.85-0.96)
    while held commands, flags and bounds do; deflating everything (level 1) wrote the paper run
    in 2.7 s for 100 MB, deflating only what shrinks below 0.8 in 0.8 s for 110 MB.
    """
    raw = a.reshape(-1).view(np.uint8)
    if raw.size <= 1 << 20:
        return True
    k = _SAMPLE
    sample = b"".join(raw[o : o + k].tobytes() for o in (0, raw.size // 2 - k // 2, raw.size - k))
    return len(zlib.compress(sample, 1)) < DEFLATE_BELOW * len(sample)


def write_npz_atomic(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """An ``.npz`` (``np.load`` reads it) through a temporary file.

    Each member is deflated at level 1 (not ``np.savez_compressed``'s 6: the same size here, 1.7x
    slower) when :func:`_worth_deflating`, else stored.
    """

    def write(fh) -> None:
        with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1, allowZip64=True) as zf:
            for name, value in arrays.items():
                a = np.ascontiguousarray(np.asanyarray(value))
                zf.compression = zipfile.ZIP_DEFLATED if _worth_deflating(a) else zipfile.ZIP_STORED
                with zf.open(f"{name}.npy", "w", force_zip64=True) as member:
                    np.lib.format.write_array(member, a, allow_pickle=False)

    needed = sum(np.asanyarray(v).nbytes for v in arrays.values())  # at most (members are stored or shrink)
    _replace_into(Path(path), write, needed)


def write_png_atomic(fig, path: str | Path, dpi: int = 110) -> Path:
    """Save a matplotlib ``Figure`` as PNG through a temporary file (no pyplot, no global backend)."""
    path = Path(path)
    _replace_into(path, lambda fh: fig.savefig(fh, format="png", dpi=dpi))
    return path


def _mp4_complete(path: Path) -> bool:
    """Whether ``path``'s top-level ISO-BMFF boxes tile the file exactly and include ``moov`` (the
    index ffmpeg writes last: a disk that filled up leaves a file without it, or a box cut short)."""
    size = path.stat().st_size
    seen, at = set(), 0
    with path.open("rb") as fh:
        while at < size:
            fh.seek(at)
            head = fh.read(16)
            if len(head) < 8:
                return False
            length, kind = int.from_bytes(head[:4], "big"), head[4:8]
            if length == 1:  # a 64-bit size follows
                if len(head) < 16:
                    return False
                length = int.from_bytes(head[8:16], "big")
            elif length == 0:  # to the end of the file
                length = size - at
            if length < 8 or at + length > size:
                return False
            seen.add(kind)
            at += length
    return b"ftyp" in seen and b"moov" in seen


def finish_mp4(tmp: Path, path: Path) -> None:
    """Rename an encoder's finished temporary ``tmp`` onto ``path`` once it is checked complete, with
    the outputs' file mode; else remove it and raise :class:`OutputWriteError` (a full disk, said so).

    Why: ffmpeg reports a full disk on its own stderr and the writer closed without an error, so
    ``quavmj render`` onto a full disk exited 0 leaving a truncated, unplayable video.mp4 (0600).
    """
    tmp, path = Path(tmp), Path(path)
    try:
        complete = _mp4_complete(tmp)
        if complete:
            with tmp.open("rb+") as fh:
                os.fchmod(fh.fileno(), FILE_MODE)
                os.fsync(fh.fileno())
            os.replace(tmp, path)
            return
        st = os.statvfs(tmp.parent)
        full = st.f_bavail * st.f_frsize < (1 << 20)
        err = OSError(errno.ENOSPC if full else errno.EIO,
                      os.strerror(errno.ENOSPC) if full else "the encoder left an incomplete file")
        raise OutputWriteError(path, err)
    except OutputWriteError:
        tmp.unlink(missing_ok=True)
        raise
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise OutputWriteError(path, err) from err
