"""``models_info.json``: per-object diameter, bounding box and symmetries.

File (BOP, mm): ``{"<obj_id>": {"diameter": d, "min_x": .., "size_x": .., ...,
"symmetries_discrete": [[16 numbers, row-major 4x4, t in mm], ...],
"symmetries_continuous": [{"axis": [3], "offset": [3 mm]}, ...]}}``.
In memory: :class:`ModelInfo` in metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..transforms import check_rotation
from ._json import dump_json, field, finite_float, int_key, load_json, numbers, require_dict

__all__ = [
    "ContinuousSymmetry",
    "ModelInfo",
    "check_models_info",
    "read_models_info",
    "write_models_info",
]


@dataclass(frozen=True)
class ContinuousSymmetry:
    """Rotational symmetry about an axis through a point of the model frame."""

    axis: np.ndarray
    """(3,) unit axis in the model frame."""
    offset_m: np.ndarray
    """(3,) point on the axis, metres."""


@dataclass(frozen=True)
class ModelInfo:
    """What ``models_info.json`` says about one object (metres)."""

    obj_id: int
    diameter_m: float
    """Largest distance between two model points."""
    min_m: np.ndarray
    """(3,) lower corner of the axis-aligned bounding box in the model frame."""
    size_m: np.ndarray
    """(3,) size of the bounding box."""
    symmetries_discrete: np.ndarray
    """(K, 4, 4) discrete symmetry transforms ``T_o2o'`` (identity not included), metres."""
    symmetries_continuous: tuple[ContinuousSymmetry, ...] = ()

    @property
    def diameter_mm(self) -> float:
        return self.diameter_m * 1000.0

    @property
    def is_symmetric(self) -> bool:
        return len(self.symmetries_discrete) > 0 or len(self.symmetries_continuous) > 0


def _parse_entry(obj_id: int, entry: dict, where: str) -> ModelInfo:
    diameter = finite_float(field(entry, "diameter", where), f"{where} diameter")
    if diameter <= 0:
        raise ValueError(f"{where} diameter: expected a positive number of mm, got {diameter}")
    if all(k in entry for k in ("min_x", "min_y", "min_z", "size_x", "size_y", "size_z")):
        mins = [finite_float(entry[f"min_{a}"], f"{where} min_{a}") for a in "xyz"]
        sizes = [finite_float(entry[f"size_{a}"], f"{where} size_{a}") for a in "xyz"]
    else:
        mins, sizes = [np.nan] * 3, [np.nan] * 3
    disc = []
    raw_disc = entry.get("symmetries_discrete", [])
    if not isinstance(raw_disc, list):
        raise ValueError(f"{where} symmetries_discrete: expected a list of 16-number lists")
    for i, sym in enumerate(raw_disc):
        T = numbers(sym, f"{where} symmetries_discrete[{i}]", 16).reshape(4, 4)
        check_rotation(T[:3, :3], name=f"{where} symmetries_discrete[{i}]")
        T = T.copy()
        T[:3, 3] /= 1000.0
        T[3] = [0.0, 0.0, 0.0, 1.0]
        disc.append(T)
    cont = []
    raw_cont = entry.get("symmetries_continuous", [])
    if not isinstance(raw_cont, list):
        raise ValueError(f"{where} symmetries_continuous: expected a list of {{axis, offset}}")
    for i, sym in enumerate(raw_cont):
        w = f"{where} symmetries_continuous[{i}]"
        sym = require_dict(sym, w)
        axis = numbers(field(sym, "axis", w), f"{w} axis", 3)
        n = float(np.linalg.norm(axis))
        if n == 0:
            raise ValueError(f"{w} axis: must be non-zero")
        offset = numbers(sym.get("offset", [0, 0, 0]), f"{w} offset", 3)
        cont.append(ContinuousSymmetry(axis=axis / n, offset_m=offset / 1000.0))
    return ModelInfo(
        obj_id=obj_id,
        diameter_m=diameter / 1000.0,
        min_m=np.asarray(mins) / 1000.0,
        size_m=np.asarray(sizes) / 1000.0,
        symmetries_discrete=np.asarray(disc, dtype=np.float64).reshape(-1, 4, 4),
        symmetries_continuous=tuple(cont),
    )


def check_models_info(data: Any, where_file: str) -> dict[int, ModelInfo]:
    """Check a parsed ``models_info.json`` object; errors name ``where_file``, object and key."""
    data = require_dict(data, where_file)
    out = {}
    for key, entry in data.items():
        obj_id = int_key(key, where_file)
        if obj_id <= 0:
            raise ValueError(f"{where_file}: object id must be positive, got {key!r}")
        where = f"{where_file} object {key}"
        out[obj_id] = _parse_entry(obj_id, require_dict(entry, where), where)
    return dict(sorted(out.items()))


def read_models_info(path: str | Path) -> dict[int, ModelInfo]:
    """Read and check a ``models_info.json``. Errors name the file, object id and key."""
    return check_models_info(load_json(path), str(path))


def write_models_info(path: str | Path, infos: dict[int, ModelInfo]) -> None:
    """Write ``infos`` as a BOP ``models_info.json`` (mm)."""
    data = {}
    for obj_id in sorted(infos):
        info = infos[obj_id]
        entry: dict[str, object] = {"diameter": float(info.diameter_m * 1000.0)}
        if np.all(np.isfinite(info.min_m)):
            for i, a in enumerate("xyz"):
                entry[f"min_{a}"] = float(info.min_m[i] * 1000.0)
            for i, a in enumerate("xyz"):
                entry[f"size_{a}"] = float(info.size_m[i] * 1000.0)
        if len(info.symmetries_discrete):
            syms = []
            for T in info.symmetries_discrete:
                T_mm = np.array(T, dtype=np.float64)
                T_mm[:3, 3] *= 1000.0
                syms.append([float(x) for x in T_mm.reshape(16)])
            entry["symmetries_discrete"] = syms
        if info.symmetries_continuous:
            entry["symmetries_continuous"] = [
                {
                    "axis": [float(x) for x in s.axis],
                    "offset": [float(x) * 1000.0 for x in s.offset_m],
                }
                for s in info.symmetries_continuous
            ]
        data[str(int(obj_id))] = entry
    check_models_info(data, f"{path} (writing)")
    dump_json(path, data)
