"""The experiment's tasks: the values a worker runs and how a config becomes them.

- :class:`LibraryTask`: build the grasp library of one (mesh source, gripper, object);
  :func:`plan_library_tasks` makes one per combination of the config.
- :class:`EvalTask`: one GT instance's library grasps at the true pose, then the survivors at the
  estimate; :func:`match_instances` pairs every GT instance with its estimate and pose errors (no
  library needed), :func:`plan_eval_tasks` makes the tasks once the libraries are known.
- :func:`gt_share_key`: what the gt trials of an evaluation task depend on (tasks with one key
  share one gt run).

Tasks are frozen, picklable values (paths as strings, poses as flat tuples): they travel to
process and Ray workers as they are. :mod:`graspbench_core.task_execution` runs them;
:mod:`graspbench_core.runner` schedules them and writes the store.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, SupportsInt, cast

import numpy as np
from numpy.typing import NDArray

from .bop import BopDataset, InstanceMatch, distance_problems, match_estimates, read_results
from .bop.dataset import Instance
from .config import ExperimentConfig
from .grasps import store_candidates_path
from .pose_errors import ModelErrorContext, compute_pose_errors
from .protocol import candidate_seed, instance_task_id
from .results_schema import POSE_ERROR_COLUMNS
from .store import ResultsStore, library_task_id

__all__ = [
    "EvalTask",
    "LibraryTask",
    "MatchedInstance",
    "gt_share_key",
    "instance_counts",
    "library_successes",
    "library_task_of",
    "match_instances",
    "plan_eval_tasks",
    "plan_library_tasks",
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
        matches = match_estimates(instances, estimates_cache[key])
        _refuse_unit_errors(matches, est_spec.results)
        for match in matches:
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


def _refuse_unit_errors(matches: list[InstanceMatch], source: Path) -> None:
    problems = distance_problems(matches, source=source)
    if problems:
        more = f" (and {len(problems) - 1} more rows)" if len(problems) > 1 else ""
        raise ValueError(problems[0] + more)


def plan_eval_tasks(
    cfg: ExperimentConfig,
    dataset: BopDataset,
    library_successes: dict[tuple[str, str, int], tuple[int, ...]],
    *,
    matched: tuple[list[MatchedInstance], int] | None = None,
    fragile: dict[tuple[str, str, int], tuple[int, ...]] | None = None,
    gripper_of: dict[tuple[str, int], str] | None = None,
) -> tuple[list[EvalTask], int]:
    """Evaluation tasks for every (condition, estimator, gripper, matched GT instance).

    ``library_successes[(mesh_source, gripper, obj_id)]`` are the successful candidate ids;
    ``matched`` is :func:`match_instances`' answer when already computed; ``fragile`` the
    library's knife-edge grasps per key (``robust = False`` rows); ``gripper_of[(mesh_source,
    obj_id)]``, when given, the one gripper each object is evaluated with (``[evaluation]
    gripper = "best"``) instead of every configured gripper.
    Returns the tasks and the number of (evaluation, instance) pairs without an estimate.
    """
    matches, missed = matched if matched is not None else match_instances(cfg, dataset)
    grippers_dir = str(cfg.gripper_assets) if cfg.gripper_assets else None
    tasks: list[EvalTask] = []
    for m in matches:
        inst = m.instance
        info = dataset.info(inst.obj_id)
        chosen = None if gripper_of is None else gripper_of.get((m.planned_on, inst.obj_id))
        if gripper_of is not None and chosen is None:
            continue  # its libraries are not all done: no best gripper yet
        for gripper in cfg.grippers if chosen is None else (chosen,):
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


def library_successes(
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
            # a group key's obj_id is a value of the integer column (stubs: Hashable)
            out[(str(source), str(gripper), int(cast(SupportsInt, obj_id)))] = tuple(
                sorted(int(g) for g in grp["grasp_id"])
            )
    return out


def library_task_of(task: EvalTask) -> str:
    return library_task_id(mesh_source=task.mesh_source, gripper=task.gripper, obj_id=task.obj_id)
