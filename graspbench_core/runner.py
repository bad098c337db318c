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

This module schedules: it splits tasks into parts, sends them to the executor and writes what
comes back. The task values and their planning are :mod:`graspbench_core.tasks`; what a worker
does with a part is :mod:`graspbench_core.task_execution`.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import functools
import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from .bop import BopDataset
from .config import ExperimentConfig, config_hash
from .executors import (
    DEFAULT_NODE_LOSS_TIMEOUT_S,
    ExecutorName,
    process_session,
    ray_session,
    run_tasks,
)
from .grasps import read_cached_candidates
from .results_schema import empty_rows
from .store import ResultsStore
from .task_execution import (
    TaskOutput,
    TaskPart,
    execute_part,
    restamp_rows,
    sample_task_grasps,
    warm_worker,
)
from .tasks import (
    EvalTask,
    LibraryTask,
    gt_share_key,
    instance_counts,
    library_successes,
    library_task_of,
    match_instances,
    plan_eval_tasks,
    plan_library_tasks,
)

__all__ = ["DEFAULT_CHUNK_TRIALS", "ProgressEvent", "RunSummary", "run_experiment"]

log = logging.getLogger(__name__)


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


# ------------------------------------------------------------------------------- running


DEFAULT_CHUNK_TRIALS = 16
"""Trials per work unit: tasks are split into parts of about this many trials so that workers
stay busy to the end of a stage (load balance) and progress is smooth; a task is stored only
when all its parts are back, so resuming still works per task."""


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
            assert outcome.result is not None  # no error: the task returned its size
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
    node_loss_timeout_s: float = DEFAULT_NODE_LOSS_TIMEOUT_S

    @property
    def run(self) -> dict[str, Any]:
        return dict(
            executor=self.executor, workers=self.workers, address=self.address,
            temp_dir=self.temp_dir, node_loss_timeout_s=self.node_loss_timeout_s,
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
        for outcome in run_tasks(execute_part, parts, **self.run):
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
                assert outcome.result is not None  # no error: the part returned its output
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
    node_loss_timeout_s: float = DEFAULT_NODE_LOSS_TIMEOUT_S,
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
    On a Ray cluster that has had no node with CPUs for ``node_loss_timeout_s`` while tasks
    wait, :class:`~graspbench_core.executors.ClusterLostError` is raised: the tasks finished
    before are stored, and the same call resumes once nodes are back.
    """
    if chunk_trials < 1:
        raise ValueError(f"chunk_trials: expected a positive number, got {chunk_trials}")
    t_start = time.perf_counter()
    store = ResultsStore.open(
        cfg.store,
        config_hash=config_hash(cfg),
        settings=cfg.store_settings(),
        allow_mixed=allow_mixed,
        clean_temp=False,  # a run's first write, under its lock (ResultsStore.run_lock)
    )
    grippers_dir = str(cfg.gripper_assets) if cfg.gripper_assets else None
    expected = _expected_tasks(store)
    if executor == "ray" and expected != 0:
        session = ray_session(workers=workers, address=address, temp_dir=ray_temp_dir)
    elif executor == "process":
        warm = functools.partial(warm_worker, tuple((g, grippers_dir) for g in cfg.grippers))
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
        node_loss_timeout_s=node_loss_timeout_s,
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
        choices, gripper_of = (
            _best_gripper_choice(cfg, store, lib_tasks)
            if cfg.evaluation_gripper == "best"
            else ([], None)
        )
        eval_tasks, summary.missed_instances = plan_eval_tasks(
            cfg,
            dataset,
            library_successes(store),
            matched=matched.result(),
            fragile=library_successes(store, robust=False),
            gripper_of=gripper_of,
        )
        log.info(
            "planned %d evaluation tasks in %.1f s", len(eval_tasks), time.perf_counter() - t_plan
        )
        store.write_plan(
            [t.task_id for t in lib_tasks] + [t.task_id for t in eval_tasks],
            instances=instance_counts(cfg, dataset, matched.result()[0]),
            gripper_choice=choices,
        )
        # An evaluation needs its library: tasks whose library failed wait for a rerun.
        done = store.done_tasks()
        ready = [t for t in eval_tasks if library_task_of(t) in done]
        summary.blocked = len(eval_tasks) - len(ready)
        # The candidate sets the evaluations to run need: a damaged one is sampled again first.
        needed = {library_task_of(t) for t in ready if t.task_id not in done}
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


def _best_gripper_choice(
    cfg: ExperimentConfig, store: ResultsStore, lib_tasks: list[LibraryTask]
) -> tuple[list[dict[str, Any]], dict[tuple[str, int], str]]:
    """``[evaluation] gripper = "best"``: the gripper each (planning mesh, object) is evaluated
    with, from its stored libraries (:func:`~graspbench_core.gripper_study.choose_best_grippers`);
    an object whose libraries are not all done yet gets none (its evaluations wait)."""
    from .gripper_study import choose_best_grippers

    done = store.done_tasks()
    sources = list(dict.fromkeys(e.planned_on for e in cfg.evaluations()))
    complete = [
        o
        for o in cfg.objects
        if all(t.task_id in done for t in lib_tasks if t.obj_id == o and t.mesh_source in sources)
    ]
    incomplete = sorted(set(cfg.objects) - set(complete))
    if incomplete:
        log.warning("objects %s: a library is missing, their evaluations wait", incomplete)
    rows = store.read(where={"stage": "library"}) if complete else None
    choices = (
        choose_best_grippers(
            rows,
            mesh_sources=sources,
            objects=complete,
            grippers=list(cfg.grippers),
            no_candidates=store.libraries_without_candidates(),
        )
        if rows is not None
        else []
    )
    for c in choices:
        log.info("object %s (%s): evaluated with %s (%s)", c["obj_id"], c["mesh_source"],
                 c["gripper"], c["why"])  # fmt: skip
    return choices, {(str(c["mesh_source"]), int(c["obj_id"])): str(c["gripper"]) for c in choices}
