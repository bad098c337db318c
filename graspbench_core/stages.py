"""The stage sequence of PROTOCOL.md, once: the grasp library, then the evaluation of an instance.

Every caller runs the stages through these two functions with its own way of executing a plan
(an ``execute`` callable: a list of :class:`~graspbench_core.protocol.TrialSpec` in, one trial
result per spec out, in order): the batch runner's workers (:func:`run_trials` in the worker
process), the inspector's trial pool (``app/model/live.py``), and the convenience functions
:func:`build_library` / :func:`evaluate_instance` below (serial, in this process).

- :func:`library_stage` runs candidates at the canonical pose (object frame = world, gravity
  ``-z``) on the planning mesh (``stage="library"``), for a reconstruction the same candidates on
  the GT object too (``stage="library_on_gt"``), then the knife-edge check on the library
  successes (perturbed re-runs, not stored as rows: their grasps get ``robust = False``).
- :func:`evaluation_stage` runs the library at the **true** pose of an object instance
  (``T_w2g_gt = T_w2c @ T_c2o_gt @ T_o2g``) -> ``G_gt``, then exactly ``G_gt`` at the estimated
  pose (``T_w2g_est = T_w2c @ T_c2o_est @ T_o2g``), always on the physical object at its true pose
  ``T_w2c @ T_c2o_gt``; a missed instance gets a ``missed`` row per ``G_gt`` grasp.

Each returns the plan it ran with the results and builds the results rows
(:mod:`graspbench_core.protocol`'s :func:`~graspbench_core.protocol.trial_row`), so the runner's
store and the inspector's rows are the same rows.

A trial that raises (it should not: bad inputs give ``error`` results) is recorded as ``error``
with the exception text, and the batch goes on.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from .grasps import GraspSet
from .grippers import GripperSpec
from .protocol import (
    EvalStep,
    RowContext,
    TrialSpec,
    est_trials,
    fragile_ids,
    gt_trials,
    library_successes,
    library_trials,
    missed_row,
    n_perturbations,
    robustness_trials,
    trial_row,
)
from .transforms import check_transform
from .trial import TrialResult, error_result, run_trial
from .trial_settings import TrialSettings

__all__ = [
    "EvalStep",
    "EvaluationStage",
    "Execute",
    "InstanceResult",
    "LibraryResult",
    "LibraryStage",
    "build_library",
    "check_robustness",
    "evaluate_instance",
    "evaluation_stage",
    "library_stage",
    "run_trials",
    "serial_executor",
]

log = logging.getLogger(__name__)

Execute = Callable[[list[TrialSpec]], Sequence[Any]]
"""Runs a plan: one trial result (a :class:`~graspbench_core.trial.TrialResult`, or anything
with its ``outcome``, ``phase``, ``reason``, timing and slip fields) per spec, in order."""


def run_trials(
    specs: list[TrialSpec],
    gripper: GripperSpec,
    meshes: dict[str, trimesh.Trimesh],
    settings: TrialSettings,
) -> list[TrialResult]:
    """Run a plan in order in this process, one result per spec; ``meshes`` maps
    ``spec.physical`` (``"planning"``, ``"gt"``) to the mesh of that physical object."""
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


def serial_executor(
    gripper: GripperSpec, meshes: dict[str, trimesh.Trimesh], settings: TrialSettings
) -> Execute:
    """An :data:`Execute` that runs each plan in this process (:func:`run_trials`)."""
    return lambda plan: run_trials(plan, gripper, meshes, settings)


# ------------------------------------------------------------------------------- the sequence


@dataclass(frozen=True)
class LibraryStage:
    """What :func:`library_stage` ran: the stored trials and the knife-edge check."""

    plan: tuple[TrialSpec, ...]
    """The stored trials: ``library`` (then ``library_on_gt`` for a reconstruction)."""
    results: tuple[Any, ...]
    check_plan: tuple[TrialSpec, ...]
    """The knife-edge check's perturbed re-runs of the library successes (no rows)."""
    check_results: tuple[Any, ...]
    fragile: frozenset[int]
    """Library grasp ids whose perturbed re-run did not succeed (``robust = False``)."""

    def outcomes(self, stage: str = "library") -> dict[int, str]:
        """``grasp_id -> outcome`` of the trials of ``stage`` (``library`` / ``library_on_gt``)."""
        return {
            t.grasp_id: str(r.outcome)
            for t, r in zip(self.plan, self.results, strict=True)
            if t.stage == stage
        }

    @property
    def library_ids(self) -> list[int]:
        """The library: the ``library`` stage's successes, ascending."""
        return library_successes(self.outcomes("library"))

    @property
    def n_trials(self) -> int:
        """Trials simulated (the check's included)."""
        return len(self.results) + len(self.check_results)

    def rows(self, ctx: RowContext) -> list[dict[str, Any]]:
        """The results rows of the stored trials (the check's grasps flagged)."""
        return [
            trial_row(ctx, t, r, robust=not (t.stage == "library" and t.grasp_id in self.fragile))
            for t, r in zip(self.plan, self.results, strict=True)
        ]


def library_stage(
    grasps: GraspSet,
    execute: Execute,
    settings: TrialSettings,
    *,
    ids: Sequence[int] | None = None,
    on_gt: bool = False,
    check_robust: bool = True,
) -> LibraryStage:
    """Stage 1 on candidates ``ids`` (default all) of ``grasps``: each at the canonical pose on
    the planning mesh; ``on_gt`` (a reconstruction's library) also on the GT object; then
    (``check_robust``) the knife-edge check of the library successes, shifted
    ``settings.robust_shift_m`` along the closing axis and turned ``settings.robust_turn_deg``
    about the approach axis. ``execute`` runs each plan (its meshes: ``planning``, ``gt``)."""
    plan = library_trials(grasps, ids)
    if on_gt:
        plan += library_trials(grasps, ids, on_gt=True)
    results = list(execute(plan))
    _check_length(plan, results)
    ok = [t.grasp_id for t, r in zip(plan, results, strict=True) if _library_success(t, r)]
    check: list[TrialSpec] = []
    check_results: list[Any] = []
    if check_robust:
        check, check_results = _knife_edge_check(grasps, ok, execute, settings)
    return LibraryStage(
        plan=tuple(plan),
        results=tuple(results),
        check_plan=tuple(check),
        check_results=tuple(check_results),
        fragile=fragile_ids(check, [str(r.outcome) for r in check_results]),
    )


def _knife_edge_check(
    grasps: GraspSet, ok: Sequence[int], execute: Execute, settings: TrialSettings
) -> tuple[list[TrialSpec], list[Any]]:
    """The knife-edge check of the library successes ``ok``: each perturbation in turn, each
    run only on the grasps every earlier one kept (a grasp that fails one is fragile whatever
    the others say, so they are not run for it: the same fragile set as running them all)."""
    shift, turn = settings.robust_shift_m, settings.robust_turn_deg
    plan: list[TrialSpec] = []
    results: list[Any] = []
    kept = list(ok)
    for k in range(n_perturbations(shift_m=shift, turn_deg=turn)):
        this = robustness_trials(grasps, kept, shift_m=shift, turn_deg=turn, perturbation=k)
        if not this:
            break
        out = list(execute(this))
        _check_length(this, out)
        plan += this
        results += out
        failed = fragile_ids(this, [str(r.outcome) for r in out])
        kept = [i for i in kept if i not in failed]
    return plan, results


@dataclass(frozen=True)
class EvaluationStage:
    """What :func:`evaluation_stage` ran for one instance."""

    plan: tuple[TrialSpec, ...]
    """The gt trials (unless ``step="est"``), then the est trials (unless ``step="gt"``)."""
    results: tuple[Any, ...]
    G_gt: tuple[int, ...]
    """The library grasps that succeeded at the true pose (given, for ``step="est"``)."""
    missed: bool
    """The estimator gave no estimate: the ``G_gt`` grasps get ``missed`` rows (no trials)."""
    step: EvalStep = "all"

    def outcomes(self, stage: str) -> dict[int, str]:
        """``grasp_id -> outcome`` at ``gt`` or ``est`` (``missed`` for a missed instance)."""
        if stage == "est" and self.missed and self.step != "gt":
            return dict.fromkeys(self.G_gt, "missed")
        return {
            t.grasp_id: str(r.outcome)
            for t, r in zip(self.plan, self.results, strict=True)
            if t.stage == stage
        }

    @property
    def n_trials(self) -> int:
        return len(self.results)

    def rows(
        self, ctx: RowContext, grasps: GraspSet, fragile: frozenset[int] | Sequence[int] = ()
    ) -> list[dict[str, Any]]:
        """The results rows: one per trial, then a ``missed`` row per ``G_gt`` grasp of a missed
        instance; ``fragile`` the library's knife-edge grasps (``robust = False``)."""
        bad = frozenset(int(i) for i in fragile)
        rows = [
            trial_row(ctx, t, r, robust=t.grasp_id not in bad)
            for t, r in zip(self.plan, self.results, strict=True)
        ]
        if self.missed and self.step != "gt":
            rows += [
                missed_row(ctx, i, float(grasps.width_m[i]), robust=i not in bad) for i in self.G_gt
            ]
        return rows


def evaluation_stage(
    grasps: GraspSet,
    library_ids: Sequence[int],
    T_w2o_gt: NDArray[np.float64],
    T_w2o_est: NDArray[np.float64] | None,
    execute: Execute,
    *,
    step: EvalStep = "all",
) -> EvaluationStage:
    """Stages 2 and 3 for one instance: the library grasps ``library_ids`` (indices into
    ``grasps``) at the true pose ``T_w2o_gt`` (4, 4, world <- object), then exactly the ones that
    succeeded there (``G_gt``) at the estimate ``T_w2o_est`` with the physical object still at
    ``T_w2o_gt``. ``T_w2o_est=None``: a missed instance (no est trials; ``missed`` rows).
    ``step="gt"`` stops after the gt trials; ``step="est"`` takes ``library_ids`` as ``G_gt``
    and runs only the est trials. ``execute`` runs each plan (its mesh: ``gt``)."""
    plan: list[TrialSpec] = []
    results: list[Any] = []
    if step == "est":
        G_gt = [int(i) for i in library_ids]
    else:
        plan = gt_trials(grasps, library_ids, T_w2o_gt)
        results = list(execute(plan))
        _check_length(plan, results)
        G_gt = library_successes(
            {t.grasp_id: str(r.outcome) for t, r in zip(plan, results, strict=True)}
        )
    if step != "gt":
        est_plan = est_trials(grasps, G_gt, T_w2o_gt, T_w2o_est)
        est_results = list(execute(est_plan)) if est_plan else []
        _check_length(est_plan, est_results)
        plan += est_plan
        results += est_results
    return EvaluationStage(
        plan=tuple(plan),
        results=tuple(results),
        G_gt=tuple(G_gt),
        missed=T_w2o_est is None,
        step=step,
    )


def _library_success(spec: TrialSpec, result: Any) -> bool:
    return spec.stage == "library" and result.outcome == "success"


def _check_length(plan: Sequence[TrialSpec], results: Sequence[Any]) -> None:
    if len(plan) != len(results):
        raise RuntimeError(f"execute: {len(results)} results for a plan of {len(plan)} trials")


# ------------------------------------------------------------------------------- in-process use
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


def check_robustness(
    mesh: trimesh.Trimesh,
    gripper: GripperSpec,
    grasps: GraspSet,
    ids: ArrayLike,
    *,
    settings: TrialSettings | None = None,
) -> frozenset[int]:
    """The knife-edge check of the library stage alone: the successes ``ids`` run again on
    ``mesh`` at the canonical pose, perturbed (:func:`~graspbench_core.protocol.perturbed_poses`);
    returns the ids whose outcome changed under either (stored with ``robust = False``)."""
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
    """:func:`library_stage` in this process: every candidate of ``grasps`` on ``mesh`` at the
    canonical pose (``T_w2o = I``); ``check_robust``: then the knife-edge check on the
    successes (``fragile_ids``)."""
    settings = settings or TrialSettings()
    if grasps.gripper != gripper.name:
        raise ValueError(
            f"grasps: planned for gripper {grasps.gripper!r}, asked to run with {gripper.name!r}"
        )
    run = library_stage(
        grasps,
        serial_executor(gripper, {"planning": mesh}, settings),
        settings,
        check_robust=check_robust,
    )
    ids = np.array(run.library_ids, dtype=np.int64)
    return LibraryResult(
        outcomes=tuple(str(r.outcome) for r in run.results),
        phases=tuple(str(r.phase) for r in run.results),
        results=tuple(run.results),
        library_ids=ids,
        library=grasps.select(ids),
        fragile_ids=run.fragile,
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
    """:func:`evaluation_stage` in this process: ``library`` at the true pose, then exactly
    ``G_gt`` at the estimated pose.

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
    # positions 0..L-1 in ``library``; mapped back to ``ids`` below
    run = evaluation_stage(
        library,
        range(len(library)),
        T_w2o_gt,
        T_w2o_est,
        serial_executor(gripper, {"gt": mesh}, settings),
    )
    gt = [r for t, r in zip(run.plan, run.results, strict=True) if t.stage == "gt"]
    est = [r for t, r in zip(run.plan, run.results, strict=True) if t.stage == "est"]
    est_outcomes = ("missed",) * len(run.G_gt) if run.missed else tuple(str(r.outcome) for r in est)
    return InstanceResult(
        library_ids=ids,
        gt_outcomes=tuple(str(r.outcome) for r in gt),
        gt_results=tuple(gt),
        G_gt=ids[list(run.G_gt)],
        est_outcomes=est_outcomes,
        est_results=tuple(est),
        detected=not run.missed,
    )
