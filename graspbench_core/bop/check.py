"""Whole-dataset format check: every file of a BOP dataset split read and cross-checked.

The per-format modules check one file each (and stop at its first problem); this goes over the
whole folder, collects one problem per bad file, and checks what lies between files: every image
of ``scene_gt.json`` has a camera, every object id has a ``models_info`` entry and a model file
in millimetres, ``scene_gt_info.json`` (when present) runs parallel to ``scene_gt.json``, and the
given results CSVs parse and follow the ``{method}_{dataset}-{split}.csv`` name schema.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..meshes import load_object_mesh
from .dataset import BopDataset, Instance, find_model_file
from .matching import distance_problems, match_estimates
from .models_info import ModelInfo, read_models_info
from .results import distance_unit_problem, parse_results_name, read_results
from .scene_camera import read_scene_camera
from .scene_gt import read_scene_gt
from .scene_gt_info import read_scene_gt_info

__all__ = ["DatasetCheck", "check_dataset"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class DatasetCheck:
    """What :func:`check_dataset` found. ``problems`` name the file (and key or line)."""

    root: Path
    split: str
    n_objects: int = 0
    n_scenes: int = 0
    n_images: int = 0
    n_instances: int = 0
    n_estimates: int = 0
    problems: tuple[str, ...] = field(default_factory=tuple)

    @property
    def ok(self) -> bool:
        return not self.problems


def _models(root: Path, problems: list[str], *, meshes: bool) -> dict[int, ModelInfo]:
    models = root / "models"
    try:
        infos = read_models_info(models / "models_info.json")
    except (ValueError, FileNotFoundError) as exc:
        problems.append(str(exc))
        return {}
    if meshes:
        for obj_id, info in infos.items():
            path = find_model_file(models, obj_id)
            if path is None:
                problems.append(f"{models}: no model file obj_{obj_id:06d}.ply or .obj")
                continue
            try:
                load_object_mesh(path, expected_diameter_mm=info.diameter_mm)
            except (ValueError, FileNotFoundError) as exc:
                problems.append(str(exc))
    return infos


def _scene(scene_dir: Path, infos: dict[int, ModelInfo], problems: list[str]) -> tuple[int, int]:
    """Check one scene folder; returns ``(images, instances)``."""
    try:
        cams = read_scene_camera(scene_dir / "scene_camera.json")
        gts = read_scene_gt(scene_dir / "scene_gt.json")
    except (ValueError, FileNotFoundError) as exc:
        problems.append(str(exc))
        return 0, 0
    n_inst = 0
    for im_id, entries in gts.items():
        if im_id not in cams:
            problems.append(f"{scene_dir}/scene_camera.json: no entry for image {im_id}")
        for i, e in enumerate(entries):
            unit = distance_unit_problem(float(np.linalg.norm(e.T_c2o[:3, 3])) * 1000.0)
            if unit:
                problems.append(
                    f"{scene_dir}/scene_gt.json image {im_id} instance {i}: cam_t_m2c {unit}"
                )
            if infos and e.obj_id not in infos:
                problems.append(
                    f"{scene_dir}/scene_gt.json image {im_id} instance {i}: object id "
                    f"{e.obj_id} has no models_info entry (has {sorted(infos)})"
                )
        n_inst += len(entries)
    info_path = scene_dir / "scene_gt_info.json"
    if info_path.is_file():
        try:
            gt_info = read_scene_gt_info(info_path)
        except ValueError as exc:
            problems.append(str(exc))
        else:
            for im_id, entries in gts.items():
                n_info = len(gt_info.get(im_id, []))
                if n_info != len(entries):
                    problems.append(
                        f"{info_path} image {im_id}: {n_info} entries, but scene_gt.json has "
                        f"{len(entries)} instances (the lists must be parallel)"
                    )
    return len(gts), n_inst


def check_dataset(
    root: str | Path,
    *,
    split: str = "test",
    meshes: bool = True,
    results: Iterable[str | Path] = (),
) -> DatasetCheck:
    """Read and cross-check every file of ``root``'s ``split`` (and the ``results`` CSVs).

    Never raises for a bad file: each problem is collected (one per file for the per-file
    checks). ``meshes=False`` skips loading the model meshes (the slow part on big datasets).
    """
    root = Path(root)
    problems: list[str] = []
    if not root.is_dir():
        return DatasetCheck(root, split, problems=(f"{root}: dataset folder not found",))
    infos = _models(root, problems, meshes=meshes)
    split_dir = root / split
    scene_dirs = []
    if not split_dir.is_dir():
        problems.append(f"{root}: no split folder {split!r}")
    else:
        scene_dirs = sorted(p for p in split_dir.iterdir() if p.is_dir() and p.name.isdigit())
        if not scene_dirs:
            problems.append(f"{split_dir}: no scene folders (expected 000001/ ...)")
    n_images = n_instances = 0
    for scene_dir in scene_dirs:
        n_im, n_in = _scene(scene_dir, infos, problems)
        n_images, n_instances = n_images + n_im, n_instances + n_in
    n_estimates = 0
    instances: list[Instance] | None = None
    for path in results:
        try:
            _, _, res_split = parse_results_name(path)
            if res_split != split:
                problems.append(f"{Path(path).name}: results of split {res_split!r}, not {split!r}")
            estimates = read_results(path)
            n_estimates += len(estimates)
            if instances is None:  # each row against its GT instance: a row in other units
                instances = BopDataset(root, split=split).instances()
            problems += distance_problems(match_estimates(instances, estimates), source=path)
        except (ValueError, FileNotFoundError) as exc:
            problems.append(str(exc))
    log.info("checked %s/%s: %d problem(s)", root, split, len(problems))
    return DatasetCheck(
        root,
        split,
        n_objects=len(infos),
        n_scenes=len(scene_dirs),
        n_images=n_images,
        n_instances=n_instances,
        n_estimates=n_estimates,
        problems=tuple(problems),
    )
