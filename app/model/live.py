"""Live results: trials run in the inspector as rows of the results schema.

The side panels draw the same figures from these rows as from a store
(:mod:`graspbench_core.results_schema`, :mod:`graspbench_core.figures`).
:func:`evaluate_candidates` runs every candidate of a selection through the stage sequence of
PROTOCOL.md (:mod:`graspbench_core.stages`: canonical pose → ``library`` (and ``library_on_gt``
for a reconstruction), true pose → ``gt``, estimate → ``est``), executed on the shared trial
pool.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import pandas as pd

from app.model.data import InspectorData
from app.model.state import GraspOutcomes, Resolved
from app.workers.jobs import TrialRequest
from app.workers.trial_pool import TrialPool
from graspbench_core.protocol import (
    RowContext,
    TrialSpec,
    candidate_seed,
    instance_task_id,
    settings_hash,
)
from graspbench_core.results_schema import COLUMNS, POSE_ERROR_COLUMNS
from graspbench_core.stages import evaluation_stage, library_stage
from graspbench_core.store import library_task_id
from graspbench_core.vocabulary import condition_of

__all__ = [
    "EvalProgress",
    "EvaluationCancelledError",
    "LiveRows",
    "evaluate_candidates",
    "row_context",
]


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
    ctx = RowContext(
        task_id=library_task_id(mesh_source=r.plan_mesh, gripper=s.gripper, obj_id=inst.obj_id),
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
        return ctx
    condition = condition_of(r.plan_mesh, r.est_mesh)
    errs = r.errors
    return dataclasses.replace(
        ctx,
        task_id=instance_task_id(condition, s.estimator, s.gripper, inst),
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


STEP_NAMES = {
    "library": "candidates at the canonical pose",
    "check": "knife-edge check of the library",
    "gt": "the library at the GT pose",
    "est": "G_gt at the estimate",
}
"""What each step of an evaluation is called on the page (``library`` also covers
``library_on_gt``: a reconstruction's candidates on the GT object, in the same plan)."""


def _step_of(stage: str, seen: set[str]) -> str:
    """The step a plan of ``stage`` is: the library's second plan is its knife-edge check."""
    if stage in ("library", "library_on_gt"):
        return "check" if "library" in seen else "library"
    return stage


@dataclass(frozen=True)
class EvalProgress:
    """Progress of one evaluation: ``done`` of the ``total`` trials of its current step (a
    step's total is fixed when it starts; the next step's depends on this one's outcomes)."""

    step: str
    """A key of :data:`STEP_NAMES`."""
    done: int
    total: int

    def text(self) -> str:
        """``step 3 of 4 (the library at the GT pose): 12/30 trials``."""
        k = list(STEP_NAMES).index(self.step) + 1
        return f"step {k} of 4 ({STEP_NAMES[self.step]}): {self.done}/{self.total} trials"


class EvaluationCancelledError(RuntimeError):
    """An evaluation stopped because its page went away (not a failure)."""


def evaluate_candidates(
    data: InspectorData,
    r: Resolved,
    *,
    pool: TrialPool,
    progress: Callable[[EvalProgress], None] | None = None,
    cancelled: Callable[[], bool] = lambda: False,
) -> tuple[pd.DataFrame, GraspOutcomes]:
    """The protocol's stage sequence for ``r``, the batch runner's own
    (:func:`graspbench_core.stages.library_stage`, :func:`~graspbench_core.stages.evaluation_stage`)
    with the trials executed on the trial pool's batch lane: every candidate at the canonical
    pose on the planning mesh (and on the GT object for a reconstruction), the knife-edge check,
    **the library** at the GT pose, exactly ``G_gt`` at the estimate.
    Returns the rows (the runner's rows, but for timings) and the per-grasp outcomes."""
    if r.instance is None or r.grasps is None or r.poses is None:
        raise ValueError("nothing to evaluate: " + "; ".join(r.problems))
    if r.selection.is_what_if:
        raise ValueError("nothing to evaluate: a what-if pose is not an estimator's result")
    spec = data.gripper(r.selection.gripper)
    meshes = {
        "planning": data.mesh(r.plan_mesh, r.instance.obj_id),
        "gt": data.gt_mesh(r.instance.obj_id),
    }
    keys = {"planning": f"plan:{r.plan_mesh}:{r.instance.obj_id}", "gt": f"gt:{r.instance.obj_id}"}
    g = r.grasps
    settings = data.trial_settings(r.instance.obj_id)
    on_gt = r.plan_mesh != "gt"
    seen: set[str] = set()

    def execute(plan: list[TrialSpec]) -> list[Any]:
        """Submit a plan to the pool (batch lane), wait; the trials' results in order. Progress
        is per step of the sequence, each step's total fixed when it starts."""
        step = _step_of(plan[0].stage, seen) if plan else "library"
        seen.add(step)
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
        for k, job in enumerate(jobs):
            if cancelled():
                for j in jobs:
                    j.cancel()
                raise EvaluationCancelledError("the page closed during the evaluation")
            job.done.wait()
            out.append(_result_of(job, settings.protocol))
            if progress is not None:
                progress(EvalProgress(step, k + 1, len(jobs)))
        return out

    lib = library_stage(g, execute, settings, on_gt=on_gt)
    ids = lib.library_ids
    T_w2o_est = r.poses.T_w2o_est if r.T_c2o_est is not None else None
    ev = evaluation_stage(g, ids, r.poses.T_w2o_gt, T_w2o_est, execute)
    rows = lib.rows(row_context(data, r, library=True))
    rows += ev.rows(row_context(data, r, library=False), g, lib.fragile)
    outcomes = GraspOutcomes(
        library=lib.outcomes("library"), gt=ev.outcomes("gt"), est=ev.outcomes("est")
    )
    return pd.DataFrame(rows, columns=list(COLUMNS)), outcomes
