"""The registry: :func:`get_gripper` resolves a gripper name to a calibrated spec.

Every resolved spec records its ``model_source`` and ``urdf_hash``; grasp sets store both
(:class:`graspbench_core.grasps.GraspSet`). The jaw width <-> driver joint mapping is measured
on the loaded model (:func:`graspbench_core.grippers.pybullet_model.measure_width_table`),
cached per process, and stored on the spec.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..tolerances import tol
from .pybullet_model import measure_width_table
from .spec import (
    GripperSpec,
    gripper_facts,
)
from .urdf_models import (
    _REAL_MODELS,
    _REAL_SOURCE,
    _embedded_spec,
    _resolve_dir,
    _spec_from_config,
    _urdf_hash,
    check_urdf_meshes,
)

__all__ = [
    "get_gripper",
]

log = logging.getLogger(__name__)


_WIDTH_TABLES: dict[tuple[object, ...], tuple[tuple[float, ...], tuple[float, ...]]] = {}
"""Measured width tables, per (URDF file and content, base transform, scale), for this process."""


def _calibrated(spec: GripperSpec) -> GripperSpec:
    """``spec`` with its measured width table, the maximum width capped by what the model opens
    to and the minimum width raised to what it closes to (plus ``tol.closed_width_margin_m``)."""

    assert spec.urdf_path is not None and spec.urdf_hash
    key = (spec.urdf_path, spec.urdf_hash, spec.T_g2base_flat, spec.urdf_scale)
    if key not in _WIDTH_TABLES:
        q_arr, w_arr = measure_width_table(spec)
        _WIDTH_TABLES[key] = (
            tuple(float(x) for x in q_arr),
            tuple(float(x) for x in w_arr),
        )
    q, w = _WIDTH_TABLES[key]
    model_max = float(np.max(w))
    max_w = min(spec.published_max_width_m, model_max)
    if model_max + tol.model_width_shortfall_m < spec.published_max_width_m:
        log.info(
            "%s (%s): model opens to %.4f m, published maximum %.4f m: using %.4f m",
            spec.name,
            spec.model_source,
            model_max,
            spec.published_max_width_m,
            max_w,
        )
    closed_w = float(np.min(w))
    min_w = max(tol.min_grasp_width_m, closed_w + tol.closed_width_margin_m)
    if min_w > tol.min_grasp_width_m:
        log.info(
            "%s (%s): model closes only to %.4f m: minimum grasp width %.4f m",
            spec.name,
            spec.model_source,
            closed_w,
            min_w,
        )
    if not min_w < max_w:
        raise ValueError(
            f"{spec.urdf_path}: gripper {spec.name!r} closes only to {closed_w:.4f} m and opens "
            f"to {model_max:.4f} m: no usable opening range"
        )
    return replace(spec, width_q=q, width_m=w, max_width_m=max_w, min_width_m=min_w)


def get_gripper(name: str, *, grippers_dir: str | Path | None = None) -> GripperSpec:
    """The resolved spec of gripper ``name``: URDF path, kinematics, measured width table.

    ``grippers_dir`` (or ``$GRASPBENCH_GRIPPERS``) is a burg-toolkit style folder
    ``<root>/<name>/model.urdf``; without it an embedded default is used (see module docs).

    Raises
    ------
    ValueError
        ``name`` is not one of :data:`GRIPPER_NAMES` (the message lists them).
    FileNotFoundError
        The folder, the model's URDF or a mesh file it references does not exist.
    """
    gripper_facts(name)  # validates the name
    root = _resolve_dir(grippers_dir)
    if root is not None:
        urdf = root / name / "model.urdf"
        if not urdf.is_file():
            raise FileNotFoundError(
                f"{urdf}: gripper {name!r} has no model.urdf in the asset folder {root}"
            )
        spec = _spec_from_config(name, _REAL_MODELS[name], urdf.resolve(), "real", _REAL_SOURCE)
    else:
        spec = _embedded_spec(name)
    assert spec.urdf_path is not None  # both specs are made from a URDF path
    check_urdf_meshes(spec.urdf_path)
    spec = replace(spec, urdf_hash=_urdf_hash(Path(spec.urdf_path)))
    return _calibrated(spec)
