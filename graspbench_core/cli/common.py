"""Arguments that several subcommands share."""

from __future__ import annotations

import argparse
import os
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


def check_output_file(path: Path, *, option: str) -> None:
    """Make sure ``path`` can be written before any work: its folder is created when missing;
    a path that is a folder, or a folder that cannot be made or written, raises naming it."""
    if path.is_dir():
        raise ValueError(f"{option} {path}: is a folder; expected a file name")
    parent = path.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError) as exc:
        raise ValueError(f"{option} {path}: {parent} is not a folder") from exc
    except OSError as exc:
        raise OSError(exc.errno, f"{option}: cannot create the folder", str(parent)) from exc
    if not os.access(parent, os.W_OK):
        raise PermissionError(f"{option} {path}: the folder {parent} is not writable")
