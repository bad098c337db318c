"""SYNTHETIC TEST INPUT, not results: schema-valid results rows with made-up outcomes.

For the store, statistics and figure tests and the figure and store benchmarks, which need many
rows fast (nothing here is simulated; a figure drawn from these rows shows no finding). The rows
follow :mod:`graspbench_core.results_schema` exactly, so the store accepts them.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .results_schema import COLUMNS, to_table
from .vocabulary import planned_on

__all__ = ["synthetic_rows"]


def synthetic_rows(
    *,
    seed: int = 0,
    obj_ids: tuple[int, ...] = (1, 2, 3),
    grippers: tuple[str, ...] = ("franka", "robotiq_2f_85"),
    recon_methods: tuple[str, ...] = ("recon_a",),
    estimators: tuple[tuple[str, str], ...] = (("est_gt", "gt"), ("est_recon", "recon_a")),
    n_candidates: int = 40,
    instances_per_obj: int = 2,
) -> pd.DataFrame:
    """SYNTHETIC TEST INPUT, not results: schema-valid rows with made-up outcomes.

    For store tests, figure tests and the figure benchmark only (nothing here is simulated).
    Library rows for every (mesh source, gripper, object) with ``n_candidates`` each; for every
    estimator ``(name, reference mesh)`` the conditions it serves (``gt->gt`` for a ``gt`` mesh,
    ``gt->recon`` and ``recon->recon`` for a reconstruction), gt rows for every library success and
    est rows for every gt success, with est success falling with the made-up translation error.
    One task per (mesh, gripper, object) and per (condition, estimator, gripper, instance).
    """
    rng = np.random.default_rng(seed)
    parts: list[dict[str, np.ndarray]] = []
    mesh_sources = ("gt", *recon_methods)
    diameter = {o: 80.0 + 17.0 * (o % 7) for o in obj_ids}
    symmetric = {o: o % 3 == 0 for o in obj_ids}
    fail_outcomes = np.array(["slipped", "no_contact", "collision", "error"])
    fail_p = np.array([0.4, 0.3, 0.28, 0.02])
    phase_of = {
        "success": "hold",
        "slipped": "lift",
        "no_contact": "close",
        "collision": "approach",
    }
    phase_of["error"] = "lift"

    def outcomes(p_success: np.ndarray) -> np.ndarray:
        ok = rng.random(p_success.shape) < p_success
        fail = rng.choice(fail_outcomes, size=p_success.shape, p=fail_p)
        return np.where(ok, "success", fail)

    def block(n: int, **cols: object) -> dict[str, np.ndarray]:
        out = {name: np.broadcast_to(np.asarray(v), (n,)).copy() for name, v in cols.items()}
        oc = out["outcome"]
        out["phase"] = np.vectorize(phase_of.get, otypes=[object])(oc) if n else oc
        out["error_reason"] = np.where(oc == "error", "synthetic: non-finite state", "")
        out["reason"] = np.char.add("synthetic: ", oc.astype(str)) if n else oc.astype(str)
        out["slip_mm"] = rng.uniform(0.0, 10.0, n)
        out["slip_deg"] = rng.uniform(0.0, 10.0, n)
        out["detected"] = np.ones(n, dtype=bool)
        out["collision_free"] = np.zeros(n, dtype=bool)
        out["object_mass_kg"] = np.full(n, 0.2)
        out["n_steps"] = rng.integers(200, 1200, n).astype(np.int32)
        out["sim_time_s"] = out["n_steps"] / 240.0
        out["wall_time_s"] = out["sim_time_s"] * rng.uniform(0.01, 0.05, n)
        out["width_m"] = rng.uniform(0.01, 0.08, n)
        out["settings_hash"] = np.full(n, "synthetic")
        out["seed"] = np.full(n, seed, dtype=np.int64)
        out["robust"] = np.ones(n, dtype=bool)
        return out

    nan = np.nan
    library_success: dict[tuple[str, str, int], np.ndarray] = {}
    for mi, mesh in enumerate(mesh_sources):
        for gi, gripper in enumerate(grippers):
            for obj in obj_ids:
                p = np.full(n_candidates, 0.15 + 0.7 * ((obj * 7 + gi * 3 + mi) % 10) / 10)
                oc = outcomes(p)
                library_success[(mesh, gripper, obj)] = np.flatnonzero(oc == "success")
                parts.append(
                    block(
                        n_candidates,
                        task_id=f"library/{mesh}/{gripper}/{obj}",
                        stage="library",
                        condition="",
                        estimator="",
                        obj_id=obj,
                        gripper=gripper,
                        gripper_model_source="real",
                        mesh_source=mesh,
                        est_mesh="",
                        scene_id=-1,
                        im_id=-1,
                        inst=-1,
                        grasp_id=np.arange(n_candidates),
                        outcome=oc,
                        te_mm=nan,
                        re_deg=nan,
                        add_mm=nan,
                        adi_mm=nan,
                        mssd_mm=nan,
                        mspd_px=nan,
                        diameter_mm=diameter[obj],
                        symmetric=symmetric[obj],
                    )
                )
    instances = [
        (48 + j, 1 + obj, obj, j) for obj in obj_ids for j in range(instances_per_obj)
    ]  # (scene_id, im_id, obj_id, inst)
    for est_name, est_mesh in estimators:
        conditions = ("gt->gt",) if est_mesh == "gt" else ("gt->recon", "recon->recon")
        errors = {}
        for key in instances:
            te = float(rng.lognormal(2.5, 0.8))
            re = float(rng.lognormal(1.0, 0.8))
            add = te + 0.3 * re * diameter[key[2]] / 10
            adi = add * (0.5 if symmetric[key[2]] else 0.9)
            errors[key] = (te, re, add, adi, max(add, adi) * 1.1, te * 0.8 + re)
        for condition in conditions:
            mesh = planned_on(condition, est_mesh)
            for gripper in grippers:
                for key in instances:
                    scene_id, im_id, obj, inst = key
                    grasps = library_success[(mesh, gripper, obj)]
                    gt_oc = outcomes(np.full(len(grasps), 0.85))
                    gt_ok = grasps[gt_oc == "success"]
                    te, re, add, adi, mssd, mspd = errors[key]
                    est_oc = outcomes(np.full(len(gt_ok), float(np.exp(-te / 40.0))))
                    common = dict(
                        task_id=(
                            f"eval/{condition}/{est_name}/{gripper}/{scene_id}/{im_id}/{obj}/{inst}"
                        ),
                        condition=condition,
                        estimator=est_name,
                        obj_id=obj,
                        gripper=gripper,
                        gripper_model_source="real",
                        mesh_source=mesh,
                        est_mesh=est_mesh,
                        scene_id=scene_id,
                        im_id=im_id,
                        inst=inst,
                        te_mm=te,
                        re_deg=re,
                        add_mm=add,
                        adi_mm=adi,
                        mssd_mm=mssd,
                        mspd_px=mspd,
                        diameter_mm=diameter[obj],
                        symmetric=symmetric[obj],
                    )
                    parts.append(
                        block(len(grasps), stage="gt", grasp_id=grasps, outcome=gt_oc, **common)
                    )
                    parts.append(
                        block(len(gt_ok), stage="est", grasp_id=gt_ok, outcome=est_oc, **common)
                    )
    data = {name: np.concatenate([p[name] for p in parts]) for name in COLUMNS}
    return to_table(data).to_pandas()
