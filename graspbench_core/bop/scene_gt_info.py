"""``scene_gt_info.json``: per-instance visibility and boxes (parallel to ``scene_gt.json``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ._json import check_per_image_lists, dump_json, field, finite_float, load_json, numbers

__all__ = ["GtInfoEntry", "check_scene_gt_info", "read_scene_gt_info", "write_scene_gt_info"]

_INT_FIELDS = ("px_count_all", "px_count_valid", "px_count_visib")


@dataclass(frozen=True)
class GtInfoEntry:
    """Visibility statistics of one GT instance (pixels)."""

    bbox_obj: tuple[int, int, int, int]
    """``(x, y, width, height)`` of the full projected object."""
    bbox_visib: tuple[int, int, int, int]
    """``(x, y, width, height)`` of the visible part."""
    px_count_all: int
    px_count_valid: int
    px_count_visib: int
    visib_fract: float
    """Visible fraction of the object's silhouette, in [0, 1]."""


def _parse_info_entry(entry: dict, where: str) -> GtInfoEntry:
    boxes = [
        tuple(int(v) for v in numbers(field(entry, k, where), f"{where} {k}", 4))
        for k in ("bbox_obj", "bbox_visib")
    ]
    counts = [int(finite_float(field(entry, k, where), f"{where} {k}")) for k in _INT_FIELDS]
    frac = finite_float(field(entry, "visib_fract", where), f"{where} visib_fract")
    if not 0.0 <= frac <= 1.0:
        raise ValueError(f"{where} visib_fract: expected a value in [0, 1], got {frac}")
    return GtInfoEntry(boxes[0], boxes[1], *counts, visib_fract=frac)  # type: ignore[arg-type]


def check_scene_gt_info(data: Any, where: str) -> dict[int, list[GtInfoEntry]]:
    """Check a parsed ``scene_gt_info.json`` object; errors name ``where``, image and index."""
    return check_per_image_lists(data, where, _parse_info_entry)


def read_scene_gt_info(path: str | Path) -> dict[int, list[GtInfoEntry]]:
    """Read and check a ``scene_gt_info.json``. Errors name the file, image id and list index."""
    return check_scene_gt_info(load_json(path), str(path))


def write_scene_gt_info(path: str | Path, info: dict[int, list[GtInfoEntry]]) -> None:
    """Write ``info`` as a BOP ``scene_gt_info.json``."""
    data = {}
    for im_id in sorted(info):
        data[str(int(im_id))] = [
            {
                "bbox_obj": [int(v) for v in e.bbox_obj],
                "bbox_visib": [int(v) for v in e.bbox_visib],
                "px_count_all": int(e.px_count_all),
                "px_count_valid": int(e.px_count_valid),
                "px_count_visib": int(e.px_count_visib),
                "visib_fract": float(e.visib_fract),
            }
            for e in info[im_id]
        ]
    check_scene_gt_info(data, f"{path} (writing)")
    dump_json(path, data)
