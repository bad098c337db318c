"""Side panel of plotly charts (from a store's rows, or from this client's live trials).

viser 1.1.1 reports no plotly click events to Python, so choosing an instance goes through the
"Worst cases" dropdown next to the charts.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd
import plotly.graph_objects as go
import viser

from graspbench_core import figures, metrics
from graspbench_core.vocabulary import OUTCOME_COLORS, OUTCOMES

from ..state import Resolved

__all__ = ["PlotsPanel", "outcome_breakdown_figure", "s_est_figure", "s_gen_figure"]

_PICK_NONE = "(choose an instance)"


def _empty(title: str, why: str) -> go.Figure:
    fig = go.Figure()
    fig.update_layout(
        title=title, height=260, xaxis_visible=False, yaxis_visible=False, margin={"t": 40}
    )
    fig.add_annotation(text=why, showarrow=False, x=0.5, y=0.5, xref="paper", yref="paper")
    return fig


def outcome_breakdown_figure(df: pd.DataFrame, *, obj_id: int, gripper: str) -> go.Figure:
    """Outcome shares per stage (library / gt / est) for one object and gripper."""
    title = f"Outcomes: object {obj_id}, {gripper}"
    if df is None or df.empty:
        return _empty(title, "no trials yet")
    sub = df[(df["obj_id"] == obj_id) & (df["gripper"].astype(str) == gripper)]
    if sub.empty:
        return _empty(title, "no trials for this object and gripper yet")
    table = metrics.outcome_table(sub, by=["stage"])
    order = {s: i for i, s in enumerate(("library", "gt", "est"))}
    table = table.sort_values("stage", key=lambda s: s.map(order))
    fig = go.Figure()
    for o in OUTCOMES:
        fig.add_bar(
            x=table["stage"],
            y=table[f"share_{o}"],
            name=o,
            marker_color=OUTCOME_COLORS[o],
            text=table[f"n_{o}"],
        )
    fig.update_layout(
        title=title, barmode="stack", height=300, margin={"t": 40}, yaxis_tickformat=".0%"
    )
    return fig


def s_est_figure(
    df: pd.DataFrame, *, metric: str, highlight: tuple[int, int, int, int] | None, gripper: str
) -> go.Figure:
    """``S_est`` against one pose error, the current instance highlighted."""
    title = f"S_est vs {figures.POSE_ERROR_LABELS.get(metric, metric)}"
    if df is None or df.empty or not df["stage"].isin(["gt", "est"]).any():
        return _empty(title, "needs gt and est trials (a store, or Evaluate)")
    table = metrics.s_est_table(df)
    scatter = getattr(figures, "s_est_scatter_figure", None)
    if scatter is not None:
        fig = scatter(table, metric=metric, gripper=gripper, highlight=highlight)
        fig.update_layout(height=320, margin={"t": 40})
        return fig
    sub = table[(table["gripper"] == gripper) & np.isfinite(table["s_est"].astype(float))]
    if sub.empty:
        return _empty(title, "no S_est for this gripper yet")
    fig = go.Figure(go.Scatter(x=sub[metric], y=sub["s_est"], mode="markers", name="instances"))
    if highlight is not None:
        keys = list(figures.INSTANCE_KEYS)
        cur = sub[(sub[keys].to_numpy() == np.asarray(highlight)).all(axis=1)]
        fig.add_scatter(
            x=cur[metric], y=cur["s_est"], mode="markers", marker_size=14, name="current"
        )
    fig.update_layout(title=title, height=320, margin={"t": 40}, yaxis_range=[-0.05, 1.05])
    return fig


def s_gen_figure(df: pd.DataFrame, *, obj_id: int) -> go.Figure:
    """``S_gen`` of each gripper on this object (library rows)."""
    title = f"S_gen per gripper, object {obj_id}"
    if df is None or df.empty or not (df["stage"] == "library").any():
        return _empty(title, "needs library trials (a store, or Evaluate)")
    table = metrics.s_gen_table(df)
    table = table[table["obj_id"] == obj_id]
    if table.empty:
        return _empty(title, "no library trials for this object yet")
    labels = figures.gripper_labels(df)  # approximate models are named as such
    fig = go.Figure()
    for src, part in table.groupby("mesh_source"):
        x = [labels.get(str(g), str(g)) for g in part["gripper"]]
        fig.add_bar(x=x, y=part["s_gen"], name=str(src))
    fig.update_layout(title=title, height=300, margin={"t": 40}, yaxis_range=[0, 1])
    return fig


class PlotsPanel:
    """A docked side panel with the charts and a worst-cases picker.

    ``on_pick((scene_id, im_id, inst))`` when the user chooses a worst case.
    """

    def __init__(
        self, gui: viser.GuiApi, *, on_pick: Callable[[tuple[int, int, int]], None]
    ) -> None:
        self._on_pick = on_pick
        self._picks: dict[str, tuple[int, int, int]] = {}
        self._sig: dict[str, object] = {}
        self.panel = gui.add_panel()
        with self.panel.add_tab("Charts"):
            self.metric = gui.add_dropdown(
                "Pose error", tuple(figures.POSE_ERROR_LABELS), initial_value="te_mm"
            )
            self.worst = gui.add_dropdown("Worst cases", (_PICK_NONE,))
            self.s_est = gui.add_plotly(_empty("S_est", "loading"), aspect=1.3)
            self.outcomes = gui.add_plotly(_empty("Outcomes", "loading"), aspect=1.4)
            self.s_gen = gui.add_plotly(_empty("S_gen", "loading"), aspect=1.4)
        try:  # placement is cosmetic: charts on the left, collapsed until opened
            self.panel.dock_left()
            self.panel.set_width(380)
            self.panel.minimize()
        except Exception:
            pass
        self.worst.on_update(self._picked)
        self._last: tuple[Any, ...] | None = None
        self.metric.on_update(lambda e: self._redraw() if e.client is not None else None)

    def _picked(self, event: viser.GuiEvent) -> None:
        if event.client is None:
            return
        key = self._picks.get(event.target.value)
        if key is not None:
            self._on_pick(key)

    def set_worst(self, items: Sequence[tuple[str, tuple[int, int, int]]] | None) -> None:
        if items is None:
            self.worst.options = ("(computing…)",)
            return
        self._picks = dict(items)
        self.worst.options = (_PICK_NONE, *self._picks) if items else (_PICK_NONE,)

    def update(
        self,
        df: pd.DataFrame | None,
        r: Resolved,
        *,
        from_store: bool,
        worst: Sequence[tuple[str, tuple[int, int, int]]] | None,
    ) -> None:
        if from_store and df is not None:
            worst = _store_worst(df) or worst
        self.set_worst(worst)
        self._last = (df, r)
        self._redraw()

    def _redraw(self) -> None:
        if self._last is None:
            return
        df, r = self._last
        if r.instance is None:
            return
        inst, s = r.instance, r.selection
        n = 0 if df is None else len(df)
        hl = (inst.scene_id, inst.im_id, inst.obj_id, inst.inst)
        metric = str(self.metric.value)
        sig = (n, hl, s.gripper, metric)
        if self._sig.get("s_est") != sig:
            self.s_est.figure = s_est_figure(df, metric=metric, highlight=hl, gripper=s.gripper)
            self._sig["s_est"] = sig
        sig2 = (n, inst.obj_id, s.gripper)
        if self._sig.get("outcomes") != sig2:
            self.outcomes.figure = outcome_breakdown_figure(
                df, obj_id=inst.obj_id, gripper=s.gripper
            )
            self._sig["outcomes"] = sig2
        sig3 = (n, inst.obj_id)
        if self._sig.get("s_gen") != sig3:
            self.s_gen.figure = s_gen_figure(df, obj_id=inst.obj_id)
            self._sig["s_gen"] = sig3


def _store_worst(df: pd.DataFrame) -> list[tuple[str, tuple[int, int, int]]]:
    table = metrics.s_est_table(df)
    table = table[np.isfinite(table["s_est"].astype(float))].sort_values("s_est").head(30)
    return [
        (
            f"scene {int(t.scene_id)} im {int(t.im_id)} #{int(t.inst)} obj {int(t.obj_id)}: "
            f"S_est {t.s_est:.2f} ({t.gripper}, {t.estimator}, {t.condition})",
            (int(t.scene_id), int(t.im_id), int(t.inst)),
        )
        for t in table.itertuples()
    ]
