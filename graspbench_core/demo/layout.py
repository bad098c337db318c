"""What a demo dataset folder is: its version, file names, options and the reuse check.

Deliberately light (standard library only): ``graspbench data make-demo`` on an existing dataset
answers from here without importing trimesh, PyBullet or SciPy.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from ..cache import cache_dir

__all__ = [
    "CONFIG_FILE",
    "DATASET_NAME",
    "DEMO_VERSION",
    "METADATA_FILE",
    "METHODS",
    "SPLIT",
    "DemoDataset",
    "default_demo_dir",
    "demo_options",
    "holds_demo",
]

DEMO_VERSION = "11"
"""Bump when the generated content changes: caches of another version are rebuilt."""
DATASET_NAME = "ycbvdemo"
SPLIT = "test"
METADATA_FILE = "graspbench_demo.json"
CONFIG_FILE = "graspbench_demo.toml"

METHODS: tuple[str, ...] = (
    "instant-ngp",
    "nerfacto",
    "neuralangelo",
    "unisurf",
    "monosdf",
    "bakedsdf",
    "volsdf",
    "realitycapture",
)
"""The paper's eight reconstruction methods, in its order."""


@dataclass(frozen=True)
class DemoDataset:
    """Where the demo is and how it was obtained."""

    root: Path
    config_path: Path
    reused: bool
    """True when an existing dataset of the same version and options was reused."""
    elapsed_s: float


def default_demo_dir(seed: int = 0) -> Path:
    """Per-user cache folder of the demo for ``seed`` (``GRASPBENCH_CACHE`` moves it)."""
    return cache_dir(create=False) / f"demo-v{DEMO_VERSION}-seed{seed}"


def demo_options(
    seed: int, obj_ids: tuple[int, ...], n_scenes: int, n_images: int, methods: tuple[str, ...]
) -> dict:
    """The generation options as stored in the metadata (the reuse key, with the version)."""
    return {
        "seed": seed,
        "obj_ids": list(obj_ids),
        "n_scenes": n_scenes,
        "n_images": n_images,
        "methods": list(methods),
    }


def holds_demo(root: Path, options: dict) -> bool:
    """True when ``root`` holds a complete demo of this version generated with ``options``."""
    meta = root / METADATA_FILE
    if not meta.is_file():
        return False
    try:
        data = json.loads(meta.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return False
    return data.get("version") == DEMO_VERSION and data.get("options") == options
