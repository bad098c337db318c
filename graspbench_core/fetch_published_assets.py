"""Download the paper's released assets (the Hugging Face dataset ``varunburde/perceptpick``)
into the layout :mod:`graspbench_core.published_assets` reads.

The release is a tree of files, not an archive: ``ycbv/<Method>/{meshes,vhacd,urdf,
pose_estimates}/...`` for ``GT`` and eight reconstruction methods (~5.6 GB in all). What
graspbench reads is ``meshes/`` and ``pose_estimates/`` (:data:`DEFAULT_PARTS`, a fraction of
that); ``parts=`` takes more.

1. **List** the tree through the Hub's API (``<base>/api/datasets/<repo>/tree/<revision>/ycbv
   ?recursive=true``, following ``Link: <...>; rel="next"`` pages): each file's path, size and
   digest (the SHA-256 of a Git LFS file, the Git blob SHA-1 of a small one).
2. **Download** each wanted file from ``<base>/datasets/<repo>/resolve/<revision>/<path>`` with
   :func:`graspbench_core.fetch.download`: an interrupted file resumes from its ``.part``; the
   file appears under ``<out>/ycbv/...`` only once complete.
3. **Verify** every file against its listed digest (a mismatch deletes it and is an error); the
   verified files are kept in ``<out>/ycbv/.graspbench_fetch.json``, so a second call downloads
   only what is missing or changed.

Errors are :class:`~graspbench_core.fetch.FetchError` subclasses naming the URL or file.
"""

from __future__ import annotations

import hashlib
import json
import logging
import re
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from . import __version__
from .atomic import atomic_write_text
from .fetch import ChecksumError, DownloadError, ProgressCallback, download

__all__ = [
    "DEFAULT_BASE_URL",
    "DEFAULT_PARTS",
    "DEFAULT_REPO",
    "PublishedAssetsFetch",
    "ReleaseFile",
    "fetch_published_assets",
    "git_blob_oid",
    "list_release",
]

log = logging.getLogger(__name__)

DEFAULT_BASE_URL = "https://huggingface.co"
DEFAULT_REPO = "varunburde/perceptpick"
DEFAULT_PARTS: tuple[str, ...] = ("meshes", "pose_estimates")
"""The folders of each method graspbench reads (``vhacd``, ``urdf``: the published code's own)."""
MANIFEST_NAME = ".graspbench_fetch.json"
_NEXT_RE = re.compile(r'<([^>]+)>\s*;\s*rel="?next"?')


@dataclass(frozen=True)
class ReleaseFile:
    """One file of the release, as the Hub lists it."""

    path: str
    """``ycbv/<Method>/<part>/<name>``."""
    size: int
    sha256: str | None
    """The SHA-256 of its content (Git LFS files), else None."""
    git_oid: str
    """The Git blob id (SHA-1 of ``blob <size>\\0`` + content)."""


@dataclass(frozen=True)
class PublishedAssetsFetch:
    """What :func:`fetch_published_assets` did."""

    root: Path
    """``<out>/ycbv``: what ``[published_assets] root`` takes."""
    downloaded: tuple[str, ...]
    reused: tuple[str, ...]
    """Files already there and verified by an earlier call."""
    total_bytes: int


def _get_json(url: str, *, timeout_s: float) -> tuple[object, str | None]:
    req = urllib.request.Request(
        url, headers={"User-Agent": f"graspbench/{__version__} (python urllib)"}
    )
    try:
        with urllib.request.urlopen(req, timeout=timeout_s) as resp:
            body = resp.read()
            link = resp.headers.get("Link")
    except urllib.error.HTTPError as exc:
        raise DownloadError(
            f"{url}: HTTP {exc.code} {exc.reason}", url=url, status=exc.code
        ) from exc
    except (urllib.error.URLError, OSError) as exc:
        raise DownloadError(f"{url}: {type(exc).__name__}: {exc}", url=url) from exc
    try:
        data = json.loads(body)
    except ValueError as exc:
        raise DownloadError(f"{url}: not a JSON file listing ({exc})", url=url) from exc
    m = _NEXT_RE.search(link or "")
    return data, (urllib.parse.urljoin(url, m.group(1)) if m else None)


def list_release(
    *,
    base_url: str = DEFAULT_BASE_URL,
    repo: str = DEFAULT_REPO,
    revision: str = "main",
    timeout_s: float = 60.0,
) -> list[ReleaseFile]:
    """Every file under the release's ``ycbv/`` (all pages of the Hub's tree listing)."""
    url: str | None = (
        f"{base_url.rstrip('/')}/api/datasets/{repo}/tree/{revision}/ycbv?recursive=true"
    )
    out: list[ReleaseFile] = []
    while url is not None:
        data, url_next = _get_json(url, timeout_s=timeout_s)
        if not isinstance(data, list):
            raise DownloadError(
                f"{url}: expected a list of files, got {type(data).__name__}", url=url
            )
        for k, entry in enumerate(data):
            if not isinstance(entry, dict) or entry.get("type") != "file":
                continue
            try:
                lfs = entry.get("lfs") or {}
                out.append(
                    ReleaseFile(
                        path=str(entry["path"]),
                        size=int(entry["size"]),
                        sha256=str(lfs["oid"]) if "oid" in lfs else None,
                        git_oid=str(entry["oid"]),
                    )
                )
            except (KeyError, TypeError, ValueError) as exc:
                raise DownloadError(
                    f"{url}: entry {k}: expected path, size and oid, got {entry!r} ({exc})",
                    url=url,
                ) from exc
        url = url_next
    return out


def git_blob_oid(path: Path) -> str:
    """The Git blob id of a file (how the Hub names a file that is not in Git LFS)."""
    h = hashlib.sha1(f"blob {path.stat().st_size}\0".encode())  # Git's id, not security
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _wanted(f: ReleaseFile, parts: Sequence[str], methods: Sequence[str] | None) -> bool:
    bits = f.path.split("/")
    if len(bits) < 4 or bits[0] != "ycbv" or ".." in bits:
        return False
    return bits[2] in parts and (methods is None or bits[1] in methods)


def fetch_published_assets(
    out_dir: str | Path,
    *,
    base_url: str = DEFAULT_BASE_URL,
    repo: str = DEFAULT_REPO,
    revision: str = "main",
    parts: Sequence[str] = DEFAULT_PARTS,
    methods: Sequence[str] | None = None,
    progress: ProgressCallback | None = None,
    retries: int = 2,
    retry_wait_s: float = 1.0,
    timeout_s: float = 60.0,
) -> PublishedAssetsFetch:
    """Download the release's ``parts`` (of ``methods``, default all) into ``<out_dir>/ycbv``,
    resuming and verifying every file (see the module docs)."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: expected a folder, found a file")
    root = out / "ycbv"
    files = [
        f
        for f in list_release(base_url=base_url, repo=repo, revision=revision, timeout_s=timeout_s)
        if _wanted(f, parts, methods)
    ]
    if not files:
        raise DownloadError(
            f"{base_url}: the release {repo}@{revision} lists no file under ycbv/<Method>/"
            f"{{{','.join(parts)}}}/",
            url=base_url,
        )
    manifest_path = root / MANIFEST_NAME
    try:
        manifest: dict[str, dict] = json.loads(manifest_path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        manifest = {}
    downloaded, reused = [], []
    for f in files:
        dest = out / f.path
        rel = f.path.removeprefix("ycbv/")
        known = manifest.get(rel)
        if known == {"size": f.size, "git_oid": f.git_oid} and dest.is_file():
            reused.append(rel)
            continue
        if dest.is_file() and dest.stat().st_size != f.size:
            dest.unlink()  # an older version: fetched again
        url = f"{base_url.rstrip('/')}/datasets/{repo}/resolve/{revision}/" + urllib.parse.quote(
            f.path
        )
        download(
            url,
            dest,
            sha256=f.sha256,
            progress=progress,
            retries=retries,
            retry_wait_s=retry_wait_s,
            timeout_s=timeout_s,
        )
        if f.sha256 is None and git_blob_oid(dest) != f.git_oid:
            got = git_blob_oid(dest)
            dest.unlink()
            raise ChecksumError(
                f"{url}: Git blob id mismatch: expected {f.git_oid}, got {got} ({f.size} bytes); "
                "the download was deleted"
            )
        manifest[rel] = {"size": f.size, "git_oid": f.git_oid}
        atomic_write_text(manifest_path, json.dumps(manifest, indent=1, sort_keys=True))
        downloaded.append(rel)
        log.info("published assets: %s (%d bytes)", rel, f.size)
    return PublishedAssetsFetch(
        root=root,
        downloaded=tuple(downloaded),
        reused=tuple(reused),
        total_bytes=sum(f.size for f in files),
    )
