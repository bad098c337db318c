"""The paper's figures as plotly figures: this module only draws.

Every figure function takes a DataFrame of results rows (:mod:`graspbench_core.results_schema`,
e.g. ``ResultsStore.read()``) and returns a ``plotly.graph_objects.Figure``; the web app reuses
them. Every number a figure shows comes from a table of :mod:`graspbench_core.metrics` (the
metric definitions are there), which the report also writes as CSV, so the numbers live in one
place. The tables are re-exported here for callers of earlier versions.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import plotly.colors
import plotly.graph_objects as go
from plotly.subplots import make_subplots
from scipy import stats

from .gripper_study import NONE, best_gripper_table
from .grippers import gripper_facts
from .metrics import (
    INSTANCE_KEYS,
    NoCandidates,
    _plain,
    candidate_sets,
    compounded_error_table,
    estimator_comparison_table,
    estimator_outcome_table,
    grasp_transitions,
    gripper_outcome_table,
    mean_s_gen_table,
    mesh_source_outcome_table,
    mesh_source_s_gen_table,
    order_grippers,
    outcome_table,
    robust_share_table,
    s_est_table,
    s_gen_table,
)
from .results_schema import POSE_ERROR_COLUMNS
from .statistics import (
    instance_correlation_table,
    instance_count_table,
    instance_s_est,
    s_est_ci_table,
)
from .vocabulary import CONDITIONS, OUTCOME_COLORS, OUTCOMES

__all__ = [
    "INSTANCE_KEYS",
    "OUTCOME_COLORS",
    "POSE_ERROR_LABELS",
    "ROBUST_READINGS",
    "FigureResult",
    "all_figures",
    "best_gripper_figure",
    "best_gripper_table",
    "candidate_sets",
    "compounded_error_figure",
    "compounded_error_table",
    "estimator_comparison_table",
    "estimator_outcome_figure",
    "grasp_transitions",
    "gripper_labels",
    "gripper_outcome_figure",
    "gripper_s_gen_figure",
    "mean_s_gen_figure",
    "mean_s_gen_table",
    "mesh_source_outcome_figure",
    "mesh_source_s_gen_figure",
    "mesh_source_s_gen_table",
    "outcome_table",
    "s_est_error_grid_figure",
    "s_est_readings_ci_table",
    "s_est_scatter_figure",
    "s_est_table",
    "s_est_vs_pose_error_figure",
    "s_gen_table",
]

log = logging.getLogger(__name__)


SYMMETRY_COLORS: dict[bool, str] = {True: "#1f77b4", False: "#e377c2"}

POSE_ERROR_LABELS: dict[str, str] = {
    "te_mm": "te (mm)",
    "re_deg": "re (deg)",
    "add_mm": "ADD (mm)",
    "adi_mm": "ADI (mm)",
    "mssd_mm": "MSSD (mm)",
    "mspd_px": "MSPD (px)",
}
"""Axis label of each pose-error column."""


@dataclass(frozen=True)
class FigureResult:
    """One figure of the report and the tables of the numbers it shows."""

    name: str
    """Identifier, also the HTML anchor (``gripper_s_gen``)."""
    title: str
    figure: go.Figure
    tables: tuple[tuple[str, pd.DataFrame], ...]
    """``(table name, table)``; the report writes each as ``<table name>.csv``."""


# -- helpers ---------------------------------------------------------------------------------


GripperLabels = Mapping[str, str]
"""Display label per gripper name (see :func:`gripper_labels`)."""


def gripper_labels(df: pd.DataFrame) -> dict[str, str]:
    """Display label per gripper of ``df``: its display name, plus the model source when the rows
    were not produced with the real model (``"Robotiq 2F-140 (approximate model)"``), so a
    generated model is never shown as the real one. Several sources of one gripper are all named.
    """
    if "gripper" not in df.columns or df.empty:
        return {}
    if "gripper_model_source" not in df.columns:
        return {str(g): _display(str(g)) for g in pd.unique(df["gripper"])}
    pairs = _plain(df[["gripper", "gripper_model_source"]]).drop_duplicates()
    labels = {}
    for gripper, group in pairs.groupby("gripper", sort=False):
        sources = sorted(str(x) for x in group["gripper_model_source"] if str(x) != "real")
        suffix = f" ({' + '.join(sources)} model)" if sources else ""
        if sources and len(group) > len(sources):
            suffix = f" (real + {' + '.join(sources)} models)"
        labels[str(gripper)] = _display(str(gripper)) + suffix
    return labels


def _display(gripper: str, labels: GripperLabels | None = None) -> str:
    if labels and gripper in labels:
        return labels[gripper]
    try:
        return gripper_facts(gripper).display_name
    except ValueError:
        return gripper


def _empty_figure(title: str, why: str) -> go.Figure:
    fig = go.Figure()
    fig.update_layout(title=title, xaxis_visible=False, yaxis_visible=False, height=300)
    fig.add_annotation(text=why, showarrow=False, x=0.5, y=0.5, xref="paper", yref="paper")
    return fig


# -- tables ----------------------------------------------------------------------------------


# -- figures ---------------------------------------------------------------------------------


def _stacked_outcomes(
    fig: go.Figure, table: pd.DataFrame, x: list, *, row: int | None = None, col: int | None = None
) -> None:
    for o in OUTCOMES:
        fig.add_trace(
            go.Bar(
                x=x,
                y=table[f"share_{o}"],
                name=o,
                marker_color=OUTCOME_COLORS[o],
                legendgroup=o,
                showlegend=row is None or row == 1,
                customdata=table[f"n_{o}"],
                hovertemplate=f"{o}: %{{y:.1%}} (%{{customdata}} trials)<extra></extra>",
            ),
            row=row,
            col=col,
        )


def _gripper_s_gen(
    sg: pd.DataFrame,
    mesh_source: str,
    labels: GripperLabels | None = None,
    candidates: str = "candidates",
) -> go.Figure:
    title = (
        f"S_gen per object and gripper ({mesh_source} meshes, {candidates}; objects by mean S_gen)"
    )
    sg = sg[sg["mesh_source"] == mesh_source]
    if sg.empty:
        return _empty_figure(title, f"no library rows for mesh source {mesh_source!r}")
    grid = sg.pivot(index="obj_id", columns="gripper", values="s_gen")
    grid = grid[order_grippers(list(grid.columns))]
    grid = grid.loc[grid.mean(axis=1).sort_values(ascending=False, kind="stable").index]
    fig = go.Figure(
        go.Heatmap(
            z=grid.to_numpy(),
            x=[_display(g, labels) for g in grid.columns],
            y=[f"obj {int(o)}" for o in grid.index],
            zmin=0,
            zmax=1,
            colorscale="Viridis",
            colorbar_title="S_gen",
            text=np.where(
                sg.pivot(index="obj_id", columns="gripper", values="n_candidates")[
                    grid.columns
                ].to_numpy()
                == 0,
                "0 (no cand.)",
                np.vectorize(lambda v: f"{v:.2f}")(grid.to_numpy()),
            ),
            texttemplate="%{text}",
            hovertemplate="%{y}, %{x}: S_gen %{z:.3f}<extra></extra>",
        )
    )
    fig.update_layout(title=title, height=max(350, 28 * len(grid) + 150))
    fig.update_yaxes(autorange="reversed")
    return fig


def gripper_s_gen_figure(df: pd.DataFrame, *, mesh_source: str = "gt") -> go.Figure:
    """Heatmap of ``S_gen`` per object (rows) and gripper (columns) for one mesh source."""
    return _gripper_s_gen(s_gen_table(df), mesh_source, gripper_labels(df), candidate_sets(df))


def _best_gripper(best: pd.DataFrame, labels: GripperLabels | None = None) -> go.Figure:
    title = (
        "Best gripper per object (ties counted for every tied gripper; none: no gripper grasps "
        "it)<br><sup>clearly: the best S_gen's bootstrap interval over candidates excludes the "
        "runner-up's</sup>"
    )
    if best.empty or not best["n_best"].sum():
        return _empty_figure(title, "no library rows on gt meshes")
    x = [NONE if g == NONE else _display(g, labels) for g in best["gripper"]]
    parts = [
        ("best alone, clearly", best["n_clear"], "#1f77b4"),
        ("best alone, not distinguishable", best["n_best_alone"] - best["n_clear"], "#9ecae1"),
        ("tied for best", best["n_tied"], "#fdae6b"),
    ]
    fig = go.Figure()
    for name, y, colour in parts:
        colours = ["#7f7f7f" if g == NONE else colour for g in best["gripper"]]
        fig.add_trace(
            go.Bar(
                x=x,
                y=y,
                name=name,
                marker_color=colours,
                customdata=best["objects"],
                hovertemplate=f"%{{x}}: %{{y}} objects {name}"
                "<br>ids: %{customdata}<extra></extra>",
            )
        )
    fig.update_layout(title=title, barmode="stack", yaxis_title="objects", height=420)
    return fig


def best_gripper_figure(df: pd.DataFrame, *, mesh_source: str = "gt") -> go.Figure:
    """Bar chart: for how many objects each gripper has the highest ``S_gen``."""
    return _best_gripper(best_gripper_table(df, mesh_source=mesh_source), gripper_labels(df))


def _mean_s_gen(
    mean: pd.DataFrame, labels: GripperLabels | None = None, candidates: str = "candidates"
) -> go.Figure:
    title = (
        f"Mean S_gen per gripper over objects (gt meshes, {candidates}; error bar: 95 % "
        "bootstrap interval over objects)"
    )
    n_empty = int(mean["n_no_candidates"].sum()) if "n_no_candidates" in mean else 0
    if n_empty:
        title += (
            f"<br><sup>{n_empty} (object, gripper) pair(s) without any candidate count as 0</sup>"
        )
    if mean.empty:
        return _empty_figure(title, "no library rows on gt meshes")
    fig = go.Figure(
        go.Bar(
            x=[_display(g, labels) for g in mean["gripper"]],
            y=mean["mean_s_gen"],
            error_y={
                "type": "data",
                "symmetric": False,
                "array": mean["ci_high"] - mean["mean_s_gen"],
                "arrayminus": mean["mean_s_gen"] - mean["ci_low"],
            },
            customdata=mean["n_objects"],
            hovertemplate="%{x}: %{y:.3f} over %{customdata} objects<extra></extra>",
            marker_color="#2ca02c",
        )
    )
    fig.update_layout(title=title, yaxis_title="mean S_gen", yaxis_range=[0, 1.05], height=400)
    return fig


def mean_s_gen_figure(df: pd.DataFrame, *, mesh_source: str = "gt") -> go.Figure:
    """Bar chart of the mean ``S_gen`` per gripper (error bars: std over objects)."""
    return _mean_s_gen(
        mean_s_gen_table(df, mesh_source=mesh_source), gripper_labels(df), candidate_sets(df)
    )


def _gripper_outcomes(
    table: pd.DataFrame, labels: GripperLabels | None = None, candidates: str = "candidates"
) -> go.Figure:
    title = (
        f"Library outcomes per gripper (gt meshes, {candidates}), annotated with the maximum "
        "jaw opening"
    )
    if table.empty:
        return _empty_figure(title, "no library rows on gt meshes")
    x = [_display(g, labels) for g in table["gripper"]]
    fig = go.Figure()
    _stacked_outcomes(fig, table, x)
    for xi, width in zip(x, table["max_width_mm"], strict=True):
        if np.isfinite(width):
            fig.add_annotation(
                x=xi, y=1.0, yanchor="bottom", text=f"{width:.0f} mm", showarrow=False
            )
    fig.update_layout(title=title, barmode="stack", yaxis_title="share of candidates", height=450)
    fig.update_yaxes(range=[0, 1.1], tickformat=".0%")
    return fig


def gripper_outcome_figure(df: pd.DataFrame) -> go.Figure:
    """Stacked outcome shares of the library trials per gripper, with each jaw opening noted."""
    return _gripper_outcomes(gripper_outcome_table(df), gripper_labels(df), candidate_sets(df))


def _s_est_vs_errors(points: pd.DataFrame, corr: pd.DataFrame, condition: str) -> go.Figure:
    """``points``: :func:`~graspbench_core.statistics.instance_s_est` (one per instance and
    estimator); ``corr``: :func:`~graspbench_core.statistics.instance_correlation_table`."""
    title = (
        f"S_est against pose errors ({condition}; one point per instance and estimator, S_est "
        "averaged over the grippers)"
    )
    sub = points[points["condition"] == condition]
    if sub.empty:
        return _empty_figure(title, f"no instance with a successful gt grasp under {condition}")
    rho = corr[
        (corr["condition"] == condition) & (corr["gripper"] == "all") & (corr["group"] == "all")
    ].set_index("metric")
    titles = [
        f"{POSE_ERROR_LABELS[m]}: ρ = {rho.loc[m, 'rho']:.2f} (n={rho.loc[m, 'n']})"
        for m in POSE_ERROR_COLUMNS
    ]
    fig = make_subplots(rows=2, cols=3, subplot_titles=titles, shared_yaxes=True)
    labels = (
        sub["estimator"].astype(str)
        + " | obj "
        + sub["obj_id"].astype(str)
        + " scene "
        + sub["scene_id"].astype(str)
        + " im "
        + sub["im_id"].astype(str)
        + " inst "
        + sub["inst"].astype(str)
        + " | "
        + sub["n_grippers"].astype(str)
        + " gripper(s)"
    )
    for i, metric in enumerate(POSE_ERROR_COLUMNS):
        row, col = i // 3 + 1, i % 3 + 1
        for sym in (False, True):
            mask = (sub["symmetric"].astype(bool) == sym).to_numpy()
            fig.add_trace(
                go.Scattergl(
                    x=sub[metric].to_numpy()[mask],
                    y=sub["s_est"].to_numpy()[mask],
                    mode="markers",
                    marker={"color": SYMMETRY_COLORS[sym], "size": 6, "opacity": 0.7},
                    name="symmetric" if sym else "not symmetric",
                    legendgroup=str(sym),
                    showlegend=i == 0,
                    text=labels.to_numpy()[mask],
                    hovertemplate="%{text}<br>%{x:.2f} → S_est %{y:.2f}<extra></extra>",
                ),
                row=row,
                col=col,
            )
        fig.update_xaxes(title_text=POSE_ERROR_LABELS[metric], row=row, col=col)
    fig.update_yaxes(title_text="S_est", range=[-0.05, 1.05])
    fig.update_layout(title={"text": title, "font": {"size": 14}}, height=700)
    return fig


def s_est_vs_pose_error_figure(df: pd.DataFrame, *, condition: str = "gt->gt") -> go.Figure:
    """Scatter of ``S_est`` against te, re, ADD, ADI, MSSD, MSPD for one condition.

    One point per (instance, estimator), ``S_est`` averaged over the grippers (the grippers of an
    instance share its pose error); colour: object symmetry; each subplot title carries the
    Spearman rank correlation over those points.
    """
    s_est = s_est_table(df)
    return _s_est_vs_errors(instance_s_est(s_est), instance_correlation_table(s_est), condition)


def _s_est_ci(table: pd.DataFrame) -> go.Figure:
    title = "Mean S_est per estimator (95 % bootstrap interval, resampling instances)"
    if table.empty:
        return _empty_figure(title, "no instance with a successful gt grasp")
    fig = go.Figure()
    for condition in [c for c in CONDITIONS if c in set(table["condition"])]:
        sub = table[table["condition"] == condition]
        fig.add_trace(
            go.Bar(
                x=sub["estimator"],
                y=sub["mean_s_est"],
                name=condition,
                error_y={
                    "type": "data",
                    "symmetric": False,
                    "array": sub["ci_high"] - sub["mean_s_est"],
                    "arrayminus": sub["mean_s_est"] - sub["ci_low"],
                },
                customdata=np.stack([sub["ci_low"], sub["ci_high"], sub["n_instances"]], axis=1),
                hovertemplate=(
                    "%{x}: S_est %{y:.2f} [%{customdata[0]:.2f}, %{customdata[1]:.2f}] over "
                    "%{customdata[2]} instances<extra></extra>"
                ),
            )
        )
    fig.update_layout(
        title=title,
        barmode="group",
        xaxis_title="estimator",
        yaxis_title="mean S_est",
        yaxis_range=[0, 1.05],
        height=420,
    )
    return fig


ROBUST_READINGS = ("all library grasps", "robust library grasps")
"""The two readings of S_est: the paper's (every library grasp) and the knife-edge-checked."""


def s_est_readings_ci_table(s_est: pd.DataFrame, s_est_robust: pd.DataFrame) -> pd.DataFrame:
    """Mean S_est per (estimator, condition) with its interval in both readings, one row each
    (``reading``: one of :data:`ROBUST_READINGS`), from :func:`s_est_table` and
    ``s_est_table(..., robust_only=True)``."""
    parts = [
        s_est_ci_table(t, by=("estimator", "condition")).assign(reading=r)
        for t, r in zip((s_est, s_est_robust), ROBUST_READINGS, strict=True)
    ]
    return pd.concat(parts, ignore_index=True)


def _s_est_readings(table: pd.DataFrame) -> go.Figure:
    title = "Mean S_est on all library grasps and on the robust ones (95 % bootstrap interval)"
    if table.empty:
        return _empty_figure(title, "no instance with a successful gt grasp")
    fig = go.Figure()
    x = table["estimator"].astype(str) + " " + table["condition"].astype(str)
    for reading in ROBUST_READINGS:
        sel = (table["reading"] == reading).to_numpy()
        sub = table[sel]
        fig.add_trace(
            go.Bar(
                x=x[sel],
                y=sub["mean_s_est"],
                name=reading,
                error_y={
                    "type": "data",
                    "symmetric": False,
                    "array": sub["ci_high"] - sub["mean_s_est"],
                    "arrayminus": sub["mean_s_est"] - sub["ci_low"],
                },
                hovertemplate="%{x}: S_est %{y:.2f}<extra>" + reading + "</extra>",
            )
        )
    fig.update_layout(
        title=title,
        barmode="group",
        xaxis_title="estimator, condition",
        yaxis_title="mean S_est",
        yaxis_range=[0, 1.05],
        height=420,
    )
    return fig


def _comparison(table: pd.DataFrame) -> go.Figure:
    title = "Paired S_est difference of two estimators (95 % paired bootstrap interval)"
    table = table[table["n_instances"] > 0]
    if table.empty:
        return _empty_figure(title, "no two estimators were run on the same instances")
    labels = table["a"] + " - " + table["b"] + " (" + table["condition"] + ")"
    fig = go.Figure(
        go.Scatter(
            x=table["difference"],
            y=labels,
            mode="markers",
            marker={"size": 10, "color": "#1f77b4"},
            error_x={
                "type": "data",
                "symmetric": False,
                "array": table["ci_high"] - table["difference"],
                "arrayminus": table["difference"] - table["ci_low"],
            },
            customdata=np.stack([table["ci_low"], table["ci_high"], table["n_instances"]], axis=1),
            hovertemplate=(
                "%{y}: %{x:+.2f} [%{customdata[0]:.2f}, %{customdata[1]:.2f}] on "
                "%{customdata[2]} instances<extra></extra>"
            ),
        )
    )
    fig.add_vline(x=0.0, line_dash="dash", line_color="#888")
    lo = min(0.0, float(table["ci_low"].min()))
    hi = max(0.0, float(table["ci_high"].max()))
    pad = 0.1 * max(hi - lo, 0.1)
    fig.update_layout(
        title=title,
        xaxis_range=[lo - pad, hi + pad],
        xaxis_title="S_est(a) - S_est(b)",
        height=max(300, 60 * len(table) + 150),
        margin={"l": 260},
    )
    return fig


def s_est_scatter_figure(
    s_est: pd.DataFrame,
    *,
    metric: str = "te_mm",
    condition: str | None = None,
    gripper: str | None = None,
    estimator: str | None = None,
    highlight: tuple[int, int, int, int] | None = None,
) -> go.Figure:
    """One panel of ``S_est`` against ``metric``, for the inspector's side panel.

    Takes :func:`s_est_table`'s output (compute it once per store), filtered by the given
    condition / gripper / estimator. ``highlight = (scene_id, im_id, obj_id, inst)`` marks that
    instance's points with a large black-outlined marker. Each point's ``customdata`` is
    ``[scene_id, im_id, obj_id, inst]`` so a click can select the instance.
    """
    if metric not in POSE_ERROR_LABELS:
        raise ValueError(
            f"unknown pose error {metric!r}; expected one of {list(POSE_ERROR_LABELS)}"
        )
    sub = s_est[np.isfinite(s_est["s_est"].to_numpy(dtype=float))]
    for col, value in (("condition", condition), ("gripper", gripper), ("estimator", estimator)):
        if value is not None:
            sub = sub[sub[col] == value]
    label = POSE_ERROR_LABELS[metric]
    title = f"S_est against {label}"
    if sub.empty:
        return _empty_figure(title, "no S_est values for this selection")
    x = sub[metric].to_numpy(dtype=float)
    y = sub["s_est"].to_numpy(dtype=float)
    rho, n_finite = _spearman_rho(x, y)
    fig = go.Figure()
    ids = sub[list(INSTANCE_KEYS)].to_numpy()
    for sym in (False, True):
        mask = (sub["symmetric"] == sym).to_numpy()
        fig.add_trace(
            go.Scatter(
                x=x[mask],
                y=y[mask],
                mode="markers",
                marker={"color": SYMMETRY_COLORS[sym], "size": 7, "opacity": 0.7},
                name="symmetric" if sym else "not symmetric",
                customdata=ids[mask],
                hovertemplate=(
                    "scene %{customdata[0]} im %{customdata[1]} obj %{customdata[2]} "
                    "inst %{customdata[3]}<br>%{x:.2f} → S_est %{y:.2f}<extra></extra>"
                ),
            )
        )
    if highlight is not None:
        mask = (ids == np.asarray(highlight)).all(axis=1)
        fig.add_trace(_selected_ring(x[mask], y[mask], hoverinfo="skip"))
    fig.update_layout(
        title=f"{title}: Spearman {_rho_title('', rho, n_finite).lstrip(': ')}",
        xaxis_title=label,
        yaxis_title="S_est",
        yaxis_range=[-0.05, 1.05],
        height=380,
    )
    return fig


def _spearman_rho(x: np.ndarray, y: np.ndarray) -> tuple[float, int]:
    """Spearman's rho of ``y`` against ``x`` over the finite ``x``, and how many those are.

    NaN with fewer than three points or when either side is constant (rho is undefined).
    """
    keep = np.isfinite(x)
    n = int(keep.sum())
    if n >= 3 and np.ptp(x[keep]) > 0 and np.ptp(y[keep]) > 0:
        return float(stats.spearmanr(x[keep], y[keep]).statistic), n
    return float("nan"), n


def _rho_title(label: str, rho: float, n: int) -> str:
    """A panel's title: ``te: ρ = 0.42 (n=36)``, or why there is no rho (fewer than three
    points, or a constant side) instead of ``ρ = nan``."""
    if n < 3:
        return f"{label}: {n} point{'' if n == 1 else 's'}, ρ needs 3"
    if not np.isfinite(rho):
        return f"{label}: ρ undefined (n={n}, one side constant)"
    return f"{label}: ρ = {rho:.2f} (n={n})"


def _selected_ring(x: np.ndarray, y: np.ndarray, **kwargs: object) -> go.Scatter:
    """The black ring that marks the selected instance's points."""
    return go.Scatter(
        x=x,
        y=y,
        mode="markers",
        marker={"size": 14, "color": "rgba(0,0,0,0)", "line": {"width": 2, "color": "black"}},
        name="selected instance",
        **kwargs,
    )


def s_est_error_grid_figure(
    s_est: pd.DataFrame,
    *,
    gripper: str | None = None,
    condition: str | None = None,
    highlight: tuple[int, int, int, int] | None = None,
    height: int = 640,
) -> go.Figure:
    """``S_est`` against each of the six BOP pose errors (3 x 2 panels), one point per
    (instance, estimator), coloured by estimator, with Spearman's rho per panel and the
    ``highlight = (scene_id, im_id, obj_id, inst)`` instance ringed in black: the inspector's
    "does this error predict grasp success" view. Takes :func:`s_est_table`'s output."""
    title = "S_est against each pose error"
    sub = s_est[np.isfinite(s_est["s_est"].to_numpy(dtype=float))]
    for col, value in (("condition", condition), ("gripper", gripper)):
        if value is not None:
            sub = sub[sub[col].astype(str) == value]
    if sub.empty:
        return _empty_figure(title, "no S_est values for this gripper and condition yet")
    metrics_ = list(POSE_ERROR_LABELS)
    y_all = sub["s_est"].to_numpy(dtype=float)
    rhos = [_spearman_rho(sub[m].to_numpy(dtype=float), y_all) for m in metrics_]
    fig = make_subplots(
        rows=3,
        cols=2,
        subplot_titles=[
            _rho_title(POSE_ERROR_LABELS[m], r, n) for m, (r, n) in zip(metrics_, rhos, strict=True)
        ],
        shared_yaxes=True,
        vertical_spacing=0.16,
        horizontal_spacing=0.06,
    )
    palette = plotly.colors.qualitative.D3
    estimators = sorted(sub["estimator"].astype(str).unique())
    ids = sub[list(INSTANCE_KEYS)].to_numpy()
    for k, m in enumerate(metrics_):
        row, col = k // 2 + 1, k % 2 + 1
        for j, est in enumerate(estimators):
            mask = (sub["estimator"].astype(str) == est).to_numpy()
            fig.add_trace(
                go.Scatter(
                    x=sub[m].to_numpy(dtype=float)[mask],
                    y=sub["s_est"].to_numpy(dtype=float)[mask],
                    mode="markers",
                    marker={"color": palette[j % len(palette)], "size": 6, "opacity": 0.75},
                    name=est,
                    legendgroup=est,
                    showlegend=k == 0,
                    customdata=ids[mask],
                    hovertemplate=(
                        f"{est}: scene %{{customdata[0]}} im %{{customdata[1]}} "
                        f"#%{{customdata[3]}} obj %{{customdata[2]}}<br>"
                        f"{POSE_ERROR_LABELS[m]} %{{x:.2f}} → S_est %{{y:.2f}}<extra></extra>"
                    ),
                ),
                row=row,
                col=col,
            )
        if highlight is not None:
            mask = (ids == np.asarray(highlight)).all(axis=1)
            fig.add_trace(
                _selected_ring(
                    sub[m].to_numpy(dtype=float)[mask],
                    sub["s_est"].to_numpy(dtype=float)[mask],
                    legendgroup="selected",
                    showlegend=k == 0,
                    hovertemplate=f"selected: {POSE_ERROR_LABELS[m]} %{{x:.2f}} → S_est "
                    "%{y:.2f}<extra></extra>",
                ),
                row=row,
                col=col,
            )
        fig.update_xaxes(tickformat=".2~f", row=row, col=col)
        fig.update_yaxes(range=[-0.05, 1.05], tickformat=".2f", row=row, col=col)
        if col == 1:
            fig.update_yaxes(title_text="S_est", row=row, col=col)
    fig.update_annotations(font_size=11)
    fig.update_layout(
        title={"text": title, "font": {"size": 13}},
        height=height,
        margin={"t": 60, "l": 50, "r": 10, "b": 40},
        legend={"orientation": "h", "y": -0.08, "font": {"size": 10}},
    )
    return fig


def _estimator_outcomes(table: pd.DataFrame) -> go.Figure:
    title = "Outcomes at the estimated pose per object, per estimator and condition"
    if table.empty:
        return _empty_figure(title, "no est rows")
    panels = table[["estimator", "condition"]].drop_duplicates().to_records(index=False)
    fig = make_subplots(
        rows=len(panels),
        cols=1,
        subplot_titles=[f"{e} ({c})" for e, c in panels],
        shared_xaxes=True,
        vertical_spacing=min(0.08, 0.3 / max(len(panels), 1)),
    )
    for row, (est, cond) in enumerate(panels, start=1):
        sub = table[(table["estimator"] == est) & (table["condition"] == cond)]
        _stacked_outcomes(fig, sub, [f"obj {int(o)}" for o in sub["obj_id"]], row=row, col=1)
        fig.update_yaxes(tickformat=".0%", range=[0, 1], row=row, col=1)
    fig.update_layout(title=title, barmode="stack", height=max(350, 260 * len(panels)))
    return fig


def estimator_outcome_figure(df: pd.DataFrame) -> go.Figure:
    """Stacked outcome shares of the est trials per object, one panel per (estimator, condition)."""
    return _estimator_outcomes(estimator_outcome_table(df))


_READING_TITLES = {
    "same mesh": "simulated on the mesh the grasps were planned on",
    "gt object": "the same candidates executed on the GT object",
}


def _mesh_source_s_gen(
    table: pd.DataFrame, labels: GripperLabels | None = None, candidates: str = "candidates"
) -> go.Figure:
    title = f"Mean S_gen per mesh source ({candidates})"
    if table.empty:
        return _empty_figure(title, "no library rows")
    readings = [r for r in _READING_TITLES if r in set(table["executed_on"])]
    fig = make_subplots(
        rows=len(readings),
        cols=1,
        shared_xaxes=True,
        subplot_titles=[f"S_gen {_READING_TITLES[r]}" for r in readings],
        vertical_spacing=0.12,
    )
    palette = plotly.colors.qualitative.Plotly
    grippers = [g for g in table["gripper"].unique() if g != "all"]
    colour = {g: palette[i % len(palette)] for i, g in enumerate(grippers)} | {"all": "black"}
    for row, reading in enumerate(readings, start=1):
        part = table[table["executed_on"] == reading]
        for gripper in part["gripper"].unique():
            sub = part[part["gripper"] == gripper]
            fig.add_trace(
                go.Bar(
                    x=sub["mesh_source"],
                    y=sub["mean_s_gen"],
                    error_y={"type": "data", "array": sub["std_s_gen"]},
                    name="all grippers" if gripper == "all" else _display(gripper, labels),
                    legendgroup=str(gripper),
                    showlegend=row == 1,
                    marker_color=colour[gripper],
                    hovertemplate=f"%{{x}}: mean S_gen %{{y:.2f}} ({reading})<extra></extra>",
                ),
                row=row,
                col=1,
            )
        fig.update_yaxes(title_text="mean S_gen", range=[0, 1.05], row=row, col=1)
    fig.update_xaxes(title_text="mesh source (grasps planned on)", row=len(readings), col=1)
    fig.update_layout(title=title, barmode="group", height=380 * len(readings) + 70)
    return fig


def mesh_source_s_gen_figure(df: pd.DataFrame) -> go.Figure:
    """Grouped bars of the mean ``S_gen`` per mesh source and gripper (and over all grippers),
    one panel per reading (simulated on the planning mesh; executed on the GT object)."""
    return _mesh_source_s_gen(mesh_source_s_gen_table(df), gripper_labels(df), candidate_sets(df))


def _mesh_source_outcomes(table: pd.DataFrame) -> go.Figure:
    title = (
        "Library outcomes per mesh source: simulated on the mesh planned on, and (on GT) the "
        "same candidates executed on the GT object"
    )
    if table.empty:
        return _empty_figure(title, "no library rows")
    fig = go.Figure()
    x = [
        str(m) if r == "same mesh" else f"{m} (on GT)"
        for r, m in zip(table["executed_on"], table["mesh_source"], strict=True)
    ]
    _stacked_outcomes(fig, table, x)
    fig.update_layout(title=title, barmode="stack", yaxis_title="share of candidates", height=400)
    fig.update_yaxes(tickformat=".0%", range=[0, 1])
    return fig


def mesh_source_outcome_figure(df: pd.DataFrame) -> go.Figure:
    """Stacked outcome shares of the library trials per mesh source."""
    return _mesh_source_outcomes(mesh_source_outcome_table(df))


def _compounded(table: pd.DataFrame) -> go.Figure:
    title = "Compounded error: gt->recon (pose error only) against recon->recon (end to end)"
    recon = table[table["condition"].isin(["gt->recon", "recon->recon"])]
    if recon.empty:
        return _empty_figure(title, "no gt->recon or recon->recon evaluations")
    fig = go.Figure()
    colors = {"gt->recon": "#1f77b4", "recon->recon": "#d62728"}
    x_of = recon["reconstruction"] + " | " + recon["estimator"]
    for condition in ("gt->recon", "recon->recon"):
        mask = (recon["condition"] == condition).to_numpy()
        sub = recon[mask]
        fig.add_trace(
            go.Bar(
                x=x_of[mask],
                y=sub["mean_s_est"],
                error_y={"type": "data", "array": sub["sem_s_est"]},
                name=condition,
                marker_color=colors[condition],
                customdata=sub["n"],
                hovertemplate="%{x}: mean S_est %{y:.3f} (n=%{customdata})<extra></extra>",
            )
        )
    ideal = table[table["condition"] == "gt->gt"]
    if not ideal.empty:
        mean_ideal = float(np.average(ideal["mean_s_est"], weights=ideal["n"]))
        fig.add_hline(
            y=mean_ideal,
            line_dash="dash",
            annotation_text=f"gt->gt mean {mean_ideal:.2f}",
            annotation_position="top left",
        )
    fig.update_layout(
        title=title,
        barmode="group",
        xaxis_title="reconstruction | estimator",
        yaxis_title="mean S_est (error bar: s.e.m.)",
        yaxis_range=[0, 1.05],
        height=450,
    )
    return fig


def compounded_error_figure(df: pd.DataFrame) -> go.Figure:
    """Grouped bars of mean ``S_est`` per (reconstruction, estimator): gt->recon vs recon->recon."""
    return _compounded(compounded_error_table(s_est_table(df)))


def all_figures(
    df: pd.DataFrame,
    *,
    no_candidates: NoCandidates = (),
    planned_instances: Sequence[Mapping[str, object]] = (),
) -> list[FigureResult]:
    """Every figure of the report with its tables, computing each shared table once.

    ``no_candidates``: (mesh source, gripper, object) pairs without any candidate (``S_gen =
    0``); ``planned_instances``: the runner's instance counts per (condition, estimator)
    (:meth:`~graspbench_core.store.ResultsStore.planned_instances`), for the missed counts.
    """
    sg = s_gen_table(df, no_candidates=no_candidates)
    s_est = s_est_table(df)
    points = instance_s_est(s_est)
    corr = instance_correlation_table(s_est)
    corr_grip = instance_correlation_table(s_est, per_gripper=True)
    mean = mean_s_gen_table(df, no_candidates=no_candidates)
    best = best_gripper_table(df, no_candidates=no_candidates)
    grip_out = gripper_outcome_table(df)
    labels = gripper_labels(df)
    cand = candidate_sets(df)
    results = [
        FigureResult("gripper_s_gen", "S_gen per object and gripper",
                     _gripper_s_gen(sg, "gt", labels, cand), (("s_gen", sg),)),
        FigureResult("best_gripper", "Best gripper per object", _best_gripper(best, labels),
                     (("best_gripper", best),)),
        FigureResult("gripper_mean_s_gen", "Mean S_gen per gripper",
                     _mean_s_gen(mean, labels, cand), (("gripper_mean_s_gen", mean),)),
        FigureResult("gripper_outcomes", "Outcome breakdown per gripper",
                     _gripper_outcomes(grip_out, labels, cand), (("gripper_outcomes", grip_out),)),
    ]  # fmt: skip
    if not s_est.empty:
        ci = s_est_ci_table(s_est, by=("estimator", "condition"))
        ci_grip = s_est_ci_table(s_est, by=("estimator", "condition", "gripper"))
        ci_obj = s_est_ci_table(s_est, by=("estimator", "condition", "obj_id"))
        counts = instance_count_table(s_est, planned_instances)
        comparison = estimator_comparison_table(s_est)
        readings = s_est_readings_ci_table(s_est, s_est_table(df, robust_only=True))
        results += [
            FigureResult("s_est_by_estimator", "S_est per estimator, with intervals",
                         _s_est_ci(ci), (("s_est_ci", ci), ("s_est_ci_per_gripper", ci_grip),
                                         ("s_est_ci_per_object", ci_obj),
                                         ("instance_counts", counts))),
            FigureResult("s_est_robust", "S_est on all and on robust library grasps",
                         _s_est_readings(readings), (("s_est_readings_ci", readings),
                                                     ("robust_share", robust_share_table(df)))),
            FigureResult("estimator_comparison", "Paired comparison of estimators",
                         _comparison(comparison), (("estimator_comparison", comparison),)),
        ]  # fmt: skip
    conditions = [c for c in CONDITIONS if c in set(s_est["condition"])] or ["gt->gt"]
    for condition in conditions:
        tag = condition.replace("->", "_to_")
        results.append(
            FigureResult(
                f"s_est_vs_pose_error_{tag}",
                f"S_est against pose errors ({condition})",
                _s_est_vs_errors(points, corr, condition),
                (
                    (f"s_est_{tag}", s_est[s_est["condition"] == condition]),
                    (f"s_est_rank_correlation_{tag}", corr[corr["condition"] == condition]),
                    (
                        f"s_est_rank_correlation_per_gripper_{tag}",
                        corr_grip[corr_grip["condition"] == condition],
                    ),
                ),
            )
        )
    est_out = estimator_outcome_table(df)
    ms_sg = mesh_source_s_gen_table(df, no_candidates=no_candidates)
    ms_out = mesh_source_outcome_table(df)
    comp = compounded_error_table(s_est)
    results += [
        FigureResult("estimator_outcomes", "Outcomes per object and estimator",
                     _estimator_outcomes(est_out), (("estimator_outcomes", est_out),)),
        FigureResult("mesh_source_s_gen", "S_gen per mesh source (both readings)",
                     _mesh_source_s_gen(ms_sg, labels, cand), (("mesh_source_s_gen", ms_sg),)),
        FigureResult("mesh_source_outcomes", "Outcome breakdown per mesh source",
                     _mesh_source_outcomes(ms_out), (("mesh_source_outcomes", ms_out),)),
        FigureResult("compounded_error", "Compounded error", _compounded(comp),
                     (("compounded_error", comp),)),
    ]  # fmt: skip
    return results
