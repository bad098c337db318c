"""The experiment runner: plans the tasks of a config, runs them on an executor, stores the rows.

Two stages, as PROTOCOL.md defines them:

1. **Library tasks**, one per (mesh source, gripper, object): sample the candidates on that mesh
   (seeded, cached as ``.npz`` in the store's ``grasps/`` folder) and simulate each at the
   canonical pose (:func:`graspbench_core.stages.library_stage`). One ``stage="library"`` row per
   candidate; for a reconstruction also one ``stage="library_on_gt"`` row per candidate, the same
   grasp executed on the GT object at the canonical pose.
2. **Evaluation tasks**, one per (condition, estimator, gripper, GT instance) with an estimate:
   the successful library grasps of the planning mesh executed at the true pose, then exactly the
   ones that succeeded there at the estimated pose, on the GT mesh at its true pose
   (:func:`graspbench_core.stages.evaluation_stage`). ``stage="gt"`` and ``stage="est"`` rows
   linked by ``grasp_id``.

The store is written only by this process (one writer); workers return rows. A task already in
the store is never recomputed, so rerunning the same command resumes a run that was killed.
GT instances without an estimate (missed by the estimator) are counted in the summary as
``missed``; with ``[evaluation] missing = "fail"`` (the default) they are evaluation tasks whose
gt rows are run and whose ``G_gt`` grasps get ``outcome="missed"`` est rows (S_est 0).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import functools
import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from .bop import BopDataset, match_estimates, read_results
from .bop.dataset import Instance
from .config import ExperimentConfig, config_hash
from .executors import ExecutorName, process_session, ray_session, run_tasks
from .grasps import read_cached_candidates, reuse_problem, store_candidates_path
from .pose_errors import ModelErrorContext, compute_pose_errors
from .protocol import EvalStep, RowContext, candidate_seed, instance_task_id, settings_hash
from .results_schema import POSE_ERROR_COLUMNS, empty_rows
from .store import ResultsStore, library_task_id

__all__ = [
    "EvalTask",
    "LibraryTask",
    "ProgressEvent",
    "RunSummary",
    "execute_task",
    "plan_library_tasks",
    "run_experiment",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class LibraryTask:
    """Build the grasp library of one (mesh source, gripper, object)."""

    task_id: str
    mesh_source: str
    mesh_path: str
    obj_id: int
    gripper: str
    grippers_dir: str | None
    n_candidates: int
    seed: int
    grasps_path: str
    """Where the candidate set is cached (``.npz``); reused when present."""
    trial_overrides: tuple[tuple[str, Any], ...] = ()
    diameter_mm: float = float("nan")
    symmetric: bool = False
    collision_free: bool = False
    """Sample collision-filtered candidates (the paper does not)."""
    gt_mesh_path: str = ""
    """For a reconstruction: the GT mesh, on which every candidate is also executed
    (``stage="library_on_gt"``); ``""`` for the GT mesh source itself."""


@dataclass(frozen=True)
class EvalTask:
    """Run one instance's library grasps at the true pose, then the survivors at the estimate."""

    task_id: str
    condition: str
    estimator: str
    mesh_source: str
    """The mesh the grasps were planned on (whose library is executed)."""
    est_mesh: str
    obj_id: int
    gripper: str
    grippers_dir: str | None
    scene_id: int
    im_id: int
    inst: int
    physical_mesh_path: str
    """The GT mesh: the physical object is always the GT model at its true pose."""
    T_w2c: tuple[float, ...]
    T_c2o_gt: tuple[float, ...]
    T_c2o_est: tuple[float, ...]
    grasps_path: str
    grasp_ids: tuple[int, ...]
    """The library's successful candidates (indices into the candidate set)."""
    pose_errors: tuple[tuple[str, float], ...]
    diameter_mm: float
    symmetric: bool
    seed: int
    trial_overrides: tuple[tuple[str, Any], ...] = ()
    collision_free: bool = False
    detected: bool = True
    """False: the estimator missed the instance (``T_c2o_est`` is unused, rows say ``missed``)."""
    fragile_ids: tuple[int, ...] = ()
    """The library grasps of ``grasp_ids`` on a knife edge (their rows: ``robust = False``)."""


@dataclass(frozen=True)
class TaskOutput:
    """What a worker returns for one task."""

    rows: pd.DataFrame
    n_trials: int
    trial_wall_s: float
    """Sum of the trials' own wall times (for the runner's overhead figure)."""


@dataclass(frozen=True)
class ProgressEvent:
    """Sent to the progress callback after every finished task."""

    stage: str
    tasks_done: int
    tasks_total: int
    trials: int
    elapsed_s: float


@dataclass
class RunSummary:
    """What a run did (this invocation only; already-finished tasks are counted as skipped)."""

    tasks_run: dict[str, int] = field(default_factory=dict)
    tasks_skipped: dict[str, int] = field(default_factory=dict)
    tasks_failed: dict[str, list[str]] = field(default_factory=dict)
    trials: int = 0
    """Trials simulated by this run."""
    trials_stored: int = 0
    """Trial rows stored by this run (a shared gt run is stored once per evaluation task that
    uses it; ``missed`` rows are not trials)."""
    trial_wall_s: float = 0.0
    wall_s: float = 0.0
    stage_wall_s: dict[str, float] = field(default_factory=dict)
    """Wall time of each stage (``library``, ``eval``: its shared gt runs included)."""
    stage_trials_stored: dict[str, int] = field(default_factory=dict)
    """:attr:`trials_stored` per stage."""
    missed_instances: int = 0
    """(evaluation, GT instance) pairs without an estimate: no trials."""
    blocked: int = 0
    """Evaluation tasks not run because their library task failed (a rerun retries it)."""
    outcomes: dict[str, int] = field(default_factory=dict)

    @property
    def trials_per_s(self) -> float:
        """Trials simulated per second of wall time."""
        return self.trials / self.wall_s if self.wall_s > 0 else 0.0

    @property
    def trials_stored_per_s(self) -> float:
        """Trial rows stored per second of wall time (the evaluation throughput)."""
        return self.trials_stored / self.wall_s if self.wall_s > 0 else 0.0


# ------------------------------------------------------------------------------- worker side


@functools.lru_cache(maxsize=32)
def _mesh(path: str):
    from .meshes import load_object_mesh

    return load_object_mesh(path)


@functools.lru_cache(maxsize=16)
def _gripper(name: str, grippers_dir: str | None):
    from .grippers import get_gripper

    return get_gripper(name, grippers_dir=grippers_dir)


def _settings(overrides: tuple[tuple[str, Any], ...]):
    from dataclasses import replace

    from .trial import TrialSettings

    return replace(TrialSettings(), **dict(overrides))


@functools.lru_cache(maxsize=16)
def _load_grasps(path: str, mtime_ns: int, size: int):
    """A candidate set read once per worker (every part of a task needs it)."""
    from .grasps import GraspSet

    return GraspSet.load(path)


def _grasps(task: LibraryTask | EvalTask, mesh=None):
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
    common = dict(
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
        return RowContext(**common)
    return RowContext(
        **common,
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
    return len(_grasps(task, _mesh(task.mesh_path)))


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
        grasps = _grasps(task, mesh)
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
        grasps = _grasps(task)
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


def gt_share_key(task: EvalTask) -> EvalTask:
    """What the gt run of an evaluation task depends on: the task without its estimate.

    The outcome of a library grasp at the instance's true pose depends on the instance, the
    gripper, the planning mesh's library and the trial settings, not on the estimator or the
    condition (``gt->gt`` and ``gt->recon`` share the GT library): evaluation tasks with the same
    key share one gt run (PROTOCOL.md: "run it once per (instance, gripper, library) and share
    it").
    """
    return dataclasses.replace(
        task,
        task_id="",
        condition="",
        estimator="",
        est_mesh="",
        T_c2o_est=(),
        pose_errors=(),
        detected=True,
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


# ------------------------------------------------------------------------------- planning


def _planning_sources(cfg: ExperimentConfig) -> list[str]:
    """Mesh sources whose libraries the evaluations need (``gt`` always, for ``S_gen``)."""
    needed = ["gt"] + [e.planned_on for e in cfg.evaluations()]
    recon = [m.name for m in cfg.mesh_sources if m.name != "gt"]
    # Every configured reconstruction gets a library too: S_gen per mesh source is a figure.
    return list(dict.fromkeys(needed + recon))


def plan_library_tasks(cfg: ExperimentConfig, dataset: BopDataset) -> list[LibraryTask]:
    """One library task per (mesh source, gripper, object) of the config."""
    out = []
    for source in _planning_sources(cfg):
        for gripper in cfg.grippers:
            for obj_id in cfg.objects:
                info = dataset.info(obj_id)
                out.append(
                    LibraryTask(
                        task_id=library_task_id(mesh_source=source, gripper=gripper, obj_id=obj_id),
                        mesh_source=source,
                        mesh_path=str(cfg.mesh_path(source, obj_id)),
                        obj_id=obj_id,
                        gripper=gripper,
                        grippers_dir=str(cfg.gripper_assets) if cfg.gripper_assets else None,
                        n_candidates=cfg.n_candidates,
                        seed=candidate_seed(cfg.seed, source, gripper, obj_id),
                        grasps_path=str(store_candidates_path(cfg.store, source, gripper, obj_id)),
                        trial_overrides=cfg.task_trial_overrides(obj_id),
                        diameter_mm=info.diameter_mm,
                        symmetric=info.is_symmetric,
                        collision_free=cfg.collision_free,
                        gt_mesh_path="" if source == "gt" else str(cfg.mesh_path("gt", obj_id)),
                    )
                )
    return out


def _flat(T: np.ndarray) -> tuple[float, ...]:
    return tuple(float(x) for x in np.asarray(T, dtype=np.float64).reshape(16))


@dataclass(frozen=True)
class MatchedInstance:
    """A GT instance of one evaluation with its matched estimate and pose errors."""

    condition: str
    estimator: str
    planned_on: str
    est_mesh: str
    instance: Instance
    T_c2o_est: NDArray[np.float64] | None
    """None: the estimator missed the instance."""
    pose_errors: tuple[tuple[str, float], ...]


def match_instances(
    cfg: ExperimentConfig, dataset: BopDataset
) -> tuple[list[MatchedInstance], int]:
    """Every (evaluation, GT instance) with an estimate, with its pose errors (no library needed).

    With ``cfg.missing == "fail"`` the instances without an estimate are matches too, with
    ``T_c2o_est=None`` and NaN pose errors. Returns the matches and the number of
    (evaluation, instance) pairs without an estimate.
    """
    nan_errors = tuple((c, float("nan")) for c in POSE_ERROR_COLUMNS)
    t0 = time.perf_counter()
    instances = dataset.instances(obj_ids=cfg.objects)
    contexts: dict[int, ModelErrorContext] = {}
    out: list[MatchedInstance] = []
    missed = 0
    estimates_cache: dict[str, list] = {}
    for ev in cfg.evaluations():
        est_spec = next(e for e in cfg.estimators if e.name == ev.estimator)
        key = str(est_spec.results)
        if key not in estimates_cache:
            estimates_cache[key] = read_results(est_spec.results)
        for match in match_estimates(instances, estimates_cache[key]):
            inst = match.instance
            if match.estimate is None:
                missed += 1
                if cfg.missing != "fail":
                    continue
                T_c2o_est, pose_errors = None, nan_errors
            else:
                if inst.obj_id not in contexts:
                    contexts[inst.obj_id] = ModelErrorContext(
                        dataset.model_points(inst.obj_id), dataset.info(inst.obj_id)
                    )
                T_c2o_est = match.estimate.T_c2o
                errs = compute_pose_errors(T_c2o_est, inst.T_c2o_gt, inst.K, contexts[inst.obj_id])
                pose_errors = tuple(zip(POSE_ERROR_COLUMNS, errs.as_dict().values(), strict=True))
            out.append(
                MatchedInstance(
                    condition=ev.condition,
                    estimator=ev.estimator,
                    planned_on=ev.planned_on,
                    est_mesh=ev.est_mesh,
                    instance=inst,
                    T_c2o_est=T_c2o_est,
                    pose_errors=pose_errors,
                )
            )
    log.info(
        "matched %d estimates (%d missed) with their pose errors in %.1f s",
        len(out),
        missed,
        time.perf_counter() - t0,
    )
    return out, missed


def plan_eval_tasks(
    cfg: ExperimentConfig,
    dataset: BopDataset,
    library_successes: dict[tuple[str, str, int], tuple[int, ...]],
    *,
    matched: tuple[list[MatchedInstance], int] | None = None,
    fragile: dict[tuple[str, str, int], tuple[int, ...]] | None = None,
) -> tuple[list[EvalTask], int]:
    """Evaluation tasks for every (condition, estimator, gripper, matched GT instance).

    ``library_successes[(mesh_source, gripper, obj_id)]`` are the successful candidate ids;
    ``matched`` is :func:`match_instances`' answer when already computed; ``fragile`` the
    library's knife-edge grasps per key (``robust = False`` rows).
    Returns the tasks and the number of (evaluation, instance) pairs without an estimate.
    """
    matches, missed = matched if matched is not None else match_instances(cfg, dataset)
    grippers_dir = str(cfg.gripper_assets) if cfg.gripper_assets else None
    tasks: list[EvalTask] = []
    for m in matches:
        inst = m.instance
        info = dataset.info(inst.obj_id)
        for gripper in cfg.grippers:
            lib_key = (m.planned_on, gripper, inst.obj_id)
            tasks.append(
                EvalTask(
                    task_id=instance_task_id(m.condition, m.estimator, gripper, inst),
                    condition=m.condition,
                    estimator=m.estimator,
                    mesh_source=m.planned_on,
                    est_mesh=m.est_mesh,
                    obj_id=inst.obj_id,
                    gripper=gripper,
                    grippers_dir=grippers_dir,
                    scene_id=inst.scene_id,
                    im_id=inst.im_id,
                    inst=inst.inst,
                    physical_mesh_path=str(cfg.mesh_path("gt", inst.obj_id)),
                    T_w2c=_flat(inst.T_w2c),
                    T_c2o_gt=_flat(inst.T_c2o_gt),
                    T_c2o_est=_flat(inst.T_c2o_gt if m.T_c2o_est is None else m.T_c2o_est),
                    grasps_path=str(store_candidates_path(cfg.store, *lib_key)),
                    grasp_ids=library_successes.get(lib_key, ()),
                    pose_errors=m.pose_errors,
                    diameter_mm=info.diameter_mm,
                    symmetric=info.is_symmetric,
                    seed=candidate_seed(cfg.seed, *lib_key),
                    trial_overrides=cfg.task_trial_overrides(inst.obj_id),
                    collision_free=cfg.collision_free,
                    detected=m.T_c2o_est is not None,
                    fragile_ids=(fragile or {}).get(lib_key, ()),
                )
            )
    return tasks, missed


def instance_counts(
    cfg: ExperimentConfig, dataset: BopDataset, matches: list[MatchedInstance]
) -> list[dict[str, Any]]:
    """Per (condition, estimator): GT instances of the configured objects, detected, missed."""
    n_instances = len(dataset.instances(obj_ids=cfg.objects))
    out = []
    for ev in cfg.evaluations():
        mine = [m for m in matches if (m.condition, m.estimator) == (ev.condition, ev.estimator)]
        detected = sum(m.T_c2o_est is not None for m in mine)
        out.append(
            {
                "condition": ev.condition,
                "estimator": ev.estimator,
                "n_instances": n_instances,
                "n_detected": detected,
                "n_missed": n_instances - detected,
                "missing": cfg.missing,
            }
        )
    return out


def _library_successes(
    store: ResultsStore, *, robust: bool | None = None
) -> dict[tuple[str, str, int], tuple[int, ...]]:
    """The library (successful candidate ids) per (mesh source, gripper, object); ``robust``
    keeps only the grasps whose ``robust`` flag is that."""
    where: dict[str, object] = {"stage": "library", "outcome": "success"}
    if robust is not None:
        where["robust"] = robust
    table = store.read(columns=["mesh_source", "gripper", "obj_id", "grasp_id"], where=where)
    out: dict[tuple[str, str, int], tuple[int, ...]] = {}
    if len(table):
        for (source, gripper, obj_id), grp in table.groupby(
            ["mesh_source", "gripper", "obj_id"], observed=True
        ):
            out[(str(source), str(gripper), int(obj_id))] = tuple(
                sorted(int(g) for g in grp["grasp_id"])
            )
    return out


# ------------------------------------------------------------------------------- running


DEFAULT_CHUNK_TRIALS = 16
"""Trials per work unit: tasks are split into parts of about this many trials so that workers
stay busy to the end of a stage (load balance) and progress is smooth; a task is stored only
when all its parts are back, so resuming still works per task."""


@dataclass(frozen=True)
class TaskPart:
    """One work unit: the trials ``ids`` of a task (see :func:`execute_task`)."""

    task: LibraryTask | EvalTask
    ids: tuple[int, ...]
    step: EvalStep = "all"


def _execute_part(part: TaskPart) -> TaskOutput:
    return execute_task(part.task, part.ids, step=part.step)


def _warm_worker(grippers: tuple[tuple[str, str | None], ...]) -> None:
    """Sent to each process worker when the run starts: imports and grippers, off the path."""
    from . import stages  # noqa: F401 - the import is the warm-up

    for name, grippers_dir in grippers:
        _gripper(name, grippers_dir)


def _split(ids: tuple[int, ...], size: int) -> list[tuple[int, ...]]:
    if not ids:
        return [()]
    return [ids[k : k + size] for k in range(0, len(ids), size)]


def _parts(task: LibraryTask | EvalTask, n_candidates: int, chunk_trials: int) -> list[TaskPart]:
    if isinstance(task, LibraryTask):  # one trial per candidate, two with library_on_gt
        per = 2 if task.gt_mesh_path else 1
        groups = _split(tuple(range(n_candidates)), max(1, chunk_trials // per))
    else:  # up to two trials per grasp: at the true pose, then at the estimate
        groups = _split(task.grasp_ids, max(1, chunk_trials // 2))
    return [TaskPart(task, g) for g in groups]


def _sample_missing(
    tasks: list[LibraryTask], store: ResultsStore, summary: RunSummary, **run: Any
) -> dict[str, int]:
    """Sample (in the workers) the candidate sets not cached yet; the size of every set.

    Every cached set is verified first (checksum, finite values): a bad one is logged by name,
    moved aside (``.corrupt``) and sampled again (same seed, same candidates). A task whose
    sampling fails is recorded as failed and left out.
    """
    sizes: dict[str, int] = {}
    missing = []
    for t in tasks:
        cached = read_cached_candidates(t.grasps_path)
        if cached is not None:
            sizes[t.task_id] = len(cached)
        else:
            missing.append(t)
    for outcome in run_tasks(sample_task_grasps, missing, **run):
        task = outcome.item
        if outcome.error is not None:
            store.record_failure(
                task.task_id, outcome.error.strip().splitlines()[-1], detail=outcome.error
            )
            summary.tasks_failed.setdefault("library", []).append(task.task_id)
        else:
            sizes[task.task_id] = int(outcome.result)
    return sizes


@dataclass
class _StageRun:
    """What every stage of one run shares: the store, the summary, the executor, the progress."""

    store: ResultsStore
    summary: RunSummary
    executor: ExecutorName
    workers: int | None
    address: str | None
    temp_dir: Path | None
    progress: Callable[[ProgressEvent], None] | None
    t_start: float
    chunk_trials: int

    @property
    def run(self) -> dict[str, Any]:
        return dict(
            executor=self.executor, workers=self.workers, address=self.address,
            temp_dir=self.temp_dir,
        )  # fmt: skip

    def gather(
        self, stage: str, groups: dict[Any, list[TaskPart]]
    ) -> Iterator[tuple[Any, list[TaskOutput] | None, str | None]]:
        """Run every part of ``groups`` (group key -> its parts) and yield
        ``(key, outputs in part order, None)`` when all parts of a group are back, or
        ``(key, None, error)`` once when one of them failed. Reports progress per group."""
        order = {id(p): k for parts in groups.values() for k, p in enumerate(parts)}
        key_of = {id(p): key for key, parts in groups.items() for p in parts}
        remaining = {key: len(parts) for key, parts in groups.items()}
        pending: dict[Any, list[tuple[int, TaskOutput]]] = {}
        failed: set[Any] = set()
        finished = 0
        in_flight = 0  # trials of groups not complete yet (for the progress)
        parts = [p for ps in groups.values() for p in ps]
        for outcome in run_tasks(_execute_part, parts, **self.run):
            part: TaskPart = outcome.item  # the item given (every executor returns it)
            key, rank = key_of[id(part)], order[id(part)]
            remaining[key] -= 1
            if key in failed:
                pass
            elif outcome.error is not None:
                failed.add(key)
                in_flight -= sum(o.n_trials for _, o in pending.pop(key, []))
                yield key, None, outcome.error
            else:
                pending.setdefault(key, []).append((rank, outcome.result))
                in_flight += outcome.result.n_trials
            if remaining[key] == 0:
                finished += 1
                if key not in failed:
                    outs = [o for _, o in sorted(pending.pop(key), key=lambda x: x[0])]
                    in_flight -= sum(o.n_trials for o in outs)
                    yield key, outs, None
            if self.progress is not None:
                self.progress(
                    ProgressEvent(
                        stage,
                        finished,
                        len(groups),
                        self.summary.trials + in_flight,
                        time.perf_counter() - self.t_start,
                    )
                )

    def fail(self, stage: str, task_id: str, error: str) -> None:
        self.store.record_failure(task_id, error.strip().splitlines()[-1], detail=error)
        self.summary.tasks_failed.setdefault(stage, []).append(task_id)

    def count_trials(self, outs: list[TaskOutput]) -> None:
        self.summary.trials += sum(o.n_trials for o in outs)
        self.summary.trial_wall_s += sum(o.trial_wall_s for o in outs)

    def write(self, stage: str, task_id: str, rows: pd.DataFrame) -> None:
        self.store.write_task(task_id, rows, if_exists="skip")
        self.summary.tasks_run[stage] += 1
        n = int((rows["outcome"] != "missed").sum())
        self.summary.trials_stored += n
        stored = self.summary.stage_trials_stored
        stored[stage] = stored.get(stage, 0) + n
        for k, v in rows["outcome"].value_counts().items():
            self.summary.outcomes[str(k)] = self.summary.outcomes.get(str(k), 0) + int(v)


def _run_stage(stage: str, tasks: list, ctx: _StageRun) -> None:
    """Run the tasks of ``stage`` the store does not hold, each split into parts."""
    t_stage = time.perf_counter()
    done = ctx.store.done_tasks()
    todo = [t for t in tasks if t.task_id not in done]
    ctx.summary.tasks_skipped[stage] = len(tasks) - len(todo)
    ctx.summary.tasks_run.setdefault(stage, 0)
    log.info("%s: %d tasks (%d already done)", stage, len(tasks), len(tasks) - len(todo))
    sizes = _sample_missing(todo, ctx.store, ctx.summary, **ctx.run) if stage == "library" else {}
    if stage == "library":
        todo = [t for t in todo if t.task_id in sizes]
    groups = {t.task_id: _parts(t, sizes.get(t.task_id, 0), ctx.chunk_trials) for t in todo}
    trial_s_before = ctx.summary.trial_wall_s
    for task_id, outs, error in ctx.gather(stage, groups):
        if outs is None:
            ctx.fail(stage, task_id, error or "")
            continue
        ctx.count_trials(outs)
        ctx.write(stage, task_id, pd.concat([o.rows for o in outs], ignore_index=True))
    ctx.summary.stage_wall_s[stage] = time.perf_counter() - t_stage
    log.info(
        "%s: %d tasks in %d parts done in %.1f s (trials %.1f s)",
        stage,
        len(todo),
        sum(len(g) for g in groups.values()),
        time.perf_counter() - t_stage,
        ctx.summary.trial_wall_s - trial_s_before,
    )


def _run_eval_shared(tasks: list[EvalTask], ctx: _StageRun) -> None:
    """The evaluation stage with one gt run per :func:`gt_share_key`.

    First every key that a task still to do needs is run at the true pose once (``stage="gt"``
    parts; a key whose gt rows a finished task already holds is read from the store instead),
    then each task's ``G_gt`` at its estimate. Each task is stored with its own copy of the
    shared gt rows (:func:`restamp_rows`), so the rows are those of an unshared run (apart from
    the copied wall times).
    """
    stage = "eval"
    t_stage = time.perf_counter()
    done = ctx.store.done_tasks()
    todo = [t for t in tasks if t.task_id not in done]
    ctx.summary.tasks_skipped[stage] = len(tasks) - len(todo)
    ctx.summary.tasks_run.setdefault(stage, 0)
    keys = {gt_share_key(t): t for t in todo}  # one representative task per key
    donors = {gt_share_key(t): t.task_id for t in tasks if t.task_id in done}
    gt_rows: dict[EvalTask, pd.DataFrame] = {}
    reuse = {k: donors[k] for k in keys if k in donors}
    if reuse:
        stored = ctx.store.read(
            where={"task_id": sorted(set(reuse.values())), "stage": "gt"}, categorical=False
        )
        by_task = dict(iter(stored.groupby("task_id", sort=False)))
        for k, tid in reuse.items():
            gt_rows[k] = by_task.get(tid, empty_rows()).reset_index(drop=True)
    log.info(
        "%s: %d tasks (%d already done); %d shared gt runs (%d read from the store)",
        stage, len(tasks), len(tasks) - len(todo), len(keys), len(reuse),
    )  # fmt: skip
    size = max(1, ctx.chunk_trials)
    gt_groups = {
        k: [TaskPart(rep, g, "gt") for g in _split(rep.grasp_ids, size)]
        for k, rep in keys.items()
        if k not in gt_rows
    }
    failed_keys: dict[EvalTask, str] = {}
    for k, outs, error in ctx.gather("gt", gt_groups):
        if outs is None:
            failed_keys[k] = error or ""
            continue
        ctx.count_trials(outs)
        gt_rows[k] = pd.concat([o.rows for o in outs], ignore_index=True)
    est_groups: dict[str, list[TaskPart]] = {}
    by_id: dict[str, EvalTask] = {}
    for t in todo:
        k = gt_share_key(t)
        if k in failed_keys:
            ctx.fail(stage, t.task_id, failed_keys[k])
            continue
        rows = gt_rows[k]
        G_gt = tuple(sorted(int(i) for i in rows.loc[rows["outcome"] == "success", "grasp_id"]))
        by_id[t.task_id] = t
        est_groups[t.task_id] = [TaskPart(t, g, "est") for g in _split(G_gt, size)]
    for task_id, outs, error in ctx.gather(stage, est_groups):
        if outs is None:
            ctx.fail(stage, task_id, error or "")
            continue
        ctx.count_trials(outs)
        task = by_id[task_id]
        shared = restamp_rows(gt_rows[gt_share_key(task)], task)
        ctx.write(stage, task_id, pd.concat([shared, *(o.rows for o in outs)], ignore_index=True))
    ctx.summary.stage_wall_s[stage] = time.perf_counter() - t_stage
    log.info(
        "%s: %d tasks, %d shared gt runs done in %.1f s",
        stage, len(todo), len(gt_groups), time.perf_counter() - t_stage,
    )  # fmt: skip


def run_experiment(
    cfg: ExperimentConfig,
    *,
    executor: ExecutorName = "ray",
    workers: int | None = None,
    address: str | None = None,
    allow_mixed: bool = False,
    progress: Callable[[ProgressEvent], None] | None = None,
    ray_temp_dir: Path | None = None,
    chunk_trials: int = DEFAULT_CHUNK_TRIALS,
    share_gt: bool = True,
) -> RunSummary:
    """Plan and run every task of ``cfg`` that the store does not hold yet.

    Raises before any work when the store was made with different results-changing settings
    (``allow_mixed`` to add to it anyway), when another run holds the store
    (:class:`~graspbench_core.store.StoreInUseError`), or when a file the config names is
    missing.
    Tasks are run in parts of about ``chunk_trials`` trials (the stored rows do not depend on it).
    ``share_gt`` runs the gt trials of an (instance, gripper, library) once for every estimator
    and condition that needs them (:func:`gt_share_key`); ``False`` runs them in each evaluation
    task, as before (the same rows, apart from wall times: for comparisons).
    """
    if chunk_trials < 1:
        raise ValueError(f"chunk_trials: expected a positive number, got {chunk_trials}")
    t_start = time.perf_counter()
    store = ResultsStore.open(
        cfg.store,
        config_hash=config_hash(cfg),
        settings=cfg.results_changing_settings(),
        allow_mixed=allow_mixed,
    )
    grippers_dir = str(cfg.gripper_assets) if cfg.gripper_assets else None
    expected = _expected_tasks(store)
    if executor == "ray" and expected != 0:
        session = ray_session(workers=workers, address=address, temp_dir=ray_temp_dir)
    elif executor == "process":
        warm = functools.partial(_warm_worker, tuple((g, grippers_dir) for g in cfg.grippers))
        session = process_session(workers=workers, warm_up=warm, tasks=expected)
    else:  # serial, or Ray for a complete store (started by a stage only if it has work)
        session = contextlib.nullcontext()
    summary = RunSummary()
    ctx = _StageRun(
        store=store,
        summary=summary,
        executor=executor,
        workers=workers,
        address=address,
        temp_dir=ray_temp_dir,
        progress=progress,
        t_start=t_start,
        chunk_trials=chunk_trials,
    )
    lock = store.run_lock()  # one run per store: a second one refuses, naming the first
    with (
        lock,
        session,
        cf.ThreadPoolExecutor(1, thread_name_prefix="graspbench-plan") as planner,
    ):
        # One worker pool (or Ray instance) for both stages; the workers start while the
        # dataset is read here.
        dataset = BopDataset(cfg.dataset_root, split=cfg.split)
        lib_tasks = plan_library_tasks(cfg, dataset)
        # Matching estimates and their pose errors does not need the libraries: it runs here
        # while the workers build them (inline when the trials run in this process).
        if executor == "serial":
            matched: cf.Future = cf.Future()
            matched.set_result(match_instances(cfg, dataset))
        else:
            matched = planner.submit(match_instances, cfg, dataset)
        log.info(
            "planned %d library tasks in %.1f s", len(lib_tasks), time.perf_counter() - t_start
        )
        _run_stage("library", lib_tasks, ctx)
        t_plan = time.perf_counter()
        eval_tasks, summary.missed_instances = plan_eval_tasks(
            cfg,
            dataset,
            _library_successes(store),
            matched=matched.result(),
            fragile=_library_successes(store, robust=False),
        )
        log.info(
            "planned %d evaluation tasks in %.1f s", len(eval_tasks), time.perf_counter() - t_plan
        )
        store.write_plan(
            [t.task_id for t in lib_tasks] + [t.task_id for t in eval_tasks],
            instances=instance_counts(cfg, dataset, matched.result()[0]),
        )
        # An evaluation needs its library: tasks whose library failed wait for a rerun.
        done = store.done_tasks()
        ready = [t for t in eval_tasks if _library_of(t) in done]
        summary.blocked = len(eval_tasks) - len(ready)
        # The candidate sets the evaluations to run need: a damaged one is sampled again first.
        needed = {_library_of(t) for t in ready if t.task_id not in done}
        _sample_missing([t for t in lib_tasks if t.task_id in needed], store, summary, **ctx.run)
        if share_gt:
            _run_eval_shared(ready, ctx)
        else:
            _run_stage("eval", ready, ctx)
        # Merge the per-task files into segments: reports and status read a few files.
        t_compact = time.perf_counter()
        store.compact()
        log.info("compacted the store in %.1f s", time.perf_counter() - t_compact)
    summary.wall_s = time.perf_counter() - t_start
    return summary


def _expected_tasks(store: ResultsStore) -> int | None:
    """Tasks of the saved plan not done yet (None without a plan): with 0 no worker is started
    up front (a stage that finds work after all starts them)."""
    planned = store.planned_tasks()
    if planned is None:
        return None
    return len(set(planned) - store.done_tasks())


def _library_of(task: EvalTask) -> str:
    return library_task_id(mesh_source=task.mesh_source, gripper=task.gripper, obj_id=task.obj_id)
