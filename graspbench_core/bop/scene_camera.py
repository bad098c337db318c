"""``scene_camera.json``: per-image camera intrinsics and (optionally) the camera's world pose.

File (BOP): ``{"<im_id>": {"cam_K": [9], "depth_scale": s, "cam_R_w2c": [9], "cam_t_w2c": [3 mm]}}``
where ``cam_R_w2c``/``cam_t_w2c`` map world points into the camera (``p_c = R p_w + t``).
In memory: :class:`CameraEntry` with ``T_w2c`` = the camera pose in the world (paper naming), the
inverse of the file's transform, in metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..transforms import invert
from ._json import (
    dump_json,
    field,
    finite_float,
    int_key,
    load_json,
    numbers,
    pose_from_bop,
    pose_to_bop,
    require_dict,
)

__all__ = ["CameraEntry", "check_scene_camera", "read_scene_camera", "write_scene_camera"]


@dataclass(frozen=True)
class CameraEntry:
    """Camera of one image."""

    K: np.ndarray
    """(3, 3) intrinsics in pixels."""
    depth_scale: float
    """Depth image value × depth_scale = depth in mm (BOP)."""
    T_w2c: np.ndarray | None = None
    """(4, 4) camera pose in the world, metres; ``None`` when the file has no world pose."""


def check_scene_camera(data: Any, where_file: str) -> dict[int, CameraEntry]:
    """Check a parsed ``scene_camera.json`` object; errors name ``where_file`` and the image."""
    data = require_dict(data, where_file)
    out: dict[int, CameraEntry] = {}
    for key, entry in data.items():
        where = f"{where_file} image {key}"
        im_id = int_key(key, where_file)
        entry = require_dict(entry, where)
        K = numbers(field(entry, "cam_K", where), f"{where} cam_K", 9).reshape(3, 3)
        if K[2, 2] != 1.0 or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ValueError(f"{where} cam_K: expected [fx 0 cx 0 fy cy 0 0 1], got {K.tolist()}")
        depth_scale = finite_float(entry.get("depth_scale", 1.0), f"{where} depth_scale")
        T_w2c = None
        has_R, has_t = "cam_R_w2c" in entry, "cam_t_w2c" in entry
        if has_R != has_t:
            raise ValueError(f"{where}: cam_R_w2c and cam_t_w2c must be given together")
        if has_R:
            T_c2w = pose_from_bop(entry["cam_R_w2c"], entry["cam_t_w2c"], f"{where} cam_*_w2c")
            T_w2c = invert(T_c2w)
        out[im_id] = CameraEntry(K=K, depth_scale=depth_scale, T_w2c=T_w2c)
    return dict(sorted(out.items()))


def read_scene_camera(path: str | Path) -> dict[int, CameraEntry]:
    """Read and check a ``scene_camera.json``. Errors name the file and image id."""
    return check_scene_camera(load_json(path), str(path))


def write_scene_camera(path: str | Path, cameras: dict[int, CameraEntry]) -> None:
    """Write ``cameras`` as a BOP ``scene_camera.json`` (mm, world→camera transform)."""
    data = {}
    for im_id in sorted(cameras):
        cam = cameras[im_id]
        entry: dict[str, object] = {
            "cam_K": [float(x) for x in np.asarray(cam.K, dtype=np.float64).reshape(9)],
            "depth_scale": float(cam.depth_scale),
        }
        if cam.T_w2c is not None:
            R, t = pose_to_bop(invert(cam.T_w2c))
            entry["cam_R_w2c"], entry["cam_t_w2c"] = R, t
        data[str(int(im_id))] = entry
    check_scene_camera(data, f"{path} (writing)")
    dump_json(path, data)
