"""A BOP dataset folder: models, scenes of a split, and the GT object instances they contain.

Layout::

    <root>/models/models_info.json
    <root>/models/obj_0000NN.ply        (or .obj; mm)
    <root>/<split>/<scene_id:06d>/scene_camera.json
    <root>/<split>/<scene_id:06d>/scene_gt.json
    <root>/<split>/<scene_id:06d>/scene_gt_info.json   (optional)
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import ConvexHull

from ..meshes import load_object_mesh
from ..world_frame import support_plane_T_w2c
from .models_info import ModelInfo, read_models_info
from .scene_camera import CameraEntry, read_scene_camera
from .scene_gt import GtEntry, read_scene_gt

__all__ = ["MODEL_SUFFIXES", "BopDataset", "Instance", "find_model_file"]

log = logging.getLogger(__name__)


MODEL_SUFFIXES = (".ply", ".obj")
"""Object model file types of a BOP folder, in order of preference."""


def find_model_file(
    folder: Path, obj_id: int, *, suffixes: tuple[str, ...] = MODEL_SUFFIXES
) -> Path | None:
    """``folder/obj_<id:06d><suffix>`` for the first of ``suffixes`` that exists, else None."""
    for suffix in suffixes:
        p = folder / f"obj_{obj_id:06d}{suffix}"
        if p.is_file():
            return p
    return None


@dataclass(frozen=True)
class Instance:
    """One GT object instance in one image."""

    scene_id: int
    im_id: int
    obj_id: int
    inst: int
    """Index of the instance in the image's ``scene_gt.json`` list (BOP's ``gt_id``)."""
    T_c2o_gt: np.ndarray
    """(4, 4) true object pose in the camera, metres."""
    K: np.ndarray
    """(3, 3) camera intrinsics, pixels."""
    T_w2c: np.ndarray
    """(4, 4) camera pose in the world, metres (gravity is world ``-z``)."""
    world_from_file: bool
    """True when ``T_w2c`` comes from ``scene_camera.json``; False when derived from the scene
    (support plane, see :mod:`graspbench_core.world_frame`)."""

    @property
    def key(self) -> tuple[int, int, int]:
        return (self.scene_id, self.im_id, self.obj_id)


class BopDataset:
    """Read-only view of a BOP dataset folder. Everything returned is in metres."""

    def __init__(
        self, root: str | Path, *, split: str = "test", models_dir: str = "models"
    ) -> None:
        self.root = Path(root)
        self.split = split
        self.models_path = self.root / models_dir
        if not self.root.is_dir():
            raise FileNotFoundError(f"{self.root}: dataset folder not found")
        if not (self.models_path / "models_info.json").is_file():
            raise ValueError(
                f"{self.root}: not a BOP dataset folder (expected {models_dir}/models_info.json)"
            )
        if not (self.root / split).is_dir():
            splits = sorted(
                p.name for p in self.root.iterdir() if p.is_dir() and p != self.models_path
            )
            raise ValueError(f"{self.root}: no split folder {split!r} (found: {splits})")

    @functools.cached_property
    def models_info(self) -> dict[int, ModelInfo]:
        return read_models_info(self.models_path / "models_info.json")

    def obj_ids(self) -> list[int]:
        return sorted(self.models_info)

    def info(self, obj_id: int) -> ModelInfo:
        if obj_id not in self.models_info:
            raise ValueError(
                f"{self.models_path / 'models_info.json'}: no entry for object {obj_id} "
                f"(has {self.obj_ids()})"
            )
        return self.models_info[obj_id]

    def model_path(self, obj_id: int) -> Path:
        """Path of object ``obj_id``'s model (``.ply`` preferred, then ``.obj``)."""
        found = find_model_file(self.models_path, obj_id)
        if found is not None:
            return found
        present = sorted(
            int(p.stem[4:])
            for p in self.models_path.glob("obj_*")
            if p.suffix in MODEL_SUFFIXES and p.stem[4:].isdigit()
        )
        raise FileNotFoundError(
            f"{self.models_path}: no model file obj_{obj_id:06d}.ply or .obj; "
            f"model files exist for ids {present}"
        )

    @functools.lru_cache(maxsize=64)  # noqa: B019 - the dataset lives as long as its caches
    def mesh(self, obj_id: int) -> trimesh.Trimesh:
        """Object model in metres, checked against ``models_info``'s diameter (units)."""
        return load_object_mesh(
            self.model_path(obj_id), expected_diameter_mm=self.info(obj_id).diameter_mm
        )

    @functools.lru_cache(maxsize=64)  # noqa: B019
    def model_points(self, obj_id: int) -> np.ndarray:
        """(N, 3) model vertices in metres (the points BOP's errors are computed on)."""
        return np.asarray(self.mesh(obj_id).vertices, dtype=np.float64)

    def scene_ids(self) -> list[int]:
        split_dir = self.root / self.split
        return sorted(int(p.name) for p in split_dir.iterdir() if p.is_dir() and p.name.isdigit())

    def scene_dir(self, scene_id: int) -> Path:
        return self.root / self.split / f"{scene_id:06d}"

    @functools.lru_cache(maxsize=256)  # noqa: B019
    def scene_camera(self, scene_id: int) -> dict[int, CameraEntry]:
        return read_scene_camera(self.scene_dir(scene_id) / "scene_camera.json")

    @functools.lru_cache(maxsize=256)  # noqa: B019
    def scene_gt(self, scene_id: int) -> dict[int, list[GtEntry]]:
        return read_scene_gt(self.scene_dir(scene_id) / "scene_gt.json")

    @functools.lru_cache(maxsize=64)  # noqa: B019
    def _hull_points(self, obj_id: int) -> np.ndarray:
        """Convex-hull vertices of the model (m): all the support plane needs (rigid-invariant)."""
        pts = self.model_points(obj_id)
        return pts[ConvexHull(pts).vertices]

    def _derived_T_w2c(self, entries: list[GtEntry]) -> np.ndarray:
        clouds = [self._hull_points(e.obj_id) @ e.T_c2o[:3, :3].T + e.T_c2o[:3, 3] for e in entries]
        return support_plane_T_w2c(clouds)

    def image_instances(self, scene_id: int, im_id: int) -> list[Instance]:
        """The GT instances of one image."""
        cams = self.scene_camera(scene_id)
        gts = self.scene_gt(scene_id)
        where = self.scene_dir(scene_id)
        if im_id not in cams:
            raise ValueError(f"{where}/scene_camera.json: no entry for image {im_id}")
        if im_id not in gts:
            raise ValueError(f"{where}/scene_gt.json: no entry for image {im_id}")
        cam, entries = cams[im_id], gts[im_id]
        for e in entries:
            self.info(e.obj_id)  # fail early on unknown ids, naming models_info
        from_file = cam.T_w2c is not None
        T_w2c = cam.T_w2c if cam.T_w2c is not None else self._derived_T_w2c(entries)
        return [
            Instance(scene_id, im_id, e.obj_id, i, e.T_c2o, cam.K, T_w2c, from_file)
            for i, e in enumerate(entries)
        ]

    def instances(
        self, scene_ids: list[int] | None = None, *, obj_ids: Iterable[int] | None = None
    ) -> list[Instance]:
        """All GT instances of the split (or of ``scene_ids``), ordered by scene, image, gt_id.

        ``obj_ids`` keeps only the instances of those objects (and derives the world frame only
        of the images that show one).
        """
        wanted = None if obj_ids is None else {int(o) for o in obj_ids}
        out = []
        for sid in scene_ids if scene_ids is not None else self.scene_ids():
            for im_id, entries in self.scene_gt(sid).items():
                if wanted is not None and not any(e.obj_id in wanted for e in entries):
                    continue
                insts = self.image_instances(sid, im_id)
                out.extend(i for i in insts if wanted is None or i.obj_id in wanted)
        return out
