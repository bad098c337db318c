"""The protocol as data: which trials a stage runs, and the results row each trial becomes.

PROTOCOL.md's three stages, as plans; :mod:`graspbench_core.stages` runs them in sequence for
the batch runner (:mod:`graspbench_core.runner`) and the inspector (``app/``) alike, so the two
cannot drift apart:

1. :func:`library_trials`: every candidate ``T_o2g`` at the canonical pose (``T_w2o = I``), on
   the planning mesh (``stage="library"``), or for a reconstruction also on the GT object
   (``stage="library_on_gt"``).
2. :func:`gt_trials`: **the library** (the candidates that succeeded in stage 1, on the
   planning mesh) at the instance's true pose, ``T_w2g_gt = T_w2o_gt @ T_o2g``, on the GT object.
3. :func:`est_trials`: **exactly** ``G_gt`` (the stage-2 successes) at the estimate,
   ``T_w2g_est = T_w2o_est @ T_o2g``, on the GT object at its **true** pose; none for a missed
   instance (:func:`missed_row` stands for each ``G_gt`` grasp).

:class:`RowContext` carries the columns every row of one task shares; :func:`trial_row` and
:func:`missed_row` build the rows (:mod:`graspbench_core.results_schema`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .grasps import GraspSet
from .results_schema import POSE_ERROR_COLUMNS
from .store import eval_task_id

__all__ = [
    "EvalStep",
    "RowContext",
    "TrialSpec",
    "candidate_seed",
    "est_trials",
    "fragile_ids",
    "gt_trials",
    "instance_task_id",
    "library_successes",
    "library_trials",
    "missed_row",
    "perturbed_poses",
    "robustness_trials",
    "settings_hash",
    "trial_row",
]

PhysicalObject = Literal["planning", "gt"]

EvalStep = Literal["all", "gt", "est"]
"""Which trials of an evaluation run: ``all`` (the gt trials of its library ids, then the est
trials of those that succeeded), ``gt`` only, or ``est`` only (its ids are then ``G_gt`` grasps,
found by a shared gt run)."""


@dataclass(frozen=True)
class TrialSpec:
    """One trial of a plan: which grasp, where the physical object is, where the TCP goes."""

    stage: Literal["library", "library_on_gt", "gt", "est"]
    grasp_id: int
    """Index of the grasp in its candidate set (links the stages' rows)."""
    physical: PhysicalObject
    """The physical object: the ``planning`` mesh (library stage) or the ``gt`` mesh."""
    T_w2o: NDArray[np.float64] = field(repr=False)
    """(4, 4) true pose of the physical object in the world."""
    T_w2g: NDArray[np.float64] = field(repr=False)
    """(4, 4) target TCP pose in the world."""
    width_m: float
    """Grasp width (the jaws open to it plus the settings' margin)."""


def library_trials(
    grasps: GraspSet, ids: Sequence[int] | None = None, *, on_gt: bool = False
) -> list[TrialSpec]:
    """Stage 1: candidates ``ids`` (default all) at the canonical pose (object frame = world).

    ``on_gt``: the same candidates executed on the GT object (``stage="library_on_gt"``), the
    second reading of a reconstruction's library.
    """
    idx = range(len(grasps)) if ids is None else [int(i) for i in ids]
    eye = np.eye(4)
    stage: Literal["library", "library_on_gt"] = "library_on_gt" if on_gt else "library"
    physical: PhysicalObject = "gt" if on_gt else "planning"
    return [
        TrialSpec(stage, i, physical, eye, grasps.T_o2g[i], float(grasps.width_m[i])) for i in idx
    ]


def perturbed_poses(
    T_o2g: NDArray[np.float64], *, shift_m: float, turn_deg: float
) -> list[NDArray[np.float64]]:
    """The knife-edge check's perturbations of one grasp ``T_o2g`` (4, 4): shifted ``shift_m``
    along its closing axis ``x_g``, and turned ``turn_deg`` about its approach axis ``z_g``
    (about the TCP); a size of 0 leaves that perturbation out."""
    T = np.asarray(T_o2g, dtype=np.float64)
    out = []
    if shift_m > 0:
        shifted = T.copy()
        shifted[:3, 3] += shift_m * T[:3, 0]
        out.append(shifted)
    if turn_deg > 0:
        a = math.radians(turn_deg)
        R_z = np.array(
            [[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0, 0, 1]]
        )
        turned = T.copy()
        turned[:3, :3] = T[:3, :3] @ R_z
        out.append(turned)
    return out


def robustness_trials(
    grasps: GraspSet,
    ids: Sequence[int],
    *,
    shift_m: float,
    turn_deg: float,
    perturbation: int | None = None,
) -> list[TrialSpec]:
    """The library stage's knife-edge check: library successes ``ids`` run again at the
    canonical pose, each perturbed by :func:`perturbed_poses` (``stage="library"``; the trials
    are not stored as rows); ``perturbation``: only that one of them (an index into
    :func:`perturbed_poses`' list). A grasp whose outcome is not ``success`` under one of them
    is stored with ``robust = False`` (:func:`fragile_ids`)."""
    eye = np.eye(4)
    out = []
    for i in ids:
        poses = perturbed_poses(grasps.T_o2g[i], shift_m=shift_m, turn_deg=turn_deg)
        if perturbation is not None:
            poses = poses[perturbation : perturbation + 1]
        out += [
            TrialSpec("library", int(i), "planning", eye, T, float(grasps.width_m[i]))
            for T in poses
        ]
    return out


def n_perturbations(*, shift_m: float, turn_deg: float) -> int:
    """How many perturbations the knife-edge check runs per grasp (0, 1 or 2)."""
    return int(shift_m > 0) + int(turn_deg > 0)


def fragile_ids(plan: Sequence[TrialSpec], outcomes: Sequence[str]) -> frozenset[int]:
    """The grasp ids of :func:`robustness_trials` ``plan`` whose perturbed outcome is not a
    success: the knife-edge library grasps (``robust = False``)."""
    return frozenset(int(t.grasp_id) for t, o in zip(plan, outcomes, strict=True) if o != "success")


def library_successes(outcomes: Mapping[int, str]) -> list[int]:
    """The grasp ids whose outcome is ``success``, ascending (the library, or ``G_gt``)."""
    return sorted(int(i) for i, o in outcomes.items() if o == "success")


def gt_trials(
    grasps: GraspSet, library_ids: Sequence[int], T_w2o_gt: NDArray[np.float64]
) -> list[TrialSpec]:
    """Stage 2: the library grasps ``library_ids`` at the true pose, on the GT object."""
    T = np.asarray(T_w2o_gt, dtype=np.float64)
    return [
        TrialSpec("gt", int(i), "gt", T, T @ grasps.T_o2g[i], float(grasps.width_m[i]))
        for i in library_ids
    ]


def est_trials(
    grasps: GraspSet,
    G_gt: Sequence[int],
    T_w2o_gt: NDArray[np.float64],
    T_w2o_est: NDArray[np.float64] | None,
) -> list[TrialSpec]:
    """Stage 3: exactly ``G_gt`` at the estimate, the physical object at its **true** pose.

    ``T_w2o_est=None`` (a missed instance): no trial (each ``G_gt`` grasp gets a
    :func:`missed_row`).
    """
    if T_w2o_est is None:
        return []
    T_gt = np.asarray(T_w2o_gt, dtype=np.float64)
    T_est = np.asarray(T_w2o_est, dtype=np.float64)
    return [
        TrialSpec("est", int(i), "gt", T_gt, T_est @ grasps.T_o2g[i], float(grasps.width_m[i]))
        for i in G_gt
    ]


def instance_task_id(condition: str, estimator: str, gripper: str, instance: Any) -> str:
    """The evaluation task id of one (condition, estimator, gripper, GT instance): the runner's
    and the inspector's rows of that instance carry it (``instance``: a
    :class:`~graspbench_core.bop.dataset.Instance`)."""
    return eval_task_id(
        condition=condition,
        estimator=estimator,
        gripper=gripper,
        scene_id=instance.scene_id,
        im_id=instance.im_id,
        obj_id=instance.obj_id,
        inst=instance.inst,
    )


def candidate_seed(seed: int, mesh_source: str, gripper: str, obj_id: int) -> int:
    """The sampling seed of one (mesh source, gripper, object) candidate set, from the
    experiment's seed (stable across processes and machines): the runner and the inspector draw
    the same candidates, so ``grasp_id`` means the same in both."""
    key = f"{mesh_source}/{gripper}/{obj_id}".encode()
    return int(np.random.SeedSequence([int(seed), zlib.crc32(key)]).generate_state(1)[0])


def settings_hash(settings: Any) -> str:
    """Hash of every trial setting (the full set, defaults included), stored on each row."""
    blob = json.dumps(dataclasses.asdict(settings), sort_keys=True, default=str)
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()[:16]


@dataclass(frozen=True)
class RowContext:
    """The columns that every row of one task shares (see :mod:`..results_schema`)."""

    task_id: str
    obj_id: int
    gripper: str
    gripper_model_source: str
    mesh_source: str
    """The mesh the grasps were planned on."""
    diameter_mm: float
    symmetric: bool
    settings_hash: str
    seed: int
    collision_free: bool
    object_mass_kg: float
    condition: str = ""
    estimator: str = ""
    est_mesh: str = ""
    scene_id: int = -1
    im_id: int = -1
    inst: int = -1
    pose_errors: tuple[tuple[str, float], ...] = ()
    """``(column, value)`` per pose error; empty = NaN (library rows, missed instances)."""
    detected: bool = True

    def columns(self) -> dict[str, Any]:
        """The shared columns of a row."""
        errors = dict.fromkeys(POSE_ERROR_COLUMNS, float("nan")) | dict(self.pose_errors)
        base = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        del base["pose_errors"]
        return base | errors


def trial_row(
    ctx: RowContext, spec: TrialSpec, result: Any, *, robust: bool = True
) -> dict[str, Any]:
    """The results row of one trial of ``spec`` (``result``: a
    :class:`~graspbench_core.trial.TrialResult`); ``robust=False``: the library grasp is on a
    knife edge (:func:`fragile_ids`)."""
    return {
        **ctx.columns(),
        "stage": spec.stage,
        "grasp_id": int(spec.grasp_id),
        "outcome": result.outcome,
        "phase": result.phase,
        "n_steps": int(result.n_steps),
        "sim_time_s": float(result.sim_time_s),
        "wall_time_s": float(result.wall_time_s),
        "error_reason": result.reason if result.outcome == "error" else "",
        "reason": result.reason,
        "slip_mm": _mm(result.displacement_m),
        "slip_deg": float(result.rotation_deg),
        "width_m": float(spec.width_m),
        "robust": bool(robust),
    }


def _mm(metres: float) -> float:
    return float(metres) * 1000.0 if math.isfinite(metres) else float("nan")


def missed_row(
    ctx: RowContext, grasp_id: int, width_m: float, *, robust: bool = True
) -> dict[str, Any]:
    """The est row of a ``G_gt`` grasp of an instance the estimator missed (no trial ran)."""
    return {
        **ctx.columns(),
        "stage": "est",
        "grasp_id": int(grasp_id),
        "outcome": "missed",
        "phase": "spawn",
        "n_steps": 0,
        "sim_time_s": 0.0,
        "wall_time_s": 0.0,
        "error_reason": "",
        "reason": "the estimator has no estimate for this instance: nothing to execute",
        "slip_mm": float("nan"),
        "slip_deg": float("nan"),
        "width_m": float(width_m),
        "robust": bool(robust),
    }
