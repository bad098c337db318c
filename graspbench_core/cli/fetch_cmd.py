"""``graspbench data fetch ycbv-models|grippers|published-assets``: download real data (see
:mod:`..fetch` and :mod:`..fetch_published_assets`).

Wired into the ``data`` group by :func:`register_fetch` (called with the ``data`` parser's
subparsers).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from ..fetch import DEFAULT_URLS, FETCH_TARGETS, FetchError, FetchProgress, fetch

__all__ = ["register_fetch"]

PUBLISHED = "published-assets"
T = TypeVar("T")


def register_fetch(data_subparsers: argparse._SubParsersAction) -> None:
    """Add the ``fetch`` sub-subcommand to the ``data`` group's ``data_subparsers``."""
    p = data_subparsers.add_parser(
        "fetch",
        help="download real data: BOP YCB-V models or the burg-toolkit gripper assets",
        description=(
            "Download real data (needs internet) and install it where the other commands read "
            "it. ycbv-models: BOP's ycbv_models.zip; its models/ folder (the dataset's models; "
            "models_eval/ and models_fine/ are skipped) becomes OUT/ycbv/models/. grippers: the "
            "burg-toolkit repository archive (branch dev); burg_toolkit/gripper/assets/<name>/ "
            "becomes OUT/<name>/ for the nine grippers. published-assets: the paper's release "
            "(Hugging Face varunburde/perceptpick), its meshes/ and pose_estimates/ of every "
            "method into OUT/ycbv/<Method>/ ([published_assets] root = OUT/ycbv), each file "
            "verified against the Hub's digest. Interrupted downloads resume on the next "
            "call; extraction is atomic (no half-written folder on failure)."
        ),
        epilog=f"default URLs: ycbv-models {DEFAULT_URLS['ycbv-models']} ; "
        f"grippers {DEFAULT_URLS['grippers']}",
    )
    p.add_argument("what", choices=(*FETCH_TARGETS, PUBLISHED), help="what to download")
    p.add_argument(
        "--out",
        required=True,
        type=Path,
        metavar="DIR",
        help="install folder (ycbv-models: DIR/ycbv/models; grippers: DIR/<gripper>)",
    )
    p.add_argument(
        "--url",
        default=None,
        help="archive URL (default: the official one); published-assets: the Hub's base URL",
    )
    p.add_argument(
        "--parts",
        nargs="+",
        default=None,
        metavar="PART",
        help="published-assets: the folders of each method to fetch (default: meshes "
        "pose_estimates; also vhacd urdf)",
    )
    p.add_argument(
        "--methods",
        nargs="+",
        default=None,
        metavar="METHOD",
        help="published-assets: the method folders to fetch (default: all, e.g. GT BakedSDF)",
    )
    p.add_argument(
        "--sha256",
        default=None,
        metavar="HEX",
        help="expected SHA-256 of the archive (none is known by default: the digest of what "
        "was downloaded is printed so you can pin it)",
    )
    p.add_argument(
        "--force", action="store_true", help="replace folders that exist from another source"
    )
    p.add_argument(
        "--download-dir",
        type=Path,
        default=None,
        metavar="DIR",
        help="where the (partial) archive is kept (default OUT/.graspbench-downloads)",
    )
    p.add_argument("--keep-archive", action="store_true", help="keep the archive after installing")
    p.add_argument(
        "--retries", type=int, default=2, help="resumed retries after a network failure (2)"
    )
    p.add_argument("--timeout", type=float, default=60.0, help="network timeout, seconds (60)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_fetch)


class _Bar:
    """Progress callback: a tqdm bar for the download, one line for the later phases."""

    def __init__(self, *, enabled: bool) -> None:
        self.enabled = enabled
        self.bar: Any = None

    def __call__(self, ev: FetchProgress) -> None:
        if ev.phase == "download":
            if not self.enabled:
                return
            if self.bar is None or ev.done_bytes < self.bar.n:
                self._close()
                from tqdm import tqdm

                self.bar = tqdm(
                    total=ev.total_bytes,
                    initial=ev.done_bytes,
                    unit="B",
                    unit_scale=True,
                    unit_divisor=1024,
                    desc="download",
                    file=sys.stderr,
                )
                if ev.resumed_from_bytes:
                    self.bar.write(f"resuming at {ev.resumed_from_bytes} bytes", file=sys.stderr)
                if ev.message:
                    self.bar.write(ev.message, file=sys.stderr)
            self.bar.update(ev.done_bytes - self.bar.n)
            return
        self._close()
        if ev.message and ev.done_bytes == 0:
            print(f"{ev.message} ...", file=sys.stderr, flush=True)

    def _close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _with_progress(args: argparse.Namespace, call: Callable[[_Bar], T]) -> T | None:
    """``call(bar)`` with a progress bar; None after printing why it failed."""
    bar = _Bar(enabled=not args.no_progress)
    try:
        return call(bar)
    except (FetchError, ValueError, OSError) as exc:
        print(f"graspbench data fetch: error: {exc}", file=sys.stderr)
        return None
    finally:
        bar._close()


def _fetch_published(args: argparse.Namespace) -> int:
    from ..fetch_published_assets import DEFAULT_BASE_URL, DEFAULT_PARTS, fetch_published_assets

    base = args.url or DEFAULT_BASE_URL
    print(f"graspbench data fetch {PUBLISHED}: {base} (varunburde/perceptpick)", flush=True)
    result = _with_progress(
        args,
        lambda bar: fetch_published_assets(
            args.out,
            base_url=base,
            parts=tuple(args.parts or DEFAULT_PARTS),
            methods=args.methods,
            progress=bar,
            retries=args.retries,
            timeout_s=args.timeout,
        ),
    )
    if result is None:
        return 1
    print(
        f"{len(result.downloaded)} file(s) downloaded, {len(result.reused)} already there "
        f"({result.total_bytes / 1e6:.1f} MB in all, each verified against the Hub's digest)"
    )
    print(f"data is in {result.root}")
    print(f'use it: [published_assets] root = "{result.root}" in an experiment file')
    return 0


def _fetch(args: argparse.Namespace) -> int:
    if args.what == PUBLISHED:
        return _fetch_published(args)
    url = args.url or DEFAULT_URLS[args.what]
    print(f"graspbench data fetch {args.what}: {url}", flush=True)
    result = _with_progress(
        args,
        lambda bar: fetch(
            args.what,
            args.out,
            url=args.url,
            sha256=args.sha256,
            force=args.force,
            download_dir=args.download_dir,
            keep_archive=args.keep_archive,
            progress=bar,
            retries=args.retries,
            timeout_s=args.timeout,
        ),
    )
    if result is None:
        return 1
    if result.reused:
        print(f"already present (fetched earlier from {result.url}): {result.root}")
    else:
        dl = result.download
        assert dl is not None
        how = f"resumed at {dl.resumed_from_bytes} bytes" if dl.resumed_from_bytes else ""
        how = "restarted from byte 0 (the server sent the whole file)" if dl.restarted else how
        print(
            f"downloaded {dl.size_bytes} bytes" + (f", {how}" if how else "") + f"; sha256 "
            f"{dl.sha256}" + ("" if args.sha256 else " (not checked: pass --sha256 to pin it)")
        )
        if args.keep_archive:
            print(f"archive kept: {dl.path}")
    if len(result.installed) == 1:
        print(f"installed: {result.installed[0]}")
    else:
        names = ", ".join(folder.name for folder in result.installed)
        print(f"installed: {len(result.installed)} folders in {result.root}: {names}")
    print(f"data is in {result.root}")
    print(f"use it: {result.usage}")
    return 0
