"""``make_demo``: write the complete synthetic demo dataset in BOP layout (and reuse it).

Layout under the dataset root::

    models/obj_0000NN.ply, models/models_info.json     21 procedural proxies (mm)
    recon/<method>/obj_0000NN.ply, models_info.json    8 synthetic reconstructions per object
    test/0000SS/scene_camera.json, scene_gt.json, scene_gt_info.json
    results/{estimator}-{mesh}_ycbvdemo-test.csv       2 synthetic estimators x 9 meshes
    graspbench_demo.json                               metadata: what is synthetic, versions
    graspbench_demo.toml                               experiment config for the runner

The default location is a per-user cache folder; a folder holding a demo of the same version and
options is reused as it is. The dataset is built in a temporary sibling folder and renamed into
place at the end, so an interrupted run never leaves a half-written dataset behind.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

from .layout import (
    CONFIG_FILE,
    DATASET_NAME,
    DEMO_VERSION,
    METADATA_FILE,
    METHODS,
    SPLIT,
    DemoDataset,
    default_demo_dir,
    demo_options,
    holds_demo,
)

__all__ = [
    "CONFIG_FILE",
    "DATASET_NAME",
    "DEMO_VERSION",
    "METADATA_FILE",
    "SPLIT",
    "DemoDataset",
    "default_demo_dir",
    "make_demo",
]


def _swap_in(tmp: Path, root: Path) -> None:
    """Replace the demo's own entries of an existing ``root`` by those of ``tmp``.

    Anything else in ``root`` (for example a results store under ``runs/``) is kept. The old
    metadata goes first and the new one comes last, so an interruption leaves a folder that
    is not taken for a complete demo (and is rebuilt on the next call).
    """
    (root / METADATA_FILE).unlink(missing_ok=True)
    for entry in sorted(tmp.iterdir(), key=lambda p: p.name == METADATA_FILE):
        dest = root / entry.name
        if dest.is_dir():
            shutil.rmtree(dest)
        elif dest.exists():
            dest.unlink()
        os.replace(entry, dest)
    tmp.rmdir()


def make_demo(
    out: str | Path | None = None,
    *,
    seed: int = 0,
    force: bool = False,
    obj_ids: tuple[int, ...] | None = None,
    n_scenes: int = 8,
    n_images: int = 5,
    methods: tuple[str, ...] = METHODS,
) -> DemoDataset:
    """Write (or reuse) the demo dataset at ``out`` (default: :func:`default_demo_dir`).

    ``obj_ids`` / ``n_scenes`` / ``n_images`` / ``methods`` make reduced variants (tests).
    Raises ``ValueError`` when ``out`` is a non-empty folder that is not a demo dataset.
    Reuse is decided before anything heavy is imported, so it takes milliseconds.
    """
    t0 = time.perf_counter()
    ids = tuple(range(1, 22)) if obj_ids is None else tuple(sorted(obj_ids))
    if len(ids) < 3:
        raise ValueError(f"obj_ids: the demo scenes need at least 3 objects, got {list(ids)}")
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise ValueError(f"methods: unknown {bad}; expected some of {list(METHODS)}")
    root = Path(out) if out is not None else default_demo_dir(seed)
    options = demo_options(seed, ids, n_scenes, n_images, tuple(methods))
    if not force and holds_demo(root, options):
        return DemoDataset(root, root / CONFIG_FILE, True, time.perf_counter() - t0)
    if root.exists() and any(root.iterdir()) and not (root / METADATA_FILE).is_file():
        raise ValueError(
            f"{root}: folder exists and is not a graspbench demo dataset (no {METADATA_FILE}); "
            "choose another --out"
        )
    from .generate import write_dataset  # heavy: trimesh, PyBullet, SciPy

    root.parent.mkdir(parents=True, exist_ok=True)
    tmp = root.parent / f".{root.name}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        write_dataset(
            tmp,
            seed=seed,
            obj_ids=ids,
            n_scenes=n_scenes,
            n_images=n_images,
            methods=tuple(methods),
            options=options,
        )
        if root.exists():
            _swap_in(tmp, root)
        else:
            try:
                os.replace(tmp, root)
            except OSError:  # another process finished the same dataset first: use it
                if not holds_demo(root, options):
                    raise
                shutil.rmtree(tmp, ignore_errors=True)
                return DemoDataset(root, root / CONFIG_FILE, True, time.perf_counter() - t0)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return DemoDataset(root, root / CONFIG_FILE, False, time.perf_counter() - t0)
