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

import numpy as np
import pandas as pd

from graspbench_core.results_schema import COLUMNS

from .data import WHAT_IF, InspectorData
from .replay import TrialOutcome, TrialRequest
from .state import GraspOutcomes, Resolved
from .trial_pool import TrialPool

__all__ = ["LiveRows", "evaluate_candidates", "trial_row"]


def _condition(r: Resolved) -> str:
    plan, est = r.plan_mesh, r.est_mesh
    if plan == "gt" and est == "gt":
        return "gt->gt"
    return "gt->recon" if plan == "gt" else "recon->recon"


def _result_float(out: TrialOutcome, name: str) -> float:
    value = getattr(out.result, name, None) if out.result is not None else None
    return float("nan") if value is None else float(value)


def trial_row(
    data: InspectorData,
    r: Resolved,
    out: TrialOutcome,
    *,
    stage: str,
    grasp_id: int,
    width_m: float,
) -> dict[str, Any]:
    """One results row (every column of the schema) for a live trial."""
    inst = r.instance
    assert inst is not None
    s = r.selection
    spec = data.gripper(s.gripper)
    info = data.dataset.info(inst.obj_id) if data.dataset is not None else None
    errs = r.errors
    library = stage == "library"
    row: dict[str, Any] = {
        "task_id": "live",
        "stage": stage,
        "condition": "" if library else _condition(r),
        "estimator": "" if library else s.estimator,
        "obj_id": inst.obj_id,
        "gripper": s.gripper,
        "gripper_model_source": spec.model_source,
        "mesh_source": r.plan_mesh,
        "est_mesh": "" if library else r.est_mesh,
        "scene_id": -1 if library else inst.scene_id,
        "im_id": -1 if library else inst.im_id,
        "inst": -1 if library else inst.inst,
        "grasp_id": grasp_id,
        "outcome": out.outcome,
        "phase": out.phase,
        "n_steps": out.n_steps,
        "sim_time_s": out.sim_time_s,
        "wall_time_s": out.wall_time_s,
        "error_reason": out.reason if out.outcome == "error" else "",
        "reason": out.reason,
        "slip_mm": _result_float(out, "displacement_m") * 1000.0,
        "slip_deg": _result_float(out, "rotation_deg"),
        "detected": True,
        "collision_free": bool(data.collision_free),
        "object_mass_kg": float(data.trial_settings(inst.obj_id).object_mass_kg),
        "diameter_mm": info.diameter_mm if info is not None else float("nan"),
        "symmetric": bool(
            info is not None
            and (len(info.symmetries_discrete) > 0 or len(info.symmetries_continuous) > 0)
        ),
        "width_m": width_m,
        "settings_hash": "live",
        "seed": data.seed,
    }
    for col, attr in (
        ("te_mm", "te_mm"),
        ("re_deg", "re_deg"),
        ("add_mm", "add_mm"),
        ("adi_mm", "adi_mm"),
        ("mssd_mm", "mssd_mm"),
        ("mspd_px", "mspd_px"),
    ):
        row[col] = float("nan") if (library or errs is None) else float(getattr(errs, attr))
    assert set(row) == set(COLUMNS), set(COLUMNS) ^ set(row)
    return row


class LiveRows:
    """Thread-safe accumulation of live result rows (one session)."""

    def __init__(self) -> None:
        self._rows: list[dict[str, Any]] = []
        self._frames: list[pd.DataFrame] = []
        self._lock = threading.Lock()

    def add_trial(self, data: InspectorData, r: Resolved, out: TrialOutcome) -> None:
        if r.instance is None or r.width_m is None or r.selection.estimator == WHAT_IF:
            return
        stage = "est" if r.selection.execute_at == "est" else "gt"
        row = trial_row(data, r, out, stage=stage, grasp_id=r.selection.grasp, width_m=r.width_m)
        with self._lock:
            self._rows.append(row)

    def extend(self, rows: pd.DataFrame) -> None:
        with self._lock:
            self._frames.append(rows)

    def frame(self) -> pd.DataFrame:
        """Every row so far (the last row wins for a repeated trial)."""
        with self._lock:
            parts = [*self._frames, pd.DataFrame(self._rows, columns=list(COLUMNS))]
        parts = [p for p in parts if len(p)]
        if not parts:
            return pd.DataFrame(columns=list(COLUMNS))
        df = pd.concat(parts, ignore_index=True)
        keys = ["stage", "condition", "estimator", "obj_id", "gripper", "mesh_source"]
        keys += ["est_mesh", "scene_id", "im_id", "inst", "grasp_id"]
        return df.drop_duplicates(keys, keep="last").reset_index(drop=True)


def evaluate_candidates(
    data: InspectorData,
    r: Resolved,
    *,
    pool: TrialPool,
    progress: Callable[[int, int], None] | None = None,
    cancelled: Callable[[], bool] = lambda: False,
) -> tuple[pd.DataFrame, GraspOutcomes]:
    """Every candidate of ``r`` at the canonical pose, the GT pose and (the GT successes, as
    PROTOCOL.md's ``S_est``) the estimated pose. Returns the rows and the per-grasp outcomes."""
    if r.instance is None or r.grasps is None or r.poses is None:
        raise ValueError("nothing to evaluate: " + "; ".join(r.problems))
    spec = data.gripper(r.selection.gripper)
    phys = data.gt_mesh(r.instance.obj_id)
    plan = data.mesh(r.plan_mesh, r.instance.obj_id)
    g = r.grasps
    n = len(g)
    rows: list[dict[str, Any]] = []
    outcomes = GraspOutcomes()
    total = 3 * n
    done = 0

    settings = data.trial_settings(r.instance.obj_id)

    def run(stage: str, mesh: Any, T_w2o: np.ndarray, T_w2g: np.ndarray, i: int) -> Any:
        req = TrialRequest(
            spec=spec,
            mesh=mesh,
            T_w2o=T_w2o,
            T_w2g=T_w2g,
            width_m=float(g.width_m[i]),
            mesh_key=f"{'plan' if stage == 'library' else 'gt'}:{r.plan_mesh}:{r.instance.obj_id}",
            settings=settings,  # the batch runner's protocol: rows comparable with a store's
        )
        return pool.submit(req, interactive=False)  # never ahead of a Run trial click

    eye = np.eye(4)
    lib_jobs = [run("library", plan, eye, g.T_o2g[i], i) for i in range(n)]
    gt_jobs = [
        run("gt", phys, r.poses.T_w2o_gt, r.poses.T_w2o_gt @ g.T_o2g[i], i) for i in range(n)
    ]
    for stage, jobs in (("library", lib_jobs), ("gt", gt_jobs)):
        for i, job in enumerate(jobs):
            if cancelled():
                for j in lib_jobs + gt_jobs:
                    j.cancel()
                raise RuntimeError("cancelled")
            job.done.wait()
            out = job.outcome or TrialOutcome("error", "", 0, 0.0, 0.0, reason=job.error or "")
            rows.append(
                trial_row(data, r, out, stage=stage, grasp_id=i, width_m=float(g.width_m[i]))
            )
            if stage == "gt":
                outcomes.gt[i] = out.outcome
            done += 1
            if progress is not None:
                progress(done, total)
    est_ids = [i for i in range(n) if outcomes.gt.get(i) == "success"]
    est_jobs = {
        i: run("est", phys, r.poses.T_w2o_gt, r.poses.T_w2o_est @ g.T_o2g[i], i) for i in est_ids
    }
    total = 2 * n + len(est_ids)
    for i, job in est_jobs.items():
        job.done.wait()
        out = job.outcome or TrialOutcome("error", "", 0, 0.0, 0.0, reason=job.error or "")
        rows.append(trial_row(data, r, out, stage="est", grasp_id=i, width_m=float(g.width_m[i])))
        outcomes.est[i] = out.outcome
        done += 1
        if progress is not None:
            progress(done, total)
    return pd.DataFrame(rows, columns=list(COLUMNS)), outcomes
