"""The inspector's tolerance sweep: the selected grasp at its estimate's error scaled 0 to 2x (or
along one axis), run on the trial pool with the experiment's trial settings (its figure:
:func:`app.view.panels.whatif.sweep_figure`).

The sweep itself is the core's :func:`graspbench_core.tolerance.tolerance_sweep` (what
``graspbench tolerance`` runs), given an executor that submits its trials to the pool: at 1x it
is the stored est trial of the grasp.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from app.model.data import InspectorData
from app.model.state import Resolved
from app.workers.jobs import TrialRequest
from app.workers.trial_pool import TrialPool
from graspbench_core.tolerance import AXES, ToleranceSweep, axis_error, tolerance_sweep

__all__ = ["SWEEP_STEPS", "SweepRefusedError", "run_sweep"]

SWEEP_STEPS = 11
"""Trials of one sweep."""
AXIS_AMPLITUDE = {"t": 50.0, "r": 45.0}
"""How far (mm / deg) an axis sweep goes: the what-if sliders' range."""


class SweepRefusedError(ValueError):
    """Why the selection cannot be swept (said on the page)."""


def _error(r: Resolved, along: str) -> tuple[np.ndarray, float]:
    """The error to scale and the largest multiple, or why not."""
    s = r.selection
    if s.is_what_if:
        raise SweepRefusedError(
            "a sweep follows an estimator's error: turn what-if mode off (Reset to the "
            "estimate), or move the sliders and press Run trial"
        )
    if r.instance is None or r.T_o2g is None or r.width_m is None:
        raise SweepRefusedError("no grasp selected: " + "; ".join(r.problems))
    if along in AXES:
        return axis_error(along, AXIS_AMPLITUDE[along[0]]), 1.0
    if r.T_c2o_est is None:
        raise SweepRefusedError(
            f"{s.estimator} missed this instance: it has no error to scale (sweep along an "
            "axis instead)"
        )
    E = np.linalg.inv(r.instance.T_c2o_gt) @ r.T_c2o_est
    if np.allclose(E, np.eye(4), atol=1e-9):
        raise SweepRefusedError("the estimate equals the GT pose: nothing to scale (sweep an axis)")
    return E, 2.0


def run_sweep(
    data: InspectorData,
    pool: TrialPool,
    r: Resolved,
    along: str,
    *,
    progress: Callable[[int, int], None] = lambda done, total: None,
) -> ToleranceSweep:
    """The sweep of ``r``'s grasp along ``along`` (``"the estimate's error"`` or an axis of
    :data:`~graspbench_core.tolerance.AXES`), its trials on ``pool``; :class:`SweepRefusedError`
    says why it cannot run."""
    E, max_scale = _error(r, along)
    assert r.instance is not None and r.T_o2g is not None and r.width_m is not None
    inst = r.instance
    spec = data.gripper(r.selection.gripper)
    mesh = data.gt_mesh(inst.obj_id)
    settings = data.trial_settings(inst.obj_id)  # the experiment's: at 1x, the stored trial

    def execute(plan: list[Any]) -> list[Any]:
        jobs = [
            pool.submit(
                TrialRequest(
                    spec=spec,
                    mesh=mesh,
                    T_w2o=t.T_w2o,
                    T_w2g=t.T_w2g,
                    width_m=t.width_m,
                    mesh_key=f"gt:{inst.obj_id}",
                    settings=settings,
                )
            )
            for t in plan
        ]
        out = []
        for k, job in enumerate(jobs):
            job.done.wait()
            if job.outcome is None or job.outcome.result is None:
                from graspbench_core.trial import error_result

                out.append(error_result(job.error or "trial failed", protocol=settings.protocol))
            else:
                out.append(job.outcome.result)
            progress(k + 1, len(jobs))
        return out

    return tolerance_sweep(
        spec,
        mesh,
        inst.T_w2c @ inst.T_c2o_gt,
        r.T_o2g,
        r.width_m,
        E,
        along=along,
        steps=SWEEP_STEPS,
        max_scale=max_scale,
        settings=settings,
        execute=execute,
    )
