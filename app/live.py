"""Live results: trials run in the inspector as rows of the results schema.

The side panels draw the same figures from these rows as from a store
(:mod:`graspbench_core.results_schema`, :mod:`graspbench_core.figures`).
:func:`evaluate_candidates` runs every candidate of a selection through the three stages of
PROTOCOL.md (canonical pose → ``library``, true pose → ``gt``, estimate → ``est``) on the shared
trial pool.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import pandas as pd

from graspbench_core.protocol import (
    RowContext,
    TrialSpec,
    candidate_seed,
    est_trials,
    fragile_ids,
    gt_trials,
    instance_task_id,
    library_successes,
    library_trials,
    missed_row,
    robustness_trials,
    settings_hash,
    trial_row,
)
from graspbench_core.results_schema import COLUMNS, POSE_ERROR_COLUMNS
from graspbench_core.store import library_task_id

from .data import WHAT_IF, InspectorData
from .jobs import TrialRequest
from .state import GraspOutcomes, Resolved
from .trial_pool import TrialPool

__all__ = ["EvaluationCancelledError", "LiveRows", "evaluate_candidates", "row_context"]


def _condition(r: Resolved) -> str:
    plan, est = r.plan_mesh, r.est_mesh
    if plan == "gt" and est == "gt":
        return "gt->gt"
    return "gt->recon" if plan == "gt" else "recon->recon"


def row_context(data: InspectorData, r: Resolved, *, library: bool) -> RowContext:
    """The shared columns of the rows of ``r``'s library task (``library``) or evaluation task,
    with the runner's task ids, seeds and settings hash (:mod:`graspbench_core.protocol`)."""
    inst = r.instance
    assert inst is not None
    s = r.selection
    spec = data.gripper(s.gripper)
    info = data.dataset.info(inst.obj_id) if data.dataset is not None else None
    settings = data.trial_settings(inst.obj_id)
    _, seed = data.sampling()
    common = dict(
        obj_id=inst.obj_id,
        gripper=s.gripper,
        gripper_model_source=spec.model_source,
        mesh_source=r.plan_mesh,
        diameter_mm=info.diameter_mm if info is not None else float("nan"),
        symmetric=bool(info is not None and info.is_symmetric),
        settings_hash=settings_hash(settings),
        seed=candidate_seed(seed, r.plan_mesh, s.gripper, inst.obj_id),
        collision_free=data.collision_free,
        object_mass_kg=float(settings.object_mass_kg),
    )
    if library:
        tid = library_task_id(mesh_source=r.plan_mesh, gripper=s.gripper, obj_id=inst.obj_id)
        return RowContext(task_id=tid, **common)
    condition = _condition(r)
    errs = r.errors
    return RowContext(
        task_id=instance_task_id(condition, s.estimator, s.gripper, inst),
        **common,
        condition=condition,
        estimator=s.estimator,
        est_mesh=r.est_mesh,
        scene_id=inst.scene_id,
        im_id=inst.im_id,
        inst=inst.inst,
        pose_errors=()
        if errs is None
        else tuple((c, float(getattr(errs, c))) for c in POSE_ERROR_COLUMNS),
        detected=r.T_c2o_est is not None,
    )


def _result_of(job: Any, protocol: str) -> Any:
    """The trial's own result of a finished pool job (an ``error`` result when it raised)."""
    if job.outcome is not None and job.outcome.result is not None:
        return job.outcome.result
    from graspbench_core.trial import error_result

    why = job.error or (job.outcome.reason if job.outcome else "") or "trial failed"
    return error_result(why, protocol=protocol)


class LiveRows:
    """Thread-safe accumulation of the rows of the protocol runs of one session (a Run trial
    click is an inspection, not a protocol trial: its settings may differ, so it adds none)."""

    def __init__(self) -> None:
        self._frames: list[pd.DataFrame] = []
        self._lock = threading.Lock()

    def extend(self, rows: pd.DataFrame) -> None:
        with self._lock:
            self._frames.append(rows)

    def frame(self) -> pd.DataFrame:
        """Every row so far (the last row wins for a repeated trial)."""
        with self._lock:
            parts = list(self._frames)
        parts = [p for p in parts if len(p)]
        if not parts:
            return pd.DataFrame(columns=list(COLUMNS))
        df = pd.concat(parts, ignore_index=True)
        keys = ["stage", "condition", "estimator", "obj_id", "gripper", "mesh_source"]
        keys += ["est_mesh", "scene_id", "im_id", "inst", "grasp_id"]
        return df.drop_duplicates(keys, keep="last").reset_index(drop=True)


class EvaluationCancelledError(RuntimeError):
    """An evaluation stopped because its page went away (not a failure)."""


def evaluate_candidates(
    data: InspectorData,
    r: Resolved,
    *,
    pool: TrialPool,
    progress: Callable[[int, int], None] | None = None,
    cancelled: Callable[[], bool] = lambda: False,
) -> tuple[pd.DataFrame, GraspOutcomes]:
    """The protocol's three stages for ``r``, as the batch runner runs them
    (:mod:`graspbench_core.protocol`): every candidate at the canonical pose on the planning
    mesh, **the library** (its successes) at the GT pose, exactly ``G_gt`` at the estimate.
    Returns the rows (the runner's rows, but for timings) and the per-grasp outcomes."""
    if r.instance is None or r.grasps is None or r.poses is None:
        raise ValueError("nothing to evaluate: " + "; ".join(r.problems))
    if r.selection.estimator == WHAT_IF:
        raise ValueError("nothing to evaluate: a what-if pose is not an estimator's result")
    spec = data.gripper(r.selection.gripper)
    meshes = {
        "planning": data.mesh(r.plan_mesh, r.instance.obj_id),
        "gt": data.gt_mesh(r.instance.obj_id),
    }
    keys = {"planning": f"plan:{r.plan_mesh}:{r.instance.obj_id}", "gt": f"gt:{r.instance.obj_id}"}
    g = r.grasps
    settings = data.trial_settings(r.instance.obj_id)
    outcomes = GraspOutcomes()
    done, total = 0, len(g)

    def run(plan: list[TrialSpec]) -> list[Any]:
        """Submit a stage's plan to the pool (batch lane), wait; the trials' results."""
        nonlocal done
        jobs = [
            pool.submit(
                TrialRequest(
                    spec=spec,
                    mesh=meshes[t.physical],
                    T_w2o=t.T_w2o,
                    T_w2g=t.T_w2g,
                    width_m=t.width_m,
                    mesh_key=keys[t.physical],
                    settings=settings,  # the batch runner's protocol: the store's rows
                ),
                interactive=False,  # never ahead of a Run trial click
            )
            for t in plan
        ]
        out = []
        for job in jobs:
            if cancelled():
                for j in jobs:
                    j.cancel()
                raise EvaluationCancelledError("the page closed during the evaluation")
            job.done.wait()
            out.append(_result_of(job, settings.protocol))
            done += 1
            if progress is not None:
                progress(done, total)
        return out

    # the library stage, with the runner's knife-edge check on its successes (no rows)
    lib_plan = library_trials(g)
    lib_results = run(lib_plan)
    outcomes.library = {
        t.grasp_id: str(x.outcome) for t, x in zip(lib_plan, lib_results, strict=True)
    }
    ids = library_successes(outcomes.library)
    check = robustness_trials(
        g, ids, shift_m=settings.robust_shift_m, turn_deg=settings.robust_turn_deg
    )
    total += len(check) + len(ids)
    fragile = fragile_ids(check, [str(x.outcome) for x in run(check)])
    lib_ctx = row_context(data, r, library=True)
    rows: list[dict[str, Any]] = [
        trial_row(lib_ctx, t, x, robust=t.grasp_id not in fragile)
        for t, x in zip(lib_plan, lib_results, strict=True)
    ]
    eval_ctx = row_context(data, r, library=False)

    def evaluate(plan: list[TrialSpec]) -> dict[int, str]:
        results = run(plan)
        rows.extend(
            trial_row(eval_ctx, t, x, robust=t.grasp_id not in fragile)
            for t, x in zip(plan, results, strict=True)
        )
        return {t.grasp_id: str(x.outcome) for t, x in zip(plan, results, strict=True)}

    outcomes.gt = evaluate(gt_trials(g, ids, r.poses.T_w2o_gt))
    G_gt = library_successes(outcomes.gt)
    T_w2o_est = r.poses.T_w2o_est if r.T_c2o_est is not None else None
    total += len(G_gt)
    outcomes.est = evaluate(est_trials(g, G_gt, r.poses.T_w2o_gt, T_w2o_est))
    if T_w2o_est is None:
        rows += [
            missed_row(eval_ctx, i, float(g.width_m[i]), robust=i not in fragile) for i in G_gt
        ]
        outcomes.est = dict.fromkeys(G_gt, "missed")
    return pd.DataFrame(rows, columns=list(COLUMNS)), outcomes
