"""Per-client selection state and its resolution into poses, errors and grasps (no GUI here).

A :class:`Selection` is what one browser has chosen (image, instance, gripper, estimator,
condition, grasp, what-if error, filter). :func:`resolve` turns it into a :class:`Resolved`
view of the data: the instance, the estimated pose, the pose chain, the BOP pose errors and the
grasp candidates, plus the problems that affect this selection (missing estimate, mesh,
gripper...). Everything is testable without a browser.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from app.model.data import WHAT_IF, InspectorData
from app.model.poses import ScenePoses, scene_poses, what_if_T_c2o
from graspbench_core.bop import Instance
from graspbench_core.grasps import GraspSet
from graspbench_core.pose_errors import PoseErrors
from graspbench_core.vocabulary import TRIAL_OUTCOMES, condition_of

__all__ = [
    "FILTERS",
    "GraspOutcomes",
    "Resolved",
    "Selection",
    "filter_grasps",
    "resolve",
    "store_condition",
]

log = logging.getLogger(__name__)

ExecuteAt = Literal["est", "gt"]

FILTERS: tuple[str, ...] = (
    "all",
    *TRIAL_OUTCOMES,
    "untested",
    "gt success -> est fail",
    "gt success -> est success",
    "gt fail",
)
"""Grasp filters: by the outcome at the executed pose, or by the gt → est transition."""


@dataclass(frozen=True)
class Selection:
    """What one client has chosen. Replace fields with :func:`dataclasses.replace`."""

    image: tuple[int, int] | None = None
    """``(scene_id, im_id)``."""
    inst: int = 0
    """Index of the instance in the image's ``scene_gt.json`` list."""
    gripper: str = "franka"
    estimator: str = WHAT_IF
    """An estimator name (``InspectorData.estimators``) or :data:`~app.model.data.WHAT_IF`."""
    condition: str = "gt->gt"
    """``planned->estimated`` mesh sources (``gt->gt``, ``gt->nerfacto``, ...)."""
    grasp: int = 0
    """Index (``grasp_id``) in the candidate set of (planning mesh, gripper, object)."""
    what_if_t_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    what_if_r_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """The what-if error in the object frame (mm, deg: ``T_c2o = T_c2o_gt @ E``)."""
    what_if: bool = False
    """What-if mode: the estimate is the GT pose plus the what-if error (the estimator and
    condition stay chosen: the sliders start at that estimator's error)."""
    grasp_filter: str = "all"
    execute_at: ExecuteAt = "est"

    def with_(self, **changes: object) -> Selection:
        return replace(self, **changes)  # type: ignore[arg-type]

    @property
    def is_what_if(self) -> bool:
        """The estimate is a what-if pose (the mode, or the pseudo-estimator of a dataset
        without estimates), not an estimator's result."""
        return self.what_if or self.estimator == WHAT_IF


@dataclass(frozen=True)
class Resolved:
    """A selection resolved against the data."""

    selection: Selection
    instance: Instance | None = None
    instances: tuple[Instance, ...] = ()
    T_c2o_est: NDArray[np.float64] | None = None
    """The estimated (or what-if) pose, None when the estimator missed this instance."""
    score: float | None = None
    poses: ScenePoses | None = None
    errors: PoseErrors | None = None
    plan_mesh: str = "gt"
    """Mesh the grasps were planned on."""
    est_mesh: str = "gt"
    """Mesh the pose was estimated against (what the red object shows)."""
    grasps: GraspSet | None = None
    problems: tuple[str, ...] = field(default_factory=tuple)
    estimate_error: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    """The chosen estimator's own error ``(t_mm, r_deg)`` in the what-if sliders' terms
    (:func:`error_of`), None without an estimate; also in what-if mode (where the sliders
    start and "Reset" returns)."""

    @property
    def T_o2g(self) -> NDArray[np.float64] | None:
        g, i = self.grasps, self.selection.grasp
        if g is None or not (0 <= i < len(g)):
            return None
        return g.T_o2g[i]

    @property
    def width_m(self) -> float | None:
        g, i = self.grasps, self.selection.grasp
        if g is None or not (0 <= i < len(g)):
            return None
        return float(g.width_m[i])

    @property
    def T_w2g_exec(self) -> NDArray[np.float64] | None:
        """TCP pose the trial executes: ``T_w2g_est`` (or ``T_w2g_gt`` when asked)."""
        if self.poses is None:
            return None
        if self.selection.execute_at == "gt":
            return self.poses.T_w2g_gt
        return self.poses.T_w2g_est

    def trial_key(self) -> tuple[object, ...]:
        """What determines a trial's result (for caching live outcomes)."""
        s = self.selection
        T = self.T_w2g_exec
        return (
            s.image,
            s.inst,
            s.gripper,
            self.plan_mesh,
            s.grasp,
            None if T is None else tuple(np.round(T, 9).ravel().tolist()),
        )


def store_condition(condition: str) -> str:
    """The store's condition (``gt->gt``, ``gt->recon``, ``recon->recon``) of a page condition
    (``planned->estimated`` mesh sources: ``gt->nerfacto``, ``nerfacto->nerfacto``)."""
    return condition_of(*_split_condition(condition))


def _split_condition(condition: str) -> tuple[str, str]:
    plan, _, est = condition.partition("->")
    return (plan or "gt"), (est or "gt")


def resolve(data: InspectorData, sel: Selection) -> Resolved:
    """Resolve ``sel`` against ``data``. Never raises for bad data: problems are collected."""
    problems: list[str] = []
    if sel.image is None or data.dataset is None:
        return Resolved(selection=sel, problems=("no image selected",))
    try:
        instances = tuple(data.image_instances(*sel.image))
    except (FileNotFoundError, ValueError) as exc:
        return Resolved(selection=sel, problems=(f"image {sel.image}: {exc}",))
    if not instances:
        return Resolved(selection=sel, problems=(f"image {sel.image}: no instances",))
    if not (0 <= sel.inst < len(instances)):
        sel = sel.with_(inst=0)
    inst = instances[sel.inst]

    plan_mesh, est_mesh = _split_condition(sel.condition)
    score = None
    T_c2o_est: NDArray[np.float64] | None
    est_error: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    if sel.estimator == WHAT_IF:
        T_c2o_est = what_if_T_c2o(inst.T_c2o_gt, sel.what_if_t_mm, sel.what_if_r_deg)
        plan_mesh, est_mesh = "gt", "gt"
    elif sel.what_if:  # the chosen estimator's condition, its pose replaced by GT + error
        T_c2o_est = what_if_T_c2o(inst.T_c2o_gt, sel.what_if_t_mm, sel.what_if_r_deg)
        src = data.source(sel.estimator, sel.condition)
        est = data.estimate_for(src.name, inst) if src is not None else None
        est_error = None if est is None else error_of(inst.T_c2o_gt, est.T_c2o)
    else:
        src = data.source(sel.estimator, sel.condition)
        est = data.estimate_for(src.name, inst) if src is not None else None
        if src is None:
            problems.append(f"{sel.estimator}: no results file for condition {sel.condition}")
            T_c2o_est = None
        elif est is None:
            problems.append(
                f"{sel.estimator}: no estimate for object {inst.obj_id} in scene "
                f"{inst.scene_id} image {inst.im_id} (missed instance)"
            )
            T_c2o_est = None
        else:
            T_c2o_est, score = est.T_c2o, est.score
            est_error = error_of(inst.T_c2o_gt, est.T_c2o)
        if src is not None and src.est_mesh not in (*data.recon_dirs, "gt"):
            est_mesh = "gt"  # the reconstruction is not available: show the GT mesh

    errors = None
    poses = None
    if T_c2o_est is not None:
        try:
            errors = data.pose_errors(inst, T_c2o_est)
        except (FileNotFoundError, ValueError) as exc:
            problems.append(f"pose errors: {exc}")

    grasps = None
    try:
        grasps = data.grasps(plan_mesh, sel.gripper, inst.obj_id)
        if len(grasps) == 0:
            problems.append(f"{sel.gripper} on {plan_mesh} obj {inst.obj_id}: no grasp candidates")
        elif not (0 <= sel.grasp < len(grasps)):
            sel = sel.with_(grasp=min(max(sel.grasp, 0), len(grasps) - 1))
    except (FileNotFoundError, ValueError, RuntimeError) as exc:
        problems.append(f"grasps ({sel.gripper}, {plan_mesh} mesh, obj {inst.obj_id}): {exc}")

    if T_c2o_est is not None:
        T_o2g = None
        if grasps is not None and 0 <= sel.grasp < len(grasps):
            T_o2g = grasps.T_o2g[sel.grasp]
        poses = scene_poses(inst.T_w2c, inst.T_c2o_gt, T_c2o_est, T_o2g)
    return Resolved(
        selection=sel,
        instance=inst,
        instances=instances,
        T_c2o_est=T_c2o_est,
        score=score,
        poses=poses,
        errors=errors,
        plan_mesh=plan_mesh,
        est_mesh=est_mesh,
        grasps=grasps,
        problems=tuple(problems),
        estimate_error=est_error,
    )


def error_of(
    T_c2o_gt: NDArray[np.float64], T_c2o_est: NDArray[np.float64]
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """The estimate's error as the what-if sliders hold it: ``E = inv(T_c2o_gt) @ T_c2o_est``
    in the object frame, as ``(t_mm, r_deg)`` (extrinsic x, y, z angles)."""
    from scipy.spatial.transform import Rotation

    E = np.linalg.inv(np.asarray(T_c2o_gt, dtype=np.float64)) @ np.asarray(T_c2o_est)
    t = tuple(float(v) for v in E[:3, 3] * 1e3)
    r = tuple(float(v) for v in Rotation.from_matrix(E[:3, :3]).as_euler("xyz", degrees=True))
    return t, r  # type: ignore[return-value]


@dataclass
class GraspOutcomes:
    """Known outcomes per grasp id: at the canonical pose (the library stage), at the GT and
    at the executed (estimated) pose."""

    library: dict[int, str] = field(default_factory=dict)
    gt: dict[int, str] = field(default_factory=dict)
    est: dict[int, str] = field(default_factory=dict)

    def at(self, grasp_id: int, where: ExecuteAt) -> str | None:
        return (self.est if where == "est" else self.gt).get(grasp_id)


def filter_grasps(n: int, outcomes: GraspOutcomes, grasp_filter: str) -> NDArray[np.int64]:
    """Grasp ids among ``range(n)`` that pass ``grasp_filter`` (one of :data:`FILTERS`)."""
    ids = np.arange(n)
    if grasp_filter == "all":
        return ids
    est = np.array([outcomes.est.get(i, "") for i in range(n)], dtype=object)
    gt = np.array([outcomes.gt.get(i, "") for i in range(n)], dtype=object)
    if grasp_filter == "untested":
        return ids[est == ""]
    if grasp_filter == "gt success -> est fail":
        return ids[(gt == "success") & (est != "") & (est != "success")]
    if grasp_filter == "gt success -> est success":
        return ids[(gt == "success") & (est == "success")]
    if grasp_filter == "gt fail":
        return ids[(gt != "") & (gt != "success")]
    if grasp_filter in FILTERS:
        return ids[est == grasp_filter]
    raise ValueError(f"grasp filter {grasp_filter!r}: expected one of {FILTERS}")
