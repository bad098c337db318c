"""Atomic file writes: a reader never sees a half-written file, even after SIGKILL."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import BinaryIO

__all__ = ["atomic_path", "atomic_write", "atomic_write_bytes", "atomic_write_text", "fsync_folder"]


def _process_umask() -> int:
    mask = os.umask(0o022)  # reading the umask means setting it; done once, at import
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_process_umask()
"""Mode of a file written here: what ``open()`` would give (``mkstemp`` alone gives 0600)."""


def atomic_write(
    path: str | Path,
    write: Callable[[BinaryIO], object],
    *,
    fsync: bool = True,
    tmp_path: Path | None = None,
    fsync_dir: bool = False,
) -> Path:
    """Write ``path`` atomically: ``write(fh)`` fills a temp file beside it, which is fsynced
    and renamed over ``path``; on any failure the temp file is removed and ``path`` is untouched.
    An ``OSError`` without a file name (a full disk) is raised again naming ``path``.

    ``tmp_path``: the temp file's name when the caller needs its own naming (a store recognises
    and cleans up its stale temp files by name); default a unique hidden name beside ``path``.
    ``fsync_dir``: fsync the folder after the rename too (the rename itself survives a crash).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if tmp_path is None:
        fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        tmp = Path(tmp_name)
    else:
        tmp = Path(tmp_path)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        if hasattr(os, "fchmod"):
            os.fchmod(fd, _FILE_MODE)
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            if fsync:
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        if exc.filename is None:  # ENOSPC, EIO ... from a write: say which file
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
        raise
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    if fsync_dir:
        fsync_folder(path.parent)
    return path


def fsync_folder(path: str | Path) -> None:
    """fsync a folder (makes renames and unlinks in it durable)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | Path, data: bytes, *, fsync: bool = True) -> None:
    """Write ``data`` to a temp file beside ``path``, fsync it, then rename it over ``path``."""
    atomic_write(path, lambda fh: fh.write(data), fsync=fsync)


def atomic_write_text(path: str | Path, text: str, *, fsync: bool = True) -> None:
    """UTF-8 text version of :func:`atomic_write_bytes` (``\\n`` newlines on every platform)."""
    atomic_write_bytes(path, text.encode("utf-8"), fsync=fsync)


@contextlib.contextmanager
def atomic_path(path: str | Path, *, fsync: bool = True) -> Iterator[Path]:
    """A temp file name beside ``path``, with its suffix, for writers that need a file name
    rather than a file handle (an exporter, a video encoder): when the block ends without an
    error, the file is fsynced and renamed over ``path``; otherwise it is removed and ``path`` is
    untouched. The temp file exists (empty) when the block starts."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.name}.", suffix=f".tmp{path.suffix}"
    )
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        if hasattr(os, "chmod"):
            os.chmod(tmp, _FILE_MODE)
        if fsync:
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
