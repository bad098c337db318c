"""Shared JSON plumbing for the BOP readers/writers: parse errors with the file and line, typed
field access that names the key path, and deterministic output."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from ..atomic import atomic_write_text
from ..tolerances import tol
from ..transforms import check_rotation, make_transform

T = TypeVar("T")


def load_json(path: str | Path) -> Any:
    """Parse ``path`` as JSON; errors name the file and the line/column."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: file not found")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text ({exc})") from exc
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(
            f"{path}: malformed JSON at line {exc.lineno} column {exc.colno}: {exc.msg}"
        ) from exc


def dump_json(path: str | Path, data: Any) -> None:
    """Write ``data`` as indented JSON (keys in the given order), atomically.

    NaN and inf are refused (they are not JSON); the writers check their data before this.
    """
    try:
        text = json.dumps(data, indent=2, allow_nan=False)
    except ValueError as exc:
        raise ValueError(f"{path}: refusing to write a non-finite number ({exc})") from exc
    atomic_write_text(path, text + "\n")


def require_dict(obj: Any, where: str) -> dict[str, Any]:
    if not isinstance(obj, dict):
        raise ValueError(f"{where}: expected a JSON object, got {type(obj).__name__}")
    return obj


def int_key(key: str, where: str) -> int:
    try:
        return int(key)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: key {key!r} is not an integer id") from None


def numbers(obj: Any, where: str, count: int) -> np.ndarray:
    """Exactly ``count`` finite numbers as float64, or a ``ValueError`` naming ``where``."""
    if not isinstance(obj, Sequence) or isinstance(obj, str):
        raise ValueError(f"{where}: expected a list of {count} numbers, got {obj!r}")
    if len(obj) != count:
        raise ValueError(f"{where}: expected {count} numbers, got {len(obj)}")
    try:
        arr = np.asarray([float(x) for x in obj], dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: expected {count} numbers, got {obj!r}") from None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{where}: contains NaN or inf: {obj!r}")
    return arr


def field(obj: dict[str, Any], key: str, where: str) -> Any:
    if key not in obj:
        raise ValueError(f"{where}: missing key {key!r} (has {sorted(obj)})")
    return obj[key]


def pose_from_bop(R_obj: Any, t_obj: Any, where: str) -> np.ndarray:
    """BOP row-major ``R`` (9 numbers) and ``t`` (3 numbers, mm) → (4, 4) float64 in metres."""
    R = numbers(R_obj, f"{where} R", 9).reshape(3, 3)
    t_mm = numbers(t_obj, f"{where} t", 3)
    R = check_rotation(R, name=f"{where} R", atol=tol.rotation_orthonormal)
    return make_transform(R, t_mm / 1000.0)


def pose_to_bop(T: np.ndarray) -> tuple[list[float], list[float]]:
    """(4, 4) metres → BOP ``R`` (9 floats, row-major) and ``t`` (3 floats, mm)."""
    T = np.asarray(T, dtype=np.float64)
    return [float(x) for x in T[:3, :3].reshape(9)], [float(x) * 1000.0 for x in T[:3, 3]]


def finite_float(x: Any, where: str) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: expected a number, got {x!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{where}: expected a finite number, got {x!r}")
    return v


def check_per_image_lists(
    data: Any, where: str, parse: Callable[[dict[str, Any], str], T]
) -> dict[int, list[T]]:
    """Check a parsed ``{"<im_id>": [entry, ...]}`` object (``scene_gt``, ``scene_gt_info``).

    ``parse(entry, where)`` checks one entry and turns it into a value; ``where`` (the file)
    is extended with the image and list index for its error messages. Returns the lists sorted
    by image id.
    """
    data = require_dict(data, where)
    out: dict[int, list[T]] = {}
    for key, entries in data.items():
        im_id = int_key(key, where)
        if not isinstance(entries, list):
            raise ValueError(f"{where} image {key}: expected a list of instances")
        items = []
        for i, entry in enumerate(entries):
            w = f"{where} image {key} instance {i}"
            items.append(parse(require_dict(entry, w), w))
        out[im_id] = items
    return dict(sorted(out.items()))
