"""The two stages built on the trial: the grasp library and the evaluation of one instance.

- :func:`build_library` runs every candidate of a :class:`~graspbench_core.grasps.GraspSet` on the
  mesh at its canonical pose (object frame = world, gravity ``-z``) -> per-grasp outcomes,
  ``S_gen`` and the library of successful grasps.
- :func:`evaluate_instance` runs the library at the **true** pose of an object instance
  (``T_w2g_gt = T_w2c @ T_c2o_gt @ T_o2g``) -> ``G_gt``, then exactly ``G_gt`` at the estimated
  pose (``T_w2g_est = T_w2c @ T_c2o_est @ T_o2g``), always on the physical object at its true pose
  ``T_w2c @ T_c2o_gt`` -> ``S_est = |succeed at est| / |G_gt|``, keeping the linkage
  library id -> gt outcome -> est outcome.

Both are built on the plans of :mod:`graspbench_core.protocol` (which trials a stage runs) and
:func:`run_trials` (runs a plan); the batch runner and the inspector use the same plans.

A trial that raises (it should not: bad inputs give ``error`` results) is recorded as ``error``
with the exception text, and the batch goes on.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from .grasps import GraspSet
from .grippers import GripperSpec
from .protocol import (
    TrialSpec,
    est_trials,
    fragile_ids,
    gt_trials,
    library_successes,
    library_trials,
    robustness_trials,
)
from .transforms import check_transform
from .trial import TrialResult, TrialSettings, error_result, run_trial

__all__ = [
    "InstanceResult",
    "LibraryResult",
    "build_library",
    "check_robustness",
    "evaluate_instance",
    "run_trials",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class LibraryResult:
    """Outcome of every candidate at the canonical pose, and the library of successes."""

    outcomes: tuple[str, ...]
    """(N,) outcome per candidate (index = candidate id in the input grasp set)."""
    phases: tuple[str, ...]
    """(N,) phase each trial ended in."""
    results: tuple[TrialResult, ...]
    library_ids: NDArray[np.int64]
    """Candidate ids of the successful grasps (the library), ascending."""
    library: GraspSet
    """The successful grasps (``grasps.select(library_ids)``)."""
    fragile_ids: frozenset[int] = frozenset()
    """Library ids on a knife edge: a perturbed re-run (:func:`check_robustness`) did not
    succeed (empty when the check was not asked for)."""

    @property
    def robust_ids(self) -> NDArray[np.int64]:
        """The library ids that passed the knife-edge check, ascending."""
        return np.array([i for i in self.library_ids if int(i) not in self.fragile_ids], np.int64)

    @property
    def S_gen(self) -> float:
        """Share of candidates that succeed at the canonical pose (NaN for no candidates)."""
        return len(self.library_ids) / len(self.outcomes) if self.outcomes else float("nan")


@dataclass(frozen=True)
class InstanceResult:
    """One object instance: the library run at the true pose, then ``G_gt`` at the estimate."""

    library_ids: NDArray[np.int64]
    """(L,) ids of the library grasps that were run at the true pose (as given)."""
    gt_outcomes: tuple[str, ...]
    """(L,) outcome of each library grasp at ``T_w2g_gt``."""
    gt_results: tuple[TrialResult, ...]
    G_gt: NDArray[np.int64]
    """Ids (from ``library_ids``) that succeeded at the true pose."""
    est_outcomes: tuple[str, ...]
    """(|G_gt|,) outcome of each ``G_gt`` grasp at ``T_w2g_est``, in ``G_gt`` order; all
    ``"missed"`` for an instance the estimator did not detect."""
    est_results: tuple[TrialResult, ...]
    """The est trials (empty for a missed instance: nothing was run)."""
    detected: bool = True
    """False when the estimator gave no estimate (``T_c2o_est=None``)."""

    @property
    def S_est(self) -> float:
        """``|succeed at est| / |G_gt|`` (NaN when ``G_gt`` is empty; 0 for a missed instance)."""
        if len(self.G_gt) == 0:
            return float("nan")
        return sum(o == "success" for o in self.est_outcomes) / len(self.G_gt)

    def linkage(self) -> list[tuple[int, str, str | None]]:
        """``(library id, gt outcome, est outcome or None when not run)`` for every grasp."""
        est = dict(zip(self.G_gt.tolist(), self.est_outcomes, strict=True))
        return [
            (int(i), gt, est.get(int(i)))
            for i, gt in zip(self.library_ids.tolist(), self.gt_outcomes, strict=True)
        ]


def run_trials(
    specs: list[TrialSpec],
    gripper: GripperSpec,
    meshes: dict[str, trimesh.Trimesh],
    settings: TrialSettings,
) -> list[TrialResult]:
    """Run a plan in order, one result per spec; ``meshes`` maps ``spec.physical``
    (``"planning"``, ``"gt"``) to the mesh of that physical object."""
    out = []
    for k, spec in enumerate(specs):
        try:
            r = run_trial(
                gripper, meshes[spec.physical], spec.T_w2o, spec.T_w2g, spec.width_m,
                settings=settings,
            )  # fmt: skip
        except Exception as exc:  # a batch goes on with the others
            log.exception("trial %d (%s, grasp %d) failed", k, spec.stage, spec.grasp_id)
            r = error_result(f"{type(exc).__name__}: {exc}", protocol=settings.protocol)
        out.append(r)
    return out


def check_robustness(
    mesh: trimesh.Trimesh,
    gripper: GripperSpec,
    grasps: GraspSet,
    ids: ArrayLike,
    *,
    settings: TrialSettings | None = None,
) -> frozenset[int]:
    """The knife-edge check of the library stage: the successes ``ids`` run again on ``mesh``
    at the canonical pose, shifted ``settings.robust_shift_m`` along the closing axis and turned
    ``settings.robust_turn_deg`` about the approach axis; returns the ids whose outcome changed
    under either (stored with ``robust = False``)."""
    settings = settings or TrialSettings()
    plan = robustness_trials(
        grasps,
        [int(i) for i in np.asarray(ids).reshape(-1)],
        shift_m=settings.robust_shift_m,
        turn_deg=settings.robust_turn_deg,
    )
    results = run_trials(plan, gripper, {"planning": mesh}, settings)
    return fragile_ids(plan, [r.outcome for r in results])


def build_library(
    mesh: trimesh.Trimesh,
    gripper: GripperSpec,
    grasps: GraspSet,
    *,
    settings: TrialSettings | None = None,
    check_robust: bool = True,
) -> LibraryResult:
    """Run every candidate of ``grasps`` on ``mesh`` at the canonical pose (``T_w2o = I``);
    ``check_robust``: then :func:`check_robustness` on the successes (``fragile_ids``)."""
    settings = settings or TrialSettings()
    if grasps.gripper != gripper.name:
        raise ValueError(
            f"grasps: planned for gripper {grasps.gripper!r}, asked to run with {gripper.name!r}"
        )
    results = run_trials(library_trials(grasps), gripper, {"planning": mesh}, settings)
    ids = np.array(library_successes({i: r.outcome for i, r in enumerate(results)}), dtype=np.int64)
    return LibraryResult(
        outcomes=tuple(r.outcome for r in results),
        phases=tuple(r.phase for r in results),
        results=tuple(results),
        library_ids=ids,
        library=grasps.select(ids),
        fragile_ids=check_robustness(mesh, gripper, grasps, ids, settings=settings)
        if check_robust
        else frozenset(),
    )


def evaluate_instance(
    library: GraspSet,
    T_w2c: ArrayLike,
    T_c2o_gt: ArrayLike,
    T_c2o_est: ArrayLike | None,
    mesh: trimesh.Trimesh,
    gripper: GripperSpec,
    *,
    library_ids: ArrayLike | None = None,
    settings: TrialSettings | None = None,
) -> InstanceResult:
    """Run ``library`` at the true pose, then exactly ``G_gt`` at the estimated pose.

    ``mesh`` is the **physical** object (the GT mesh); it is always placed at its true pose
    ``T_w2c @ T_c2o_gt``. ``library_ids`` names the library grasps (default ``0..L-1``).
    ``T_c2o_est=None``: the estimator missed the instance (PROTOCOL.md: a robot without a pose
    grasps nothing): ``G_gt`` is still found, and every ``G_gt`` grasp is ``"missed"``.
    """
    settings = settings or TrialSettings()
    if library.gripper != gripper.name:
        raise ValueError(
            f"library: planned for gripper {library.gripper!r}, asked to run with {gripper.name!r}"
        )
    T_w2c = check_transform(T_w2c, name="T_w2c")
    T_w2o_gt = T_w2c @ check_transform(T_c2o_gt, name="T_c2o_gt")
    T_w2o_est = None if T_c2o_est is None else T_w2c @ check_transform(T_c2o_est, name="T_c2o_est")
    ids = (
        np.arange(len(library), dtype=np.int64)
        if library_ids is None
        else np.asarray(library_ids, dtype=np.int64).reshape(-1)
    )
    if len(ids) != len(library):
        raise ValueError(f"library_ids: expected {len(library)} ids, got {len(ids)}")
    meshes = {"gt": mesh}
    gt = run_trials(gt_trials(library, range(len(library)), T_w2o_gt), gripper, meshes, settings)
    ok = np.array([r.outcome == "success" for r in gt], dtype=bool)
    # the physical object stays at its TRUE pose: only the gripper follows the estimate
    plan = est_trials(library, np.flatnonzero(ok).tolist(), T_w2o_gt, T_w2o_est)
    est = run_trials(plan, gripper, meshes, settings)
    est_outcomes = (
        ("missed",) * int(ok.sum()) if T_w2o_est is None else tuple(r.outcome for r in est)
    )
    return InstanceResult(
        library_ids=ids,
        gt_outcomes=tuple(r.outcome for r in gt),
        gt_results=tuple(gt),
        G_gt=ids[ok],
        est_outcomes=est_outcomes,
        est_results=tuple(est),
        detected=T_w2o_est is not None,
    )
