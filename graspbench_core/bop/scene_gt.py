"""``scene_gt.json``: ground-truth object poses per image.

File (BOP): ``{"<im_id>": [{"obj_id": k, "cam_R_m2c": [9], "cam_t_m2c": [3 mm]}, ...]}``.
In memory: :class:`GtEntry` with ``T_c2o`` (object pose in the camera, metres). The position of
an entry in the list is its instance index in the image (BOP's ``gt_id``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._json import check_per_image_lists, dump_json, field, load_json, pose_from_bop, pose_to_bop

__all__ = ["GtEntry", "check_scene_gt", "read_scene_gt", "write_scene_gt"]


@dataclass(frozen=True)
class GtEntry:
    """One annotated object instance in one image."""

    obj_id: int
    T_c2o: np.ndarray
    """(4, 4) object pose in the camera frame, metres."""


def _parse_gt_entry(entry: dict, where: str) -> GtEntry:
    obj_id = field(entry, "obj_id", where)
    if not isinstance(obj_id, int) or isinstance(obj_id, bool) or obj_id <= 0:
        raise ValueError(f"{where} obj_id: expected a positive integer, got {obj_id!r}")
    T = pose_from_bop(field(entry, "cam_R_m2c", where), field(entry, "cam_t_m2c", where), where)
    return GtEntry(obj_id=obj_id, T_c2o=T)


def check_scene_gt(data: Any, where: str) -> dict[int, list[GtEntry]]:
    """Check a parsed ``scene_gt.json`` object; errors name ``where``, the image and the index."""
    return check_per_image_lists(data, where, _parse_gt_entry)


def read_scene_gt(path: str | Path) -> dict[int, list[GtEntry]]:
    """Read and check a ``scene_gt.json``. Errors name the file, image id and list index."""
    return check_scene_gt(load_json(path), str(path))


def write_scene_gt(path: str | Path, gt: dict[int, list[GtEntry]]) -> None:
    """Write ``gt`` as a BOP ``scene_gt.json`` (mm)."""
    data = {}
    for im_id in sorted(gt):
        rows = []
        for e in gt[im_id]:
            R, t = pose_to_bop(e.T_c2o)
            rows.append({"cam_R_m2c": R, "cam_t_m2c": t, "obj_id": int(e.obj_id)})
        data[str(int(im_id))] = rows
    check_scene_gt(data, f"{path} (writing)")
    dump_json(path, data)
