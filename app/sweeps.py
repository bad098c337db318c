"""The inspector's tolerance sweep: the selected grasp at its estimate's error scaled 0 to 2x (or
along one axis), run on the trial pool with the experiment's trial settings, and its figure.

The sweep itself is the core's :func:`graspbench_core.tolerance.tolerance_sweep` (what
``graspbench tolerance`` runs), given an executor that submits its trials to the pool: at 1x it
is the stored est trial of the grasp.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import plotly.graph_objects as go

from graspbench_core.tolerance import AXES, ToleranceSweep, axis_error, tolerance_sweep
from graspbench_core.vocabulary import OUTCOME_COLORS, TRIAL_OUTCOMES

from .data import InspectorData
from .jobs import TrialRequest
from .state import Resolved
from .trial_pool import TrialPool

__all__ = ["SWEEP_STEPS", "SweepRefusedError", "run_sweep", "sweep_figure"]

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


def sweep_figure(sweep: ToleranceSweep) -> go.Figure:
    """Outcome against error, one point per trial in the outcome's colour, the last success
    marked (and, along the estimate's error, the estimate itself at 1x)."""
    rotation = sweep.along in AXES and sweep.along.startswith("r")
    x = np.asarray(sweep.r_deg if rotation else sweep.t_mm)
    unit = "deg" if rotation else "mm"
    order = [o for o in TRIAL_OUTCOMES if o in set(sweep.outcomes) or o == "success"]
    fig = go.Figure()
    for o in order:
        mask = np.array([v == o for v in sweep.outcomes])
        if not mask.any():
            continue
        fig.add_scatter(
            x=x[mask],
            y=[o] * int(mask.sum()),
            mode="markers",
            marker={"size": 11, "color": OUTCOME_COLORS.get(o, "#000")},
            name=o,
            customdata=np.stack(
                [np.asarray(sweep.scales)[mask], np.asarray(sweep.r_deg)[mask]], axis=1
            ),
            hovertemplate=(
                f"%{{customdata[0]:.2f}}x: %{{x:.1f}} {unit}, %{{customdata[1]:.1f}} deg → {o}"
                "<extra></extra>"
            ),
        )
    k = sweep.holds_up_to
    if k is not None:
        fig.add_vline(
            x=float(x[k]),
            line_dash="dash",
            line_color=OUTCOME_COLORS["success"],
            annotation_text=f"holds up to {x[k]:.1f} {unit}",
            annotation_position="top left",
        )
    if sweep.along == "the estimate's error":
        one = int(np.argmin(np.abs(np.asarray(sweep.scales) - 1.0)))
        fig.add_vline(
            x=float(x[one]),
            line_dash="dot",
            line_color="#d62728",
            annotation_text="the estimate",
            annotation_position="bottom right",
        )
    fig.update_layout(
        title={"text": f"Tolerance along {sweep.along}", "font": {"size": 13}},
        height=260,
        margin={"t": 45, "l": 80, "r": 10, "b": 45},
        xaxis_title=f"{'rotation' if rotation else 'translation'} error ({unit})",
        xaxis_tickformat=".1f",
        xaxis_range=[-0.03 * float(x.max() or 1.0), 1.05 * float(x.max() or 1.0)],
        yaxis={"categoryorder": "array", "categoryarray": order},
        showlegend=False,
    )
    return fig
