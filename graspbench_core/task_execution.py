"""Running one task in a worker: its candidates, its trials, its rows (never the store).

:func:`execute_task` runs a task (or a part of it) through the stage sequence
(:func:`~graspbench_core.stages.library_stage`, :func:`~graspbench_core.stages.evaluation_stage`)
and returns a :class:`TaskOutput`; :func:`sample_task_grasps` samples and caches a library
task's candidate set. Meshes, grippers and candidate sets are read once per worker process
(small LRU caches). The runner (:mod:`graspbench_core.runner`) sends :class:`TaskPart` values
and writes what comes back.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from .grasps import reuse_problem
from .protocol import EvalStep, RowContext, settings_hash
from .results_schema import empty_rows
from .tasks import EvalTask, LibraryTask

if TYPE_CHECKING:
    import trimesh

__all__ = [
    "TaskOutput",
    "TaskPart",
    "execute_part",
    "execute_task",
    "restamp_rows",
    "sample_task_grasps",
    "task_grasps",
    "warm_worker",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TaskOutput:
    """What a worker returns for one task."""

    rows: pd.DataFrame
    n_trials: int
    trial_wall_s: float
    """Sum of the trials' own wall times (for the runner's overhead figure)."""


@functools.lru_cache(maxsize=32)
def _mesh(path: str):
    from .meshes import load_object_mesh

    return load_object_mesh(path)


@functools.lru_cache(maxsize=16)
def _gripper(name: str, grippers_dir: str | None):
    from .grippers import get_gripper

    return get_gripper(name, grippers_dir=grippers_dir)


def _settings(overrides: tuple[tuple[str, Any], ...]):
    from .trial_settings import trial_settings_from

    return trial_settings_from(dict(overrides))


@functools.lru_cache(maxsize=16)
def _load_grasps(path: str, mtime_ns: int, size: int):
    """A candidate set read once per worker (every part of a task needs it)."""
    from .grasps import GraspSet

    return GraspSet.load(path)


def task_grasps(task: LibraryTask | EvalTask, mesh: trimesh.Trimesh | None = None):
    from .grasps import GraspSet
    from .meshes import mesh_content_hash
    from .sampling import NoCandidatesError, sample_antipodal_grasps

    path = Path(task.grasps_path)
    if path.is_file():
        st = path.stat()  # the key changes if the file is ever replaced
        grasps = _load_grasps(str(path), st.st_mtime_ns, st.st_size)
        spec = _gripper(task.gripper, task.grippers_dir)
        why = reuse_problem(grasps, spec, collision_free=task.collision_free)
        if why:
            raise ValueError(
                f"{path}: cached candidate set {why}; use another store, or delete the file to "
                "sample it again"
            )
        return grasps
    if not isinstance(task, LibraryTask):
        raise FileNotFoundError(f"{path}: candidate set of the library task not found")
    spec = _gripper(task.gripper, task.grippers_dir)
    assert mesh is not None, "sampling a library task's candidates needs its mesh"
    try:
        grasps = sample_antipodal_grasps(
            mesh,
            spec,
            n_candidates=task.n_candidates,
            seed=task.seed,
            mesh_source=task.mesh_path,
            collision_free=task.collision_free,
        )
    except NoCandidatesError as exc:  # S_gen = 0: an empty library, not a failed task
        log.warning("%s; S_gen counts as 0", exc)
        grasps = GraspSet(
            T_o2g=np.zeros((0, 4, 4)),
            width_m=np.zeros(0),
            contacts_m=np.zeros((0, 2, 3)),
            gripper=spec.name,
            mesh_hash=mesh_content_hash(mesh),
            seed=task.seed,
            params=exc.params,
            counts=exc.counts,
            mesh_source=task.mesh_path,
            gripper_model_source=spec.model_source,
            gripper_urdf_hash=spec.urdf_hash,
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    grasps.save(path)
    return grasps


def _row_context(task: LibraryTask | EvalTask, spec, settings) -> RowContext:
    """The columns every row of ``task`` shares."""
    ctx = RowContext(
        task_id=task.task_id,
        obj_id=task.obj_id,
        gripper=task.gripper,
        gripper_model_source=spec.model_source,
        mesh_source=task.mesh_source,
        diameter_mm=task.diameter_mm,
        symmetric=task.symmetric,
        settings_hash=settings_hash(settings),
        seed=task.seed,
        collision_free=task.collision_free,
        object_mass_kg=settings.object_mass_kg,
    )
    if isinstance(task, LibraryTask):
        return ctx
    return dataclasses.replace(
        ctx,
        condition=task.condition,
        estimator=task.estimator,
        est_mesh=task.est_mesh,
        scene_id=task.scene_id,
        im_id=task.im_id,
        inst=task.inst,
        pose_errors=task.pose_errors,
        detected=task.detected,
    )


def sample_task_grasps(task: LibraryTask) -> int:
    """Make sure the task's candidate set exists (sampled and cached); return its size."""
    return len(task_grasps(task, _mesh(task.mesh_path)))


def execute_task(
    task: LibraryTask | EvalTask, ids: tuple[int, ...] | None = None, *, step: EvalStep = "all"
) -> TaskOutput:
    """Run one task (or the part ``ids`` of it) in a worker and return its rows.

    ``ids`` are candidate ids for a library task and library grasp ids (a subset of
    ``task.grasp_ids``) for an evaluation task; by default the whole task. Every trial is
    independent of the others, so the parts of a task give exactly the rows of the whole.
    ``step`` (evaluation tasks): see :data:`~graspbench_core.stages.EvalStep`; with ``"est"``,
    ``ids`` are the ``G_gt`` grasps to execute at the estimate (required). The trials are the
    stage sequence's (:func:`~graspbench_core.stages.library_stage`,
    :func:`~graspbench_core.stages.evaluation_stage`), executed here in the worker. The store is
    written by the runner, never by a worker.
    """
    from .stages import evaluation_stage, library_stage, serial_executor

    spec = _gripper(task.gripper, task.grippers_dir)
    settings = _settings(task.trial_overrides)
    ctx = _row_context(task, spec, settings)
    if isinstance(task, LibraryTask):
        mesh = _mesh(task.mesh_path)
        grasps = task_grasps(task, mesh)
        meshes = {"planning": mesh}
        if task.gt_mesh_path:  # a reconstruction's candidates on the actual (GT) object
            meshes["gt"] = _mesh(task.gt_mesh_path)
        lib = library_stage(
            grasps,
            serial_executor(spec, meshes, settings),
            settings,
            ids=ids,
            on_gt=bool(task.gt_mesh_path),
        )
        rows = lib.rows(ctx)
        results = [*lib.results, *lib.check_results]
    else:
        if step == "est" and ids is None:
            raise ValueError("execute_task(step='est'): the G_gt grasp ids are required")
        grasps = task_grasps(task)
        T_w2c = np.asarray(task.T_w2c).reshape(4, 4)
        T_w2o_gt = T_w2c @ np.asarray(task.T_c2o_gt).reshape(4, 4)
        T_w2o_est = T_w2c @ np.asarray(task.T_c2o_est).reshape(4, 4) if task.detected else None
        run = evaluation_stage(
            grasps,
            (ids or ()) if step == "est" else (task.grasp_ids if ids is None else ids),
            T_w2o_gt,
            T_w2o_est,
            serial_executor(spec, {"gt": _mesh(task.physical_mesh_path)}, settings),
            step=step,
        )
        rows = run.rows(ctx, grasps, task.fragile_ids)
        results = list(run.results)
    return TaskOutput(
        rows=pd.DataFrame(rows) if rows else empty_rows(),
        n_trials=len(results),
        trial_wall_s=float(sum(r.wall_time_s for r in results)),
    )


def restamp_rows(rows: pd.DataFrame, task: EvalTask) -> pd.DataFrame:
    """``rows`` (trial rows of another task with the same :func:`gt_share_key`) as ``task``'s
    own: every column the task's :class:`~graspbench_core.protocol.RowContext` sets is replaced
    by ``task``'s value (task id, condition, estimator, estimate mesh, pose errors, detected)."""
    spec = _gripper(task.gripper, task.grippers_dir)
    ctx = _row_context(task, spec, _settings(task.trial_overrides))
    out = rows.copy()
    for name, value in ctx.columns().items():
        out[name] = value
    return out


@dataclass(frozen=True)
class TaskPart:
    """One work unit: the trials ``ids`` of a task (see :func:`execute_task`)."""

    task: LibraryTask | EvalTask
    ids: tuple[int, ...]
    step: EvalStep = "all"


def execute_part(part: TaskPart) -> TaskOutput:
    return execute_task(part.task, part.ids, step=part.step)


def warm_worker(grippers: tuple[tuple[str, str | None], ...]) -> None:
    """Sent to each process worker when the run starts: imports and grippers, off the path."""
    from . import stages  # noqa: F401 - the import is the warm-up

    for name, grippers_dir in grippers:
        _gripper(name, grippers_dir)
