"""Pose errors as defined by the BOP toolkit (Hodaň et al., "BOP: Benchmark for 6D Object Pose
Estimation", ECCV 2018, and the BOP Challenge 2019/2020 papers).

The metric functions take rotations (3, 3), translations in **mm** and model points (N, 3) in
**mm**, like ``bop_toolkit_lib.pose_error``, and return mm (pixels for MSPD, degrees for ``re``).
:func:`compute_pose_errors` is the metres-in / record-out wrapper the rest of graspbench uses.

- ``te``: ‖t_e − t_g‖.
- ``re``: angle of ``R_e R_gᵀ`` in degrees.
- ``add``: mean over points of ‖(R_e x + t_e) − (R_g x + t_g)‖ (Hinterstoisser et al. 2012).
- ``adi`` (ADD-S): mean over GT-posed points of the distance to the closest estimated point (as
  ``bop_toolkit_lib.pose_error.adi``: the KD-tree holds the estimated points, GT points query it).
- ``mssd``: min over symmetries S of max over points of ‖(R_e x + t_e) − (R_g S x + t_g)‖.
- ``mspd``: min over symmetries of max over points of the 2D distance of their projections with K.

MSSD is evaluated on the model's convex-hull vertices: ``x ↦ ‖A x + b‖`` is convex, so its maximum
over the points is attained at a hull vertex and the result equals the all-points value exactly.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike
from scipy.spatial import ConvexHull, QhullError, cKDTree

from .bop.dataset import BopDataset
from .bop.matching import InstanceMatch
from .bop.models_info import ModelInfo
from .symmetries import symmetry_transforms

__all__ = [
    "ERROR_COLUMNS",
    "ModelErrorContext",
    "PoseErrors",
    "add",
    "adi",
    "compute_pose_errors",
    "mspd",
    "mssd",
    "pose_error_table",
    "re",
    "te",
]

log = logging.getLogger(__name__)


def te(t_est_mm: np.ndarray, t_gt_mm: np.ndarray) -> float:
    """Translation error ‖t_e − t_g‖ (mm)."""
    return float(
        np.linalg.norm(np.asarray(t_est_mm, float).ravel() - np.asarray(t_gt_mm, float).ravel())
    )


def re(R_est: np.ndarray, R_gt: np.ndarray) -> float:
    """Rotation error: the angle of ``R_e R_gᵀ`` (degrees, in [0, 180])."""
    c = 0.5 * (np.trace(np.asarray(R_est) @ np.asarray(R_gt).T) - 1.0)
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def _transform(R: ArrayLike, t_mm: ArrayLike, pts_mm: np.ndarray) -> np.ndarray:
    return pts_mm @ np.asarray(R, float).T + np.asarray(t_mm, float).reshape(1, 3)


def add(
    R_est: ArrayLike, t_est_mm: ArrayLike, R_gt: ArrayLike, t_gt_mm: ArrayLike, pts_mm: np.ndarray
) -> float:
    """Average Distance of model points (mm)."""
    d = _transform(R_est, t_est_mm, pts_mm) - _transform(R_gt, t_gt_mm, pts_mm)
    return float(np.linalg.norm(d, axis=1).mean())


def adi(
    R_est: ArrayLike,
    t_est_mm: ArrayLike,
    R_gt: ArrayLike,
    t_gt_mm: ArrayLike,
    pts_mm: np.ndarray,
    *,
    tree_model: cKDTree | None = None,
) -> float:
    """ADD-S (mm): mean over the GT-posed points of the distance to the closest estimated point.

    The direction is BOP's (GT points query the estimated ones). ``tree_model`` may be a prebuilt
    ``cKDTree`` of the model points in the model frame: the GT points are mapped into the
    estimated model frame and query it, which gives the same distances (a rigid map preserves
    them) without building a tree per estimate.
    """
    pts_mm = np.asarray(pts_mm, float)
    if tree_model is None:
        tree_model = cKDTree(pts_mm)
    # GT-posed points in the estimated object's frame: x' = R_eᵀ (R_g x + t_g − t_e).
    R_rel = np.asarray(R_est, float).T @ np.asarray(R_gt, float)
    t_rel = np.asarray(R_est, float).T @ (np.ravel(t_gt_mm) - np.ravel(t_est_mm))
    d, _ = tree_model.query(pts_mm @ R_rel.T + t_rel, k=1)
    return float(np.mean(d))


def _hull_indices(pts_mm: np.ndarray) -> np.ndarray:
    if len(pts_mm) <= 4:
        return np.arange(len(pts_mm))
    try:
        return np.sort(ConvexHull(pts_mm).vertices)
    except QhullError:
        return np.arange(len(pts_mm))


def _posed_by_symmetries(
    R_gt: ArrayLike, t_gt_mm: ArrayLike, syms_mm: np.ndarray, pts_mm: np.ndarray
) -> np.ndarray:
    """(S, N, 3): points under each symmetry, then the GT pose: ``R_g (R_s x + t_s) + t_g``."""
    R_g = np.asarray(R_gt, float)
    R_gs = np.matmul(R_g[None], syms_mm[:, :3, :3])  # (S, 3, 3)
    t_gs = syms_mm[:, :3, 3] @ R_g.T + np.ravel(t_gt_mm)  # (S, 3)
    return np.matmul(pts_mm[None], np.swapaxes(R_gs, 1, 2)) + t_gs[:, None, :]


def _mssd_on(
    R_est: ArrayLike,
    t_est_mm: ArrayLike,
    R_gt: ArrayLike,
    t_gt_mm: ArrayLike,
    pts_mm: np.ndarray,
    syms_mm: ArrayLike,
) -> float:
    syms = np.asarray(syms_mm, float).reshape(-1, 4, 4)
    est = _transform(R_est, t_est_mm, pts_mm)
    gt = _posed_by_symmetries(R_gt, t_gt_mm, syms, pts_mm)
    return float(np.linalg.norm(gt - est[None], axis=2).max(axis=1).min())


def mssd(
    R_est: ArrayLike,
    t_est_mm: ArrayLike,
    R_gt: ArrayLike,
    t_gt_mm: ArrayLike,
    pts_mm: np.ndarray,
    syms_mm: ArrayLike,
) -> float:
    """Maximum Symmetry-aware Surface Distance (mm).

    ``syms_mm``: (S, 4, 4) symmetry transforms with translations in mm (identity included).
    Evaluated exactly on the convex-hull vertices of ``pts_mm`` (see the module docstring).
    """
    pts_mm = np.asarray(pts_mm, float)
    return _mssd_on(R_est, t_est_mm, R_gt, t_gt_mm, pts_mm[_hull_indices(pts_mm)], syms_mm)


def _project(K: ArrayLike, pts_c: np.ndarray) -> np.ndarray:
    uvw = pts_c @ np.asarray(K, float).T
    return uvw[..., :2] / uvw[..., 2:3]


def mspd(
    R_est: ArrayLike,
    t_est_mm: ArrayLike,
    R_gt: ArrayLike,
    t_gt_mm: ArrayLike,
    K: ArrayLike,
    pts_mm: np.ndarray,
    syms_mm: ArrayLike,
    *,
    subset: np.ndarray | None = None,
) -> float:
    """Maximum Symmetry-aware Projection Distance (pixels) with intrinsics ``K`` (3, 3).

    Exact branch and bound over the symmetries: the maximum over a point subset (``subset``
    indices, default the convex-hull vertices) is a lower bound of each symmetry's value; the
    symmetries are evaluated on all points in increasing order of that bound until the bound
    reaches the best exact value found.
    """
    pts_mm = np.asarray(pts_mm, float)
    syms = np.asarray(syms_mm, float).reshape(-1, 4, 4)
    proj_est = _project(K, _transform(R_est, t_est_mm, pts_mm))  # (N, 2)
    idx = _hull_indices(pts_mm) if subset is None else subset
    gt_sub = _project(K, _posed_by_symmetries(R_gt, t_gt_mm, syms, pts_mm[idx]))
    lower = np.linalg.norm(gt_sub - proj_est[idx][None], axis=2).max(axis=1)  # (S,)
    best = np.inf
    for s in np.argsort(lower, kind="stable"):
        if lower[s] >= best:
            break
        gt = _project(K, _posed_by_symmetries(R_gt, t_gt_mm, syms[s : s + 1], pts_mm)[0])
        best = min(best, float(np.linalg.norm(gt - proj_est, axis=1).max()))
    return best


@dataclass(frozen=True)
class PoseErrors:
    """BOP pose errors of one estimate (mm, degrees, pixels)."""

    te_mm: float
    re_deg: float
    add_mm: float
    adi_mm: float
    mssd_mm: float
    mspd_px: float

    def as_dict(self) -> dict[str, float]:
        return {
            "te": self.te_mm,
            "re": self.re_deg,
            "add": self.add_mm,
            "adi": self.adi_mm,
            "mssd": self.mssd_mm,
            "mspd": self.mspd_px,
        }


class ModelErrorContext:
    """Per-object precomputation (points in mm, KD-tree, symmetries) reused across instances."""

    def __init__(
        self, pts_m: np.ndarray, info: ModelInfo, *, step_deg: float | None = None
    ) -> None:
        self.pts_mm = np.asarray(pts_m, dtype=np.float64) * 1000.0
        self.tree = cKDTree(self.pts_mm)
        syms = symmetry_transforms(info, step_deg=step_deg).copy()
        syms[:, :3, 3] *= 1000.0
        self.syms_mm = syms
        self.hull_idx = _hull_indices(self.pts_mm)


def compute_pose_errors(
    T_c2o_est: np.ndarray,
    T_c2o_gt: np.ndarray,
    K: np.ndarray,
    context: ModelErrorContext,
) -> PoseErrors:
    """All six BOP errors of an estimate against the GT (poses in metres, camera frame)."""
    Re, te_mm = T_c2o_est[:3, :3], T_c2o_est[:3, 3] * 1000.0
    Rg, tg_mm = T_c2o_gt[:3, :3], T_c2o_gt[:3, 3] * 1000.0
    pts = context.pts_mm
    return PoseErrors(
        te_mm=te(te_mm, tg_mm),
        re_deg=re(Re, Rg),
        add_mm=add(Re, te_mm, Rg, tg_mm, pts),
        adi_mm=adi(Re, te_mm, Rg, tg_mm, pts, tree_model=context.tree),
        mssd_mm=_mssd_on(Re, te_mm, Rg, tg_mm, pts[context.hull_idx], context.syms_mm),
        mspd_px=mspd(Re, te_mm, Rg, tg_mm, K, pts, context.syms_mm, subset=context.hull_idx),
    )


ERROR_COLUMNS = ("te", "re", "add", "adi", "mssd", "mspd")
"""Error columns of :func:`pose_error_table` (mm; ``re`` in degrees, ``mspd`` in pixels)."""


def pose_error_table(dataset: BopDataset, matches: Iterable[InstanceMatch]) -> pd.DataFrame:
    """One row per GT instance: keys, ``matched``, the six errors and each divided by the diameter.

    Columns: ``scene_id, im_id, obj_id, inst, matched, score, te, re, add, adi, mssd, mspd,
    diameter_mm, te_rel, re_rel, add_rel, adi_rel, mssd_rel, mspd_rel``. Missed instances have NaN
    errors (``matched`` False): they are kept, not dropped. ``*_rel`` is the error divided by the
    object's diameter in mm (as BOP's thresholds are; ``re_rel`` and ``mspd_rel`` are given for
    completeness, with the same divisor).
    """
    contexts: dict[int, ModelErrorContext] = {}
    rows = []
    for m in matches:
        inst = m.instance
        info = dataset.info(inst.obj_id)
        row: dict[str, object] = {
            "scene_id": inst.scene_id,
            "im_id": inst.im_id,
            "obj_id": inst.obj_id,
            "inst": inst.inst,
            "matched": m.matched,
            "score": m.estimate.score if m.estimate else np.nan,
        }
        if m.estimate is not None:
            if inst.obj_id not in contexts:
                contexts[inst.obj_id] = ModelErrorContext(dataset.model_points(inst.obj_id), info)
            errs = compute_pose_errors(
                m.estimate.T_c2o, inst.T_c2o_gt, inst.K, contexts[inst.obj_id]
            )
            row.update(errs.as_dict())
        else:
            row.update(dict.fromkeys(ERROR_COLUMNS, np.nan))
        row["diameter_mm"] = info.diameter_mm
        for c in ERROR_COLUMNS:
            row[f"{c}_rel"] = float(row[c]) / info.diameter_mm  # type: ignore[arg-type]
        rows.append(row)
    log.info("pose errors for %d instances (%d objects)", len(rows), len(contexts))
    return pd.DataFrame(rows)
