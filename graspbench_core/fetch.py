"""Real data for users with internet: download, verify and extract it into the layouts we read.

Two things can be fetched (:data:`FETCH_TARGETS`):

``ycbv-models``
    BOP's YCB-V model archive ``ycbv_models.zip`` (top level ``models/``, ``models_eval/``,
    ``models_fine/``). Only ``models/`` is kept: it is what BOP's own tools and results use as
    *the* dataset's models (``models_eval/`` are the resampled evaluation meshes and
    ``models_fine/`` the higher-resolution originals; both are skipped). Installed as
    ``<out>/ycbv/models/`` (``obj_0000NN.ply`` + ``models_info.json``); the other commands take
    ``--dataset <out>/ycbv`` (the folder also needs a split such as ``test/`` from BOP's
    ``ycbv_base.zip`` / ``ycbv_test_bop19.zip`` or your own, which this does not fetch).
``grippers``
    The GitHub archive of ``mrudorfer/burg-toolkit`` (branch ``dev``, ``.zip`` or ``.tar.gz``);
    ``burg_toolkit/gripper/assets/<name>/`` is installed as ``<out>/<name>/`` (``model.urdf`` +
    ``meshes/``), the layout :func:`graspbench_core.grippers.get_gripper` reads through
    ``grippers_dir=`` / ``--grippers`` / ``$GRASPBENCH_GRIPPERS``. Upstream's asset folder
    names are the registry's names (burg-toolkit's gripper classes load
    ``get_asset_path('<name>/model.urdf')`` for exactly these nine); its other assets
    (``barrett_hand*``, ``rg2``, ``dummy_xyz_robot.urdf``) are not used and skipped.

How it works (:func:`fetch`):

1. **Download** (:func:`download`) streams to ``<name>.part`` in the download folder
   (default ``<out>/.graspbench-downloads/``) and reports progress through a callback. A
   ``.part`` left by an interrupted transfer is resumed with an HTTP ``Range`` request (with
   ``If-Range`` on the first response's ``ETag`` / ``Last-Modified``, so a changed file restarts
   instead of being spliced); a server that ignores ``Range`` (answers ``200``) restarts from
   byte 0. Network failures keep the ``.part`` for the next call; ``retries`` resumes inside one
   call. Only urllib from the standard library is used.
2. **Verify**: the archive's SHA-256 is always computed and reported; it is compared with
   ``sha256=`` when given. No checksum is built in for either default URL (the HF file may be
   re-uploaded and GitHub branch archives change with every commit), so by default nothing is
   compared: pass the reported digest next time to pin it. A mismatch deletes the archive.
3. **Extract** only the needed subtree into a temporary folder beside the target, check it
   (``models_info.json`` parses and every listed object has its ``.ply``; every gripper has a
   ``model.urdf`` whose meshes all exist), then move it into place with ``os.replace``: a
   failure at any step leaves no half-written folder, and the nine gripper folders are
   installed all together or not at all (a failed rename puts the old ones back). A corrupt
   archive or one without the expected folder is deleted (downloading it again would not help).

The library never prints; errors are :class:`FetchError` subclasses naming the URL / file and
what was expected.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import gzip
import hashlib
import http.client
import json
import logging
import lzma
import os
import re
import shutil
import tarfile
import tempfile
import time
import urllib.error
import urllib.parse
import urllib.request
import zipfile
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import IO, Literal

from . import __version__
from .atomic import atomic_write_text
from .grippers import GRIPPER_NAMES, GRIPPERS_ENV

__all__ = [
    "DEFAULT_URLS",
    "DOWNLOADS_DIRNAME",
    "FETCH_TARGETS",
    "GRIPPER_ASSET_FOLDERS",
    "KNOWN_SHA256",
    "MARKER_NAME",
    "ArchiveError",
    "ChecksumError",
    "DownloadError",
    "DownloadResult",
    "FetchError",
    "FetchProgress",
    "FetchResult",
    "FetchTarget",
    "download",
    "fetch",
    "sha256_file",
]

log = logging.getLogger(__name__)

FetchTarget = Literal["ycbv-models", "grippers"]
FETCH_TARGETS: tuple[FetchTarget, ...] = ("ycbv-models", "grippers")

DEFAULT_URLS: dict[str, str] = {
    # BOP's datasets are hosted on Hugging Face (the BOP site links there); older mirrors:
    # https://huggingface.co/datasets/bop-benchmark/datasets/resolve/main/ycbv/ycbv_models.zip
    # https://bop.felk.cvut.cz/media/data/bop_datasets/ycbv_models.zip
    "ycbv-models": "https://huggingface.co/datasets/bop-benchmark/ycbv/resolve/main/ycbv_models.zip",
    "grippers": "https://github.com/mrudorfer/burg-toolkit/archive/refs/heads/dev.zip",
}
"""Where each target comes from unless ``url=`` / ``--url`` says otherwise."""

KNOWN_SHA256: dict[str, str] = {}
"""Known archive digests per default URL (none: see the module docs)."""

GRIPPER_ASSET_FOLDERS: dict[str, str] = {name: name for name in GRIPPER_NAMES}
"""Registry name -> folder under upstream ``burg_toolkit/gripper/assets/`` (identical names)."""

GRIPPER_ASSETS_PREFIX = "burg_toolkit/gripper/assets/"
"""Where the gripper assets sit in the burg-toolkit repository."""

MARKER_NAME = ".graspbench_fetch.json"
"""Written inside every installed folder: where it came from (lets a second call reuse it)."""

DOWNLOADS_DIRNAME = ".graspbench-downloads"


# ---------------------------------------------------------------------------------------------
# Values and errors
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FetchProgress:
    """One progress report (passed to the ``progress`` callback)."""

    phase: Literal["download", "verify", "extract", "install"]
    """What is happening."""
    done_bytes: int
    """Bytes of the archive downloaded (``download``) or hashed (``verify``); 0 otherwise."""
    total_bytes: int | None
    """Archive size when known (the server may not say), else None."""
    resumed_from_bytes: int = 0
    """Bytes already present from an earlier, interrupted transfer (``download``)."""
    message: str = ""
    """Human-readable detail (``extract`` / ``install`` / restarts)."""


ProgressCallback = Callable[[FetchProgress], None]


@dataclass(frozen=True)
class DownloadResult:
    """What :func:`download` did."""

    path: Path
    """The complete archive."""
    url: str
    size_bytes: int
    sha256: str
    """SHA-256 (hex) of the complete file."""
    resumed_from_bytes: int
    """Bytes reused from an earlier ``.part`` (0 for a fresh or restarted transfer)."""
    restarted: bool
    """True when a ``.part`` existed but had to be thrown away (server ignored ``Range``,
    the file changed upstream, or the ``.part`` was longer than the file)."""
    reused: bool
    """True when the complete archive was already on disk (nothing downloaded)."""


@dataclass(frozen=True)
class FetchResult:
    """What :func:`fetch` installed and how to point the other commands at it."""

    target: FetchTarget
    root: Path
    """The folder to hand to the other commands (``--dataset`` / ``--grippers``)."""
    installed: tuple[Path, ...]
    """The folders written (``<out>/ycbv/models`` or ``<out>/<gripper>`` ...)."""
    url: str
    sha256: str
    """SHA-256 of the archive installed from (or recorded by the earlier fetch when reused)."""
    download: DownloadResult | None
    """None when the data was already installed from the same URL (nothing done)."""
    reused: bool
    usage: str
    """How to point the other commands at :attr:`root` (flag and/or environment variable)."""


class FetchError(RuntimeError):
    """Fetching failed; the message names the URL or file and what was expected."""


class DownloadError(FetchError):
    """Network failure or HTTP error. A ``.part`` file, if any, is kept for resuming."""

    def __init__(self, message: str, *, url: str, status: int | None = None) -> None:
        super().__init__(message)
        self.url = url
        self.status = status
        """HTTP status code (None for a network failure)."""


class ChecksumError(FetchError):
    """The archive's SHA-256 differs from the expected one (the archive was deleted)."""


class ArchiveError(FetchError):
    """The archive is corrupt or lacks the expected folder (the archive was deleted)."""


# ---------------------------------------------------------------------------------------------
# Download with resume
# ---------------------------------------------------------------------------------------------

_CONTENT_RANGE = re.compile(r"bytes\s+(\d+)-(\d+)/(\d+|\*)", re.IGNORECASE)


def sha256_file(path: str | Path, *, chunk_bytes: int = 1 << 20) -> str:
    """SHA-256 (lower-case hex) of the file at ``path``."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(chunk_bytes), b""):
            h.update(block)
    return h.hexdigest()


def _normalise_sha256(sha256: str | None) -> str | None:
    if sha256 is None:
        return None
    s = sha256.strip().lower()
    if not re.fullmatch(r"[0-9a-f]{64}", s):
        raise ValueError(f"sha256: expected 64 hexadecimal digits, got {sha256!r}")
    return s


def _archive_filename(url: str) -> str:
    """A file name for ``url``: its last path component plus a short hash of the whole URL."""
    tail = PurePosixPath(urllib.parse.urlparse(url).path).name or "download"
    tail = re.sub(r"[^A-Za-z0-9._-]", "_", tail)[:80]
    digest = hashlib.sha256(url.encode("utf-8")).hexdigest()[:10]
    return f"{digest}-{tail}"


def _read_meta(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _write_meta(path: Path, meta: dict) -> None:
    atomic_write_text(path, json.dumps(meta, indent=1, sort_keys=True))


def _header_total(resp: http.client.HTTPResponse) -> int | None:
    length = resp.headers.get("Content-Length")
    if length is not None and length.strip().isdigit():
        return int(length)
    return None


def _open(
    url: str, *, offset: int, validator: str | None, timeout_s: float
) -> http.client.HTTPResponse:
    headers = {
        "User-Agent": f"graspbench/{__version__} (python urllib)",
        "Accept-Encoding": "identity",
    }
    if offset > 0:
        headers["Range"] = f"bytes={offset}-"
        if validator:
            headers["If-Range"] = validator
    req = urllib.request.Request(url, headers=headers)
    return urllib.request.urlopen(req, timeout=timeout_s)


def _network_error(url: str, part: Path, done: int, total: int | None, exc: BaseException) -> str:
    of = f" of {total}" if total is not None else ""
    kept = (
        f"; {done}{of} bytes are kept in {part} and the next call resumes from there"
        if done > 0
        else ""
    )
    return f"download of {url} failed: {type(exc).__name__}: {exc}{kept}"


def _download_once(
    url: str,
    part: Path,
    meta_path: Path,
    *,
    progress: ProgressCallback | None,
    timeout_s: float,
    chunk_bytes: int,
) -> tuple[int, bool]:
    """One HTTP transfer into ``part``. Returns (bytes resumed from, restarted).

    Raises :class:`DownloadError` on network failure (``part`` kept) or HTTP error.
    """
    meta = _read_meta(meta_path)
    offset = part.stat().st_size if part.is_file() else 0
    if offset and meta.get("url") != url:
        log.info("%s: left by another URL (%s); starting over", part, meta.get("url"))
        offset = 0
    validator = (meta.get("etag") or meta.get("last_modified")) if offset else None
    if isinstance(validator, str) and validator.startswith("W/"):
        validator = meta.get("last_modified")  # weak ETags may not be used in If-Range
    restarted = False
    try:
        try:
            resp = _open(url, offset=offset, validator=validator, timeout_s=timeout_s)
        except urllib.error.HTTPError as exc:
            if exc.code == 416 and offset:
                # the .part already holds the whole file, or it is longer than the file
                size = re.search(r"/(\d+)\s*$", exc.headers.get("Content-Range", "") or "")
                exc.close()
                if size and int(size.group(1)) == offset:
                    return offset, False
                log.info("%s: server refused range %d- (416); starting over", url, offset)
                offset, restarted = 0, True
                resp = _open(url, offset=0, validator=None, timeout_s=timeout_s)
            else:
                raise
    except urllib.error.HTTPError as exc:
        reason = exc.reason if isinstance(exc.reason, str) else ""
        exc.close()
        raise DownloadError(
            f"download of {url} failed: HTTP {exc.code} {reason}".rstrip()
            + " (expected 200 with the archive; check the URL / --url)",
            url=url,
            status=exc.code,
        ) from exc
    except (urllib.error.URLError, OSError, http.client.HTTPException) as exc:
        raise DownloadError(_network_error(url, part, offset, None, exc), url=url) from exc

    with resp:
        status = resp.status
        total: int | None
        if offset and status == 206:
            m = _CONTENT_RANGE.search(resp.headers.get("Content-Range", "") or "")
            if m is None or int(m.group(1)) != offset:
                # a range we did not ask for: take the whole file again
                log.info("%s: unexpected Content-Range %r; starting over", url, m and m.group(0))
                resp.close()
                part.unlink(missing_ok=True)
                return _download_once(
                    url,
                    part,
                    meta_path,
                    progress=progress,
                    timeout_s=timeout_s,
                    chunk_bytes=chunk_bytes,
                )
            total = int(m.group(3)) if m.group(3) != "*" else None
            mode = "ab"
            log.info("%s: resuming at byte %d", url, offset)
        else:
            if status != 200:
                raise DownloadError(
                    f"download of {url} failed: HTTP {status} (expected 200 or 206)",
                    url=url,
                    status=status,
                )
            if offset:
                log.info("%s: server sent the whole file (200, Range ignored); restarting", url)
                restarted = True
            offset = 0
            total = _header_total(resp)
            mode = "wb"
            _write_meta(
                meta_path,
                {
                    "url": url,
                    "etag": resp.headers.get("ETag"),
                    "last_modified": resp.headers.get("Last-Modified"),
                    "total_bytes": total,
                },
            )
        done = offset
        if progress is not None:
            progress(
                FetchProgress(
                    "download",
                    done,
                    total,
                    resumed_from_bytes=offset,
                    message="restarted from byte 0: the server sent the whole file"
                    if restarted
                    else "",
                )
            )
        with open(part, mode) as fh:
            while True:
                try:
                    chunk = resp.read(chunk_bytes)
                except (OSError, http.client.HTTPException) as exc:
                    fh.flush()
                    raise DownloadError(
                        _network_error(url, part, done, total, exc), url=url
                    ) from exc
                if not chunk:
                    break
                fh.write(chunk)
                done += len(chunk)
                if progress is not None:
                    progress(FetchProgress("download", done, total, resumed_from_bytes=offset))
        if total is not None and done != total:
            raise DownloadError(
                _network_error(
                    url,
                    part,
                    done,
                    total,
                    ConnectionError("the server closed the connection before the end"),
                ),
                url=url,
            )
    return offset, restarted


def download(
    url: str,
    dest: str | Path,
    *,
    sha256: str | None = None,
    progress: ProgressCallback | None = None,
    retries: int = 2,
    retry_wait_s: float = 1.0,
    timeout_s: float = 60.0,
    chunk_bytes: int = 1 << 20,
) -> DownloadResult:
    """Download ``url`` to ``dest``, resuming ``<dest>.part`` if an earlier call left one.

    ``dest`` appears only once the transfer is complete (it is renamed from ``<dest>.part``);
    an existing ``dest`` is taken as complete and not downloaded again. ``retries`` further
    attempts (each resuming) follow a network failure, ``retry_wait_s * attempt`` apart; HTTP
    errors are not retried.

    Raises
    ------
    DownloadError
        Network failure (``<dest>.part`` kept for the next call) or HTTP error status.
    ChecksumError
        ``sha256`` given and the file's digest differs (``dest`` and the ``.part`` deleted).
    ValueError
        ``sha256`` is not 64 hex digits, or ``retries`` is negative.
    """
    expected = _normalise_sha256(sha256)
    if retries < 0:
        raise ValueError(f"retries: expected >= 0, got {retries}")
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    part = dest.with_name(dest.name + ".part")
    meta_path = dest.with_name(dest.name + ".part.json")
    reused = dest.is_file()
    resumed_from, restarted = 0, False
    if not reused:
        for attempt in range(retries + 1):
            try:
                resumed_from, restarted_now = _download_once(
                    url,
                    part,
                    meta_path,
                    progress=progress,
                    timeout_s=timeout_s,
                    chunk_bytes=chunk_bytes,
                )
                restarted = restarted or restarted_now
                break
            except DownloadError as exc:
                if exc.status is not None or attempt == retries:
                    raise
                log.warning("%s (attempt %d of %d); retrying", exc, attempt + 1, retries + 1)
                time.sleep(retry_wait_s * (attempt + 1))
        os.replace(part, dest)
        meta_path.unlink(missing_ok=True)
    size = dest.stat().st_size
    if progress is not None:
        progress(FetchProgress("verify", 0, size, message=f"SHA-256 of {dest.name}"))
    digest = sha256_file(dest)
    if progress is not None:
        progress(FetchProgress("verify", size, size, message=f"SHA-256 of {dest.name}"))
    if expected is not None and digest != expected:
        dest.unlink(missing_ok=True)
        raise ChecksumError(
            f"{url}: SHA-256 mismatch: expected {expected}, got {digest} ({size} bytes); "
            f"the download was deleted"
        )
    return DownloadResult(
        path=dest,
        url=url,
        size_bytes=size,
        sha256=digest,
        resumed_from_bytes=resumed_from,
        restarted=restarted,
        reused=reused,
    )


# ---------------------------------------------------------------------------------------------
# Archives (zip / tar, any compression tarfile reads)
# ---------------------------------------------------------------------------------------------

_CORRUPT = (zipfile.BadZipFile, tarfile.TarError, EOFError, zlib.error, gzip.BadGzipFile)
_CORRUPT = (*_CORRUPT, lzma.LZMAError)


class _Archive:
    """Read-only view of a zip or tar archive: regular file members by POSIX path."""

    def __init__(self, path: Path, *, origin: str) -> None:
        self.path = path
        self.origin = origin
        with open(path, "rb") as fh:
            magic = fh.read(4)
        try:
            if magic[:2] == b"PK":
                self._zip: zipfile.ZipFile | None = zipfile.ZipFile(path)
                self._tar: tarfile.TarFile | None = None
                infos = [i for i in self._zip.infolist() if not i.is_dir()]
                self._members: dict[str, object] = {i.filename: i for i in infos}
            else:
                self._zip = None
                self._tar = tarfile.open(path, "r:*")  # noqa: SIM115 - closed by close()
                members = self._tar.getmembers()
                skipped = [m.name for m in members if not (m.isfile() or m.isdir())]
                if skipped:
                    log.info("%s: skipping %d links / special members", path, len(skipped))
                self._members = {m.name: m for m in members if m.isfile()}
        except _CORRUPT as exc:
            raise ArchiveError(
                f"{path} (from {origin}): not a readable zip or tar archive "
                f"({type(exc).__name__}: {exc})"
            ) from exc
        for name in self._members:
            p = PurePosixPath(name)
            if p.is_absolute() or ".." in p.parts or "\\" in name:
                self.close()
                raise ArchiveError(f"{path} (from {origin}): unsafe member path {name!r}")

    def names(self) -> list[str]:
        return list(self._members)

    def close(self) -> None:
        if self._zip is not None:
            self._zip.close()
        if self._tar is not None:
            self._tar.close()

    def _open(self, name: str) -> IO[bytes]:
        member = self._members[name]
        if self._zip is not None:
            assert isinstance(member, zipfile.ZipInfo)
            return self._zip.open(member)
        assert self._tar is not None and isinstance(member, tarfile.TarInfo)
        fh = self._tar.extractfile(member)
        assert fh is not None
        return fh

    def extract_tree(self, prefix: str, dest: Path) -> int:
        """Write every member under ``prefix`` (ending in ``/``) below ``dest``; count them."""
        n = 0
        for name in self.names():
            if not name.startswith(prefix) or name == prefix:
                continue
            out = dest.joinpath(*PurePosixPath(name[len(prefix) :]).parts)
            out.parent.mkdir(parents=True, exist_ok=True)
            try:
                with self._open(name) as src, open(out, "wb") as fh:
                    shutil.copyfileobj(src, fh, 1 << 20)
            except _CORRUPT as exc:
                raise ArchiveError(
                    f"{self.path} (from {self.origin}): member {name!r} is corrupt "
                    f"({type(exc).__name__}: {exc})"
                ) from exc
            n += 1
        return n

    def read_bytes(self, name: str) -> bytes:
        try:
            with self._open(name) as src:
                return src.read()
        except _CORRUPT as exc:
            raise ArchiveError(
                f"{self.path} (from {self.origin}): member {name!r} is corrupt "
                f"({type(exc).__name__}: {exc})"
            ) from exc


@contextlib.contextmanager
def _open_archive(path: Path, *, origin: str) -> Iterator[_Archive]:
    archive = _Archive(path, origin=origin)
    try:
        yield archive
    finally:
        archive.close()


def _top_level(names: list[str], limit: int = 12) -> str:
    tops = sorted({n.split("/", 1)[0] + ("/" if "/" in n else "") for n in names})
    more = f", ... ({len(tops)} in all)" if len(tops) > limit else ""
    return ", ".join(tops[:limit]) + more if tops else "nothing"


# ---------------------------------------------------------------------------------------------
# Staging and atomic install
# ---------------------------------------------------------------------------------------------


@contextlib.contextmanager
def _staging_dir(beside: Path) -> Iterator[Path]:
    """A temporary folder in ``beside`` (same file system as the targets), always removed."""
    beside.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=beside, prefix=".graspbench-fetch-"))
    try:
        yield tmp
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _install_all(staged: dict[str, Path], root: Path) -> None:
    """Move every ``staged`` entry (folder or file) to ``root / name``: all of them or none.

    Existing entries are first moved aside into one hidden folder in ``root``; if any rename
    fails, the entries already put in place go back to staging and the old ones are restored,
    so a failure never leaves old and new grippers mixed. Renames only (same file system).
    """
    aside = Path(tempfile.mkdtemp(dir=root, prefix=".graspbench-old-"))
    moved_aside: list[str] = []
    installed: list[str] = []
    try:
        for name in staged:
            if (root / name).exists():
                os.replace(root / name, aside / name)
                moved_aside.append(name)
        for name, entry in staged.items():
            os.replace(entry, root / name)
            installed.append(name)
    except BaseException:
        for name in reversed(installed):
            os.replace(root / name, staged[name])
        for name in reversed(moved_aside):
            os.replace(aside / name, root / name)
        shutil.rmtree(aside, ignore_errors=True)
        raise
    shutil.rmtree(aside, ignore_errors=True)


def _marker(target: Path) -> dict:
    return _read_meta(target / MARKER_NAME)


def _write_marker(folder: Path, *, target: FetchTarget, url: str, sha256: str) -> None:
    stamp = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    atomic_write_text(
        folder / MARKER_NAME,
        json.dumps(
            {
                "target": target,
                "url": url,
                "sha256": sha256,
                "fetched_utc": stamp,
                "graspbench": __version__,
            },
            indent=1,
            sort_keys=True,
        )
        + "\n",
    )


def _check_targets(
    targets: list[Path], *, url: str, sha256: str | None, force: bool
) -> dict | None:
    """The common marker when every target exists from ``url`` (nothing to do), else None.

    Raises ``ValueError`` when a target exists that this URL did not install and ``force`` is
    off (so nobody's data is overwritten by surprise).
    """
    present = [t for t in targets if t.exists()]
    if not present or force:
        return None
    markers = [_marker(t) for t in present]
    ours = all(
        m.get("url") == url and (sha256 is None or m.get("sha256") == sha256) for m in markers
    )
    if ours and len(present) == len(targets):
        return markers[0]
    if ours:
        return None  # a partial earlier install from the same URL: complete it
    foreign = [str(t) for t, m in zip(present, markers, strict=True) if m.get("url") != url]
    raise ValueError(
        f"{', '.join(foreign or map(str, present))}: already exist"
        + (" and were not fetched from " + url if foreign else " with another checksum")
        + "; pass --force (force=True) to replace them"
    )


# ---------------------------------------------------------------------------------------------
# The two targets
# ---------------------------------------------------------------------------------------------

_MODELS_INFO = re.compile(r"^((?:[^/]+/)*)models/models_info\.json$")


def _stage_ycbv_models(archive: _Archive, staging: Path) -> Path:
    from .bop.models_info import read_models_info

    names = archive.names()
    prefixes = sorted(
        (m.group(1) for n in names if (m := _MODELS_INFO.match(n))), key=lambda p: (len(p), p)
    )
    if not prefixes:
        raise ArchiveError(
            f"{archive.path} (from {archive.origin}): no models/models_info.json inside "
            f"(expected BOP's layout models/obj_0000NN.ply + models/models_info.json); the "
            f"archive holds {_top_level(names)}"
        )
    prefix = prefixes[0] + "models/"
    staged = staging / "models"
    staged.mkdir()
    n = archive.extract_tree(prefix, staged)
    info_path = staged / "models_info.json"
    try:
        infos = read_models_info(info_path)
    except (ValueError, FileNotFoundError) as exc:
        raise ArchiveError(
            f"{archive.path} (from {archive.origin}): {prefix}models_info.json is not a valid "
            f"BOP models_info: {exc}"
        ) from exc
    missing = [i for i in sorted(infos) if not (staged / f"obj_{i:06d}.ply").is_file()]
    if missing:
        raise ArchiveError(
            f"{archive.path} (from {archive.origin}): {prefix} lacks the model files of "
            f"objects {missing} listed in models_info.json (expected obj_NNNNNN.ply each)"
        )
    log.info("%s: %d files of %s extracted (%d objects)", archive.path, n, prefix, len(infos))
    return staged


def _stage_grippers(archive: _Archive, staging: Path) -> dict[str, Path]:
    from .grippers import check_urdf_meshes

    names = archive.names()
    roots = sorted(
        {n[: n.index(GRIPPER_ASSETS_PREFIX)] for n in names if GRIPPER_ASSETS_PREFIX in n},
        key=lambda p: (len(p), p),
    )
    if not roots:
        raise ArchiveError(
            f"{archive.path} (from {archive.origin}): no {GRIPPER_ASSETS_PREFIX} folder inside "
            f"(expected the burg-toolkit repository archive); the archive holds "
            f"{_top_level(names)}"
        )
    root = roots[0]
    assets = root + GRIPPER_ASSETS_PREFIX
    found = sorted({n[len(assets) :].split("/", 1)[0] for n in names if n.startswith(assets)})
    missing = [
        f"{name} (upstream {folder}/model.urdf)"
        for name, folder in GRIPPER_ASSET_FOLDERS.items()
        if f"{assets}{folder}/model.urdf" not in archive.names()
    ]
    if missing:
        raise ArchiveError(
            f"{archive.path} (from {archive.origin}): {assets} lacks {', '.join(missing)}; "
            f"it holds {', '.join(found) or 'nothing'}"
        )
    unused = sorted(set(found) - set(GRIPPER_ASSET_FOLDERS.values()))
    if unused:
        log.info("%s: skipping upstream assets graspbench does not use: %s", archive.path, unused)
    staged: dict[str, Path] = {}
    for name, folder in GRIPPER_ASSET_FOLDERS.items():
        dest = staging / name
        dest.mkdir()
        archive.extract_tree(f"{assets}{folder}/", dest)
        try:
            check_urdf_meshes(dest / "model.urdf")
        except (FileNotFoundError, ValueError) as exc:
            raise ArchiveError(
                f"{archive.path} (from {archive.origin}): gripper {name!r} "
                f"({assets}{folder}/) is incomplete: "
                + str(exc).replace(str(dest), f"{assets}{folder}")
            ) from exc
        staged[name] = dest
    for lic in ("LICENSE.md", "LICENSE", "LICENSE.txt"):
        if root + lic in names:
            (staging / "LICENSE-burg-toolkit.md").write_bytes(archive.read_bytes(root + lic))
            break
    return staged


def _usage(target: FetchTarget, root: Path) -> str:
    if target == "grippers":
        return (
            f"pass --grippers {root} to the commands that take a gripper, or set "
            f"{GRIPPERS_ENV}={root}"
        )
    return (
        f"pass --dataset {root} to the commands that read a BOP dataset (it also needs a split "
        f"folder such as {root / 'test'}: BOP's ycbv_base.zip / ycbv_test_bop19.zip, not "
        f"fetched here)"
    )


def fetch(
    target: FetchTarget,
    out_dir: str | Path,
    *,
    url: str | None = None,
    sha256: str | None = None,
    force: bool = False,
    download_dir: str | Path | None = None,
    keep_archive: bool = False,
    progress: ProgressCallback | None = None,
    retries: int = 2,
    retry_wait_s: float = 1.0,
    timeout_s: float = 60.0,
    chunk_bytes: int = 1 << 20,
) -> FetchResult:
    """Download, verify and install ``target`` under ``out_dir`` (see the module docs).

    - ``ycbv-models``: ``<out_dir>/ycbv/models/``; :attr:`FetchResult.root` is
      ``<out_dir>/ycbv`` (for ``--dataset``).
    - ``grippers``: ``<out_dir>/<gripper>/`` for the nine grippers (plus
      ``LICENSE-burg-toolkit.md``); :attr:`FetchResult.root` is ``<out_dir>`` (for
      ``--grippers`` / ``$GRASPBENCH_GRIPPERS``).

    A folder already installed from the same ``url`` (and ``sha256``, when given) is reused
    without downloading; a folder that came from elsewhere is only replaced with ``force``.
    The archive is downloaded to ``download_dir`` (default ``<out_dir>/.graspbench-downloads``)
    and deleted after a successful install unless ``keep_archive``.

    Raises
    ------
    DownloadError
        Network failure (the partial download is kept: call again to resume) or HTTP error.
    ChecksumError
        The archive's SHA-256 differs from ``sha256`` (archive deleted).
    ArchiveError
        Corrupt archive, or the expected folder / files are missing from it (archive deleted).
    ValueError
        Unknown ``target``, malformed ``sha256``, or the target folder exists from another
        source and ``force`` is off.
    """
    if target not in FETCH_TARGETS:
        raise ValueError(f"target: expected one of {', '.join(FETCH_TARGETS)}, got {target!r}")
    url = url or DEFAULT_URLS[target]
    expected = _normalise_sha256(sha256) or KNOWN_SHA256.get(url)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: expected a folder, found a file")
    if target == "ycbv-models":
        root = out / "ycbv"
        targets = [root / "models"]
    else:
        root = out
        targets = [out / name for name in GRIPPER_ASSET_FOLDERS]
    usage = _usage(target, root)

    existing = _check_targets(targets, url=url, sha256=expected, force=force)
    if existing is not None:
        log.info("%s: already fetched from %s; nothing to do", root, url)
        return FetchResult(
            target=target,
            root=root,
            installed=tuple(targets),
            url=url,
            sha256=str(existing.get("sha256", "")),
            download=None,
            reused=True,
            usage=usage,
        )

    downloads = Path(download_dir) if download_dir is not None else out / DOWNLOADS_DIRNAME
    result = download(
        url,
        downloads / _archive_filename(url),
        sha256=expected,
        progress=progress,
        retries=retries,
        retry_wait_s=retry_wait_s,
        timeout_s=timeout_s,
        chunk_bytes=chunk_bytes,
    )
    archive_path = result.path
    if progress is not None:
        progress(FetchProgress("extract", 0, None, message=f"extracting {target}"))
    try:
        with _staging_dir(root) as staging, _open_archive(archive_path, origin=url) as archive:
            if target == "ycbv-models":
                staged = {"models": _stage_ycbv_models(archive, staging)}
            else:
                staged = _stage_grippers(archive, staging)
            for folder in staged.values():
                _write_marker(folder, target=target, url=url, sha256=result.sha256)
            if progress is not None:
                progress(FetchProgress("install", 0, None, message=f"installing into {root}"))
            entries = dict(staged)
            lic = staging / "LICENSE-burg-toolkit.md"
            if lic.is_file():
                entries[lic.name] = lic
            _install_all(entries, root)
    except ArchiveError:
        archive_path.unlink(missing_ok=True)
        raise
    if not keep_archive:
        archive_path.unlink(missing_ok=True)
        with contextlib.suppress(OSError):
            downloads.rmdir()  # only when empty
    log.info("%s installed into %s (sha256 %s)", url, root, result.sha256)
    return FetchResult(
        target=target,
        root=root,
        installed=tuple(targets),
        url=url,
        sha256=result.sha256,
        download=result,
        reused=False,
        usage=usage,
    )
