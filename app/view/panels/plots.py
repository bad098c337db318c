"""Side panel of plotly charts (from a store's rows, or from this client's live trials).

viser 1.1.1 reports no plotly click events to Python, so choosing an instance goes through the
"Worst cases" dropdown next to the charts.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pandas as pd
import plotly.graph_objects as go
import viser

from app.model.state import Resolved, store_condition
from graspbench_core import figures, metrics
from graspbench_core.vocabulary import OUTCOME_COLORS, OUTCOMES

__all__ = [
    "PlotsPanel",
    "outcome_breakdown_figure",
    "s_est_figure",
    "s_gen_figure",
    "worst_by_s_est",
]

_PICK_NONE: str = "(choose an instance)"  # str: the list's other options are any labels
MIN_REDRAW_INTERVAL_S = 1.0
"""A plot gets a new figure at most this often (see :meth:`PlotsPanel._redraw`)."""


def _fixed_margins(fig: go.Figure, *, legend_below: bool = False) -> go.Figure:
    """No automatic margins: plotly.js re-plots a figure whose legend or axis labels push its
    margins, asynchronously, and a figure replaced (new rows arrived) before that redraw makes
    it throw ``_redrawFromAutoMarginCount`` in the page. Margins fixed, legend placed inside
    them (below the plot or above it)."""
    fig.update_layout(margin_autoexpand=False)
    fig.update_xaxes(automargin=False)
    fig.update_yaxes(automargin=False)
    if legend_below:
        fig.update_layout(legend={"orientation": "h", "x": 0, "y": -0.12, "yanchor": "top"})
    else:
        fig.update_layout(
            legend={"orientation": "h", "x": 0, "y": 1.0, "yanchor": "bottom", "font": {"size": 10}}
        )
    return fig


def _empty(title: str, why: str) -> go.Figure:
    fig = go.Figure()
    fig.update_layout(
        title={"text": title, "font": {"size": 13}},
        height=260,
        xaxis_visible=False,
        yaxis_visible=False,
        margin={"t": 50, "l": 40, "r": 10, "b": 30},
    )
    fig.add_annotation(text=why, showarrow=False, x=0.5, y=0.5, xref="paper", yref="paper")
    return _fixed_margins(fig)


_STAGE_LABELS = {
    "library": "library<br>(canonical pose)",
    "gt": "gt<br>(true pose)",
    "est": "est<br>(estimate)",
}


def outcome_breakdown_figure(df: pd.DataFrame | None, *, obj_id: int, gripper: str) -> go.Figure:
    """Outcome shares per stage (library / gt / est) for one object and gripper, every known
    trial (all instances and estimators)."""
    title = f"Outcomes: object {obj_id}, {gripper}"
    if df is None or df.empty:
        return _empty(title, "no trials yet")
    sub = df[(df["obj_id"] == obj_id) & (df["gripper"].astype(str) == gripper)]
    if sub.empty:
        return _empty(title, "no trials for this object and gripper yet")
    table = metrics.outcome_table(sub, by=["stage"])
    order = {s: i for i, s in enumerate(("library", "gt", "est"))}
    table = table.sort_values("stage", key=lambda s: s.map(order))
    x = [_STAGE_LABELS.get(str(st), str(st)) for st in table["stage"]]
    fig = go.Figure()
    for o in OUTCOMES:
        fig.add_bar(
            x=x,
            y=table[f"share_{o}"],
            name=o,
            marker_color=OUTCOME_COLORS[o],
            text=table[f"n_{o}"],
            hovertemplate=f"{o}: %{{y:.2f}} of the trials (%{{text}})<extra></extra>",
        )
    fig.update_layout(
        title={"text": title, "font": {"size": 13}, "y": 0.97},
        barmode="stack",
        height=340,
        margin={"t": 85, "l": 60, "r": 10, "b": 75},
        xaxis_title="stage (where the grasp was executed)",
        yaxis_title="share of trials",
        yaxis_tickformat=".2f",
        yaxis_range=[0, 1],
    )
    return _fixed_margins(fig)


def s_est_figure(
    df: pd.DataFrame | None,
    *,
    highlight: tuple[int, int, int, int] | None,
    gripper: str,
    condition: str | None = None,
) -> go.Figure:
    """``S_est`` against each pose error, every known instance of this gripper (and condition),
    the current instance ringed."""
    title = "S_est against each pose error"
    if df is None or df.empty or not df["stage"].isin(["gt", "est"]).any():
        return _empty(title, "needs gt and est trials (a store, or evaluations)")
    table = metrics.s_est_table(df)
    fig = figures.s_est_error_grid_figure(
        table, gripper=gripper, condition=condition, highlight=highlight
    )
    fig.update_layout(margin={"t": 70, "l": 55, "r": 10, "b": 75})
    return _fixed_margins(fig, legend_below=True)


def s_gen_figure(df: pd.DataFrame | None, *, obj_id: int) -> go.Figure:
    """``S_gen`` of each gripper on this object (library rows)."""
    title = f"S_gen per gripper, object {obj_id}"
    if df is None or df.empty or not (df["stage"] == "library").any():
        return _empty(title, "needs library trials (a store, or evaluations)")
    table = metrics.s_gen_table(df)
    table = table[table["obj_id"] == obj_id]
    if table.empty:
        return _empty(title, "no library trials for this object yet")
    labels = figures.gripper_labels(df)  # approximate models are named as such
    fig = go.Figure()
    for src, part in table.groupby("mesh_source"):
        x = [labels.get(str(g), str(g)) for g in part["gripper"]]
        fig.add_bar(
            x=x,
            y=part["s_gen"],
            name=f"planned on {src}",
            text=[f"{v:.2f}" for v in part["s_gen"]],
            textposition="outside",
            hovertemplate="%{x}: S_gen %{y:.2f}<extra></extra>",
        )
    fig.update_layout(
        title={"text": title, "font": {"size": 13}, "y": 0.97},
        height=340,
        margin={"t": 85, "l": 60, "r": 10, "b": 110},
        yaxis_range=[0, 1.1],
        yaxis_tickformat=".2f",
        xaxis_title="gripper",
        yaxis_title="S_gen (share of candidates that hold)",
    )
    return _fixed_margins(fig)


def worst_by_s_est(
    df: pd.DataFrame | None, *, gripper: str | None = None, estimator: str | None = None
) -> list[tuple[str, tuple[int, int, int]]]:
    """The known instances with the lowest ``S_est`` (of ``gripper`` / ``estimator`` when they
    have any), worst first, as ``(label, (scene_id, im_id, inst))``."""
    if df is None or not len(df) or not df["stage"].isin(["est"]).any():
        return []
    table = metrics.s_est_table(df)
    table = table[np.isfinite(table["s_est"].astype(float))]
    for col, value in (("gripper", gripper), ("estimator", estimator)):
        if value is not None and (table[col].astype(str) == value).any():
            table = table[table[col].astype(str) == value]
    table = table.sort_values(["s_est", "te_mm"], ascending=[True, False]).head(30)
    return [
        (
            f"S_est {t.s_est:.2f} · te {t.te_mm:.2f} mm · scene {int(t.scene_id)} im "
            f"{int(t.im_id)} #{int(t.inst)} obj {int(t.obj_id)} ({t.gripper}, {t.estimator}, "
            f"{t.condition})",
            (int(t.scene_id), int(t.im_id), int(t.inst)),
        )
        for t in table.itertuples()
    ]


class PlotsPanel:
    """The charts and a worst-cases picker, in ``container`` (the page's Charts tab; None: a
    docked side panel of their own, as on export pages).

    ``on_pick((scene_id, im_id, inst))`` when the user chooses a worst case.
    """

    def __init__(
        self,
        gui: viser.GuiApi,
        *,
        on_pick: Callable[[tuple[int, int, int]], None],
        df: pd.DataFrame | None = None,
        resolved: Resolved | None = None,
        container: Any = None,
    ) -> None:
        self._on_pick = on_pick
        self._picks: dict[str, tuple[int, int, int]] = {}
        self._worst_key: object = None
        self._rerank = False
        self._sig: dict[str, object] = {}
        # the first figures are drawn before the plots are added: a placeholder replaced while
        # plotly still lays it out makes plotly.js throw ("_redrawFromAutoMarginCount")
        first = self._figures(df, resolved) if resolved is not None else {}
        if container is None:
            self.panel = gui.add_panel()
            try:  # placement is cosmetic: charts on the left, open (the user asked for them);
                # placed before the plots exist, so no plot is re-laid out (purged) mid-draw
                self.panel.dock_left()
                self.panel.set_width(460)
            except Exception:
                pass
            container = self.panel.add_tab("Charts")
        with container:
            self.source = gui.add_markdown("")
            self.worst = gui.add_dropdown(
                "Worst cases", (_PICK_NONE,), hint="the known instances with the lowest S_est"
            )
            self.s_est = gui.add_plotly(
                first.get("s_est", (None, _empty("S_est", "loading")))[1], aspect=1.5
            )
            self.outcomes = gui.add_plotly(
                first.get("outcomes", (None, _empty("Outcomes", "loading")))[1], aspect=1.3
            )
            self.s_gen = gui.add_plotly(
                first.get("s_gen", (None, _empty("S_gen", "loading")))[1], aspect=1.3
            )
        self._sig = {k: sig for k, (sig, _) in first.items()}
        self._sent_at: dict[str, float] = dict.fromkeys(first, time.monotonic())
        self._redraw_lock = threading.RLock()
        self._timer: threading.Timer | None = None
        self.worst.on_update(self._picked)
        self._last: tuple[Any, ...] | None = None

    def _picked(self, event: viser.GuiEvent) -> None:
        if event.client is None:
            return
        key = self._picks.get(event.target.value)
        if key is not None:
            self._rerank = True  # the next update ranks the list anew
            self._on_pick(key)

    def set_worst(
        self, items: Sequence[tuple[str, tuple[int, int, int]]] | None, key: object = None
    ) -> None:
        """The worst-cases list for the selection ``key`` (gripper, estimator, condition). Once
        it holds cases, it keeps its order while rows arrive (a list re-sorting under the
        cursor makes a click land on another case): it is ranked anew when ``key`` changes or
        after a pick."""
        if items is None:
            if not self._picks:
                self.worst.options = ("(computing…)",)
            return
        if self._picks and key == self._worst_key and not self._rerank:
            return
        self._worst_key, self._rerank = key, False
        self._picks = dict(items)
        self.worst.options = (_PICK_NONE, *self._picks) if items else (_PICK_NONE,)

    def update(
        self,
        df: pd.DataFrame | None,
        r: Resolved,
        *,
        from_store: bool,
        worst: Sequence[tuple[str, tuple[int, int, int]]] | None,
        note: str = "",
    ) -> None:
        """Draw ``df`` (every known row: the store's, or the shared cache's) for ``r``; the
        worst cases by S_est from ``df`` (``worst``, by te, while no S_est is known)."""
        s = r.selection
        ranked = worst_by_s_est(df, gripper=s.gripper, estimator=s.estimator)
        self.set_worst(ranked or worst, key=(s.gripper, s.estimator, s.condition, bool(ranked)))
        n = 0 if df is None else len(df)
        where = "the store" if from_store else "every evaluation on this server (shared cache)"
        self.source.content = (
            f"_{n} trials from {where}; worst cases ranked by "
            f"{'S_est' if ranked else 'te (no S_est known yet)'}_"
            + (f"  \n**{note}**" if note else "")
        )
        self._last = (df, r)
        self._redraw()

    @staticmethod
    def _charts(
        df: pd.DataFrame | None, r: Resolved | None
    ) -> dict[str, tuple[object, Callable[[], go.Figure]]]:
        """``{chart: (signature, draw)}`` of the three charts for ``df`` and ``r``: a chart is
        redrawn only when its signature changes (empty without an instance)."""
        if r is None or r.instance is None:
            return {}
        inst, s = r.instance, r.selection
        n = 0 if df is None else len(df)
        hl = (inst.scene_id, inst.im_id, inst.obj_id, inst.inst)
        condition = store_condition(s.condition)
        return {
            "s_est": (
                (n, hl, s.gripper, condition),
                lambda: s_est_figure(df, highlight=hl, gripper=s.gripper, condition=condition),
            ),
            "outcomes": (
                (n, inst.obj_id, s.gripper),
                lambda: outcome_breakdown_figure(df, obj_id=inst.obj_id, gripper=s.gripper),
            ),
            "s_gen": ((n, inst.obj_id), lambda: s_gen_figure(df, obj_id=inst.obj_id)),
        }

    def _figures(
        self, df: pd.DataFrame | None, r: Resolved | None
    ) -> dict[str, tuple[object, go.Figure]]:
        return {k: (sig, draw()) for k, (sig, draw) in self._charts(df, r).items()}

    def _redraw(self) -> None:
        """Send the charts whose inputs changed, each at most once per
        :data:`MIN_REDRAW_INTERVAL_S` (a later change waits and the newest is sent): two
        figures for one plot in one message batch make viser's client purge a plot plotly.js is
        still finishing, which throws ``_redrawFromAutoMarginCount`` in the page."""
        with self._redraw_lock:
            if self._last is None:
                return
            df, r = self._last
            handles = {"s_est": self.s_est, "outcomes": self.outcomes, "s_gen": self.s_gen}
            now = time.monotonic()
            wait = 0.0
            for name, (sig, draw) in self._charts(df, r).items():
                if self._sig.get(name) == sig:
                    continue
                left = self._sent_at.get(name, -1e9) + MIN_REDRAW_INTERVAL_S - now
                if left > 0:
                    wait = max(wait, left)
                    continue
                handles[name].figure = draw()
                self._sig[name] = sig
                self._sent_at[name] = now
            if wait > 0 and (self._timer is None or not self._timer.is_alive()):
                self._timer = threading.Timer(wait + 0.01, self._redraw)
                self._timer.daemon = True
                self._timer.start()
