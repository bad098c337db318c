"""Arguments that several subcommands share."""

from __future__ import annotations

import argparse
import os
from collections.abc import Mapping
from pathlib import Path


def add_grippers_argument(p: argparse.ArgumentParser) -> None:
    """``--grippers DIR``: the real gripper asset folder (burg-toolkit layout)."""
    p.add_argument(
        "--grippers",
        type=Path,
        default=None,
        metavar="DIR",
        help="gripper asset folder (<DIR>/<name>/model.urdf); default $GRASPBENCH_GRIPPERS",
    )


def check_output_file(
    path: Path, *, option: str, inputs: Mapping[str, Path | None] | None = None
) -> None:
    """Make sure ``path`` can be written before any work: its folder is created when missing;
    a path that is a folder, a folder that cannot be made or written, or the same file as one of
    the command's ``inputs`` (option -> path; writing it would destroy the input) raises naming
    it."""
    if path.is_dir():
        raise ValueError(f"{option} {path}: is a folder; expected a file name")
    for name, given in (inputs or {}).items():
        if given is not None and _same_file(path, given):
            raise ValueError(
                f"{option} {path}: is the {name} input file; writing it would overwrite the "
                "input (choose another output name)"
            )
    parent = path.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError) as exc:
        raise ValueError(f"{option} {path}: {parent} is not a folder") from exc
    except OSError as exc:
        raise OSError(exc.errno, f"{option}: cannot create the folder", str(parent)) from exc
    if not os.access(parent, os.W_OK):
        raise PermissionError(f"{option} {path}: the folder {parent} is not writable")


def _same_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` name one file (links and relative paths resolved)."""
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        return False
    return a.resolve() == b.resolve()
