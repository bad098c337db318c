"""BOP results CSV: ``scene_id,im_id,obj_id,score,R,t,time``.

``R`` is 9 space-separated floats (row-major, model→camera), ``t`` 3 floats in mm, ``time`` seconds
per image (``-1`` when unknown). Ids may be zero-padded (``000048``). The header line is optional,
as in ``bop_toolkit_lib.inout.load_bop_results`` (a first line whose ``scene_id`` field is a
number is read as data; any other first line must be the header). File name schema:
``{method}_{dataset}-{split}.csv``. In memory: :class:`Estimate` with ``T_c2o`` in metres.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic import atomic_write_text
from ..tolerances import tol
from ..transforms import check_rotation, make_transform
from ..transforms import orthonormalize as _orthonormalize

__all__ = [
    "RESULTS_HEADER",
    "Estimate",
    "distance_unit_problem",
    "parse_results_name",
    "read_results",
    "read_results_lenient",
    "resolve_duplicates",
    "units_problem",
    "write_results",
]

RESULTS_HEADER = ("scene_id", "im_id", "obj_id", "score", "R", "t", "time")
_NAME_RE = re.compile(r"^(?P<method>.+)_(?P<dataset>[A-Za-z0-9]+)-(?P<split>[A-Za-z0-9_]+)$")


@dataclass(frozen=True)
class Estimate:
    """One pose estimate of a results file."""

    scene_id: int
    im_id: int
    obj_id: int
    score: float
    T_c2o: np.ndarray
    """(4, 4) estimated object pose in the camera, metres."""
    time_s: float
    """Run time per image reported by the method (-1 if unknown)."""
    line: int = 0
    """1-based line number in the source file (0 when not read from a file)."""

    @property
    def key_tuple(self) -> tuple[int, int, int]:
        return (self.scene_id, self.im_id, self.obj_id)


def parse_results_name(path: str | Path) -> tuple[str, str, str]:
    """``(method, dataset, split)`` from a ``{method}_{dataset}-{split}.csv`` file name."""
    p = Path(path)
    m = _NAME_RE.match(p.stem) if p.suffix.lower() == ".csv" else None
    if not m:
        raise ValueError(
            f"{p.name}: results file name must follow {{method}}_{{dataset}}-{{split}}.csv "
            "(for example gdrnppso_ycbv-test.csv)"
        )
    return m["method"], m["dataset"], m["split"]


def _parse_int(text: str, where: str, name: str) -> int:
    try:
        v = int(text.strip())
    except ValueError:
        raise ValueError(f"{where}: {name} must be an integer id, got {text!r}") from None
    if v < 0:
        raise ValueError(f"{where}: {name} must be non-negative, got {v}")
    return v


def _parse_floats(text: str, where: str, name: str, count: int) -> np.ndarray:
    parts = text.split()
    if len(parts) != count:
        raise ValueError(
            f"{where}: {name} must have {count} space-separated numbers, got {len(parts)}"
        )
    try:
        arr = np.asarray([float(x) for x in parts], dtype=np.float64)
    except ValueError:
        raise ValueError(f"{where}: {name} has a non-number: {text!r}") from None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{where}: {name} contains NaN or inf: {text!r}")
    return arr


def _parse_row(row: list[str], where: str, line: int, orthonormalize: bool = False) -> Estimate:
    if len(row) != len(RESULTS_HEADER):
        raise ValueError(
            f"{where}: expected 7 comma-separated fields "
            f"({','.join(RESULTS_HEADER)}), got {len(row)}"
        )
    scene_id = _parse_int(row[0], where, "scene_id")
    im_id = _parse_int(row[1], where, "im_id")
    obj_id = _parse_int(row[2], where, "obj_id")
    try:
        score = float(row[3])
    except ValueError:
        raise ValueError(f"{where}: score must be a number, got {row[3]!r}") from None
    if not math.isfinite(score):
        raise ValueError(f"{where}: score must be finite, got {row[3]!r}")
    R = _parse_floats(row[4], where, "R", 9).reshape(3, 3)
    if orthonormalize:
        R = _orthonormalize(R, name=f"{where}: R")
    check_rotation(R, name=f"{where}: R", atol=tol.rotation_orthonormal)
    t_mm = _parse_floats(row[5], where, "t", 3)
    try:
        time_s = float(row[6]) if row[6].strip() else -1.0
    except ValueError:
        raise ValueError(f"{where}: time must be a number, got {row[6]!r}") from None
    if not math.isfinite(time_s):
        raise ValueError(f"{where}: time must be finite, got {row[6]!r}")
    return Estimate(scene_id, im_id, obj_id, score, make_transform(R, t_mm / 1000.0), time_s, line)


def _iter_rows(path: Path) -> Iterable[tuple[int, list[str]]]:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: results file not found")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text ({exc})") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    first = next(reader, None)
    if first is None:
        raise ValueError(f"{path}: empty file, expected the header {','.join(RESULTS_HEADER)}")
    if [h.strip() for h in first] != list(RESULTS_HEADER):
        if not first[0].strip().isdigit():
            raise ValueError(
                f"{path} line 1: expected the header {','.join(RESULTS_HEADER)} or a data "
                f"line, got {','.join(first)}"
            )
        yield reader.line_num, first
    for row in reader:
        if not row or all(not c.strip() for c in row):
            continue
        yield reader.line_num, row


def read_results(path: str | Path, *, orthonormalize: bool = False) -> list[Estimate]:
    """Read a BOP results CSV, all rows in file order (no duplicate resolution).

    Raises ``ValueError`` at the first bad line, naming the file and line and what was expected.
    A rotation that is not orthonormal within ``tol.rotation_orthonormal`` is refused, unless
    ``orthonormalize`` asks to replace it by the nearest rotation (SVD) first.
    """
    path = Path(path)
    out = [_parse_row(row, f"{path} line {ln}", ln, orthonormalize) for ln, row in _iter_rows(path)]
    problem = units_problem(out)
    if problem:
        raise ValueError(f"{path}: {problem}")
    return out


def units_problem(estimates: Iterable[Estimate]) -> str:
    """Why the estimates' ``t`` cannot be BOP millimetres ('' when it can).

    The median distance from the camera of the estimates with ``t != 0`` (failed estimates
    with ``t = 0`` are normal) must lie within ``tol.camera_distance_min_mm`` ..
    ``tol.camera_distance_max_mm``.
    """
    d_mm = np.array([np.linalg.norm(e.T_c2o[:3, 3]) * 1000.0 for e in estimates])
    d_mm = d_mm[d_mm > 0]
    if not len(d_mm):
        return ""
    return distance_unit_problem(float(np.median(d_mm)), what="median distance of t")


def distance_unit_problem(distance_mm: float, *, what: str = "t") -> str:
    """'' for a plausible camera distance in millimetres, else what is wrong and the fix."""
    if distance_mm < tol.camera_distance_min_mm:
        return (
            f"{what} from the camera is {distance_mm:.3g} mm (< {tol.camera_distance_min_mm:g} "
            "mm): t looks like metres: multiply by 1000 (BOP files are in millimetres)"
        )
    if distance_mm > tol.camera_distance_max_mm:
        return (
            f"{what} from the camera is {distance_mm:.3g} mm (> {tol.camera_distance_max_mm:g} "
            "mm): t looks like micrometres: divide by 1000 (BOP files are in millimetres)"
        )
    return ""


def read_results_lenient(
    path: str | Path, *, orthonormalize: bool = False
) -> tuple[list[Estimate], list[str]]:
    """Like :func:`read_results` but skips bad lines; returns ``(estimates, problems)``
    (a unit problem of the whole file is one of them, its estimates kept)."""
    path = Path(path)
    good, problems = [], []
    for ln, row in _iter_rows(path):
        try:
            good.append(_parse_row(row, f"{path} line {ln}", ln, orthonormalize))
        except ValueError as exc:
            problems.append(str(exc))
    problem = units_problem(good)
    if problem:
        problems.append(f"{path}: {problem}")
    return good, problems


def resolve_duplicates(
    estimates: Iterable[Estimate],
    inst_counts: Mapping[tuple[int, int, int], int] | None = None,
) -> list[Estimate]:
    """Keep, per ``(scene_id, im_id, obj_id)``, the ``n`` highest-scoring estimates, as BOP does.

    ``n`` is ``inst_counts[key]`` (the number of GT instances) when given, else 1. Ties keep the
    earlier line. Output is sorted by key, then by descending score.
    """
    groups: dict[tuple[int, int, int], list[Estimate]] = {}
    for e in estimates:
        groups.setdefault((e.scene_id, e.im_id, e.obj_id), []).append(e)
    out = []
    for key in sorted(groups):
        n = 1 if inst_counts is None else max(1, int(inst_counts.get(key, 1)))
        ranked = sorted(groups[key], key=lambda e: -e.score)  # stable: ties keep file order
        out.extend(ranked[:n])
    return out


def write_results(path: str | Path, estimates: Iterable[Estimate]) -> None:
    """Write a BOP results CSV (mm), atomically. Numbers use ``repr`` precision (lossless).

    Every row is checked as :func:`read_results` would check it (ids, finite numbers, a proper
    rotation) before anything is written; a bad estimate raises ``ValueError`` naming its index.
    """
    path = Path(path)
    buf = io.StringIO()
    buf.write(",".join(RESULTS_HEADER) + "\n")
    for i, e in enumerate(estimates):
        T = np.asarray(e.T_c2o, dtype=np.float64)
        R = " ".join(repr(float(x)) for x in T[:3, :3].reshape(9))
        t = " ".join(repr(float(x) * 1000.0) for x in T[:3, 3])
        fields = [str(e.scene_id), str(e.im_id), str(e.obj_id), repr(float(e.score)), R, t]
        fields.append(repr(float(e.time_s)))
        _parse_row(fields, f"{path} (writing) estimate {i}", i + 2)
        buf.write(",".join(fields) + "\n")
    atomic_write_text(path, buf.getvalue())
