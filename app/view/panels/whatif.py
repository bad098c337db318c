"""What-if pose error: a mode of its own, sliders that start at the estimate's error, and the
tolerance sweep of the selected grasp."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import plotly.graph_objects as go
import viser

from graspbench_core.tolerance import AXES, ToleranceSweep
from graspbench_core.vocabulary import OUTCOME_COLORS, TRIAL_OUTCOMES

__all__ = ["SWEEP_ALONG", "WhatIfPanel", "sweep_figure"]

MAX_T_MM = 50.0
MAX_R_DEG = 45.0
SWEEP_ALONG: tuple[str, ...] = ("the estimate's error", *AXES)
"""What the tolerance sweep follows: the estimate's error scaled 0 to 2x, or one axis."""


class WhatIfPanel:
    """Folder "What-if pose error". ``on_change(t_mm, r_deg)`` on every slider edit (which
    turns the mode on), ``on_mode(bool)`` for the mode's checkbox, ``on_reset()`` back to the
    estimate, ``on_sweep(along)`` for the tolerance sweep."""

    def __init__(
        self,
        gui: viser.GuiApi,
        *,
        on_change: Callable[[tuple[float, float, float], tuple[float, float, float]], None],
        on_mode: Callable[[bool], None] = lambda on: None,
        on_reset: Callable[[], None] = lambda: None,
        on_sweep: Callable[[str], Any] = lambda along: None,
    ) -> None:
        self._on_change = on_change
        self._gui = gui
        with gui.add_folder("What-if pose error", expand_by_default=False) as folder:
            self.folder = folder
            self.mode = gui.add_checkbox(
                "What-if mode",
                initial_value=False,
                hint="on: the estimate is the GT pose plus the sliders' error (moving a slider "
                "turns it on); off: the estimator's own pose",
            )
            self.note = gui.add_markdown(
                "Error in the object frame, on the GT pose. The sliders start at the estimate's "
                "own error."
            )
            self.t = [
                gui.add_slider(
                    f"t{a} (mm)", min=-MAX_T_MM, max=MAX_T_MM, step=0.5, initial_value=0.0
                )
                for a in "xyz"
            ]
            self.r = [
                gui.add_slider(
                    f"r{a} (deg)", min=-MAX_R_DEG, max=MAX_R_DEG, step=0.5, initial_value=0.0
                )
                for a in "xyz"
            ]
            self.reset_button = gui.add_button("Reset to the estimate")
            self.along = gui.add_dropdown(
                "Sweep along",
                SWEEP_ALONG,
                hint="the estimate's error scaled 0 to 2x, or one axis (mm / deg, up to the "
                "sliders' range)",
            )
            self.sweep_button = gui.add_button(
                "Tolerance sweep",
                hint="run the selected grasp at 11 errors along the direction and plot the outcome",
            )
            self.sweep_status = gui.add_markdown("")
        self.sweep_plot: Any = None
        for h in (*self.t, *self.r):
            h.on_update(self._changed)
        self.mode.on_update(
            lambda e: on_mode(bool(e.target.value)) if e.client is not None else None
        )
        self.reset_button.on_click(lambda e: on_reset() if e.client is not None else None)
        self.sweep_button.on_click(
            lambda e: on_sweep(str(self.along.value)) if e.client is not None else None
        )

    def get(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        t = tuple(float(h.value) for h in self.t)
        r = tuple(float(h.value) for h in self.r)
        return t, r  # type: ignore[return-value]

    def set(self, t_mm: tuple[float, float, float], r_deg: tuple[float, float, float]) -> None:
        """Put the sliders at an error (their range grows to hold it)."""
        for handles, values, step in ((self.t, t_mm, 0.5), (self.r, r_deg, 0.5)):
            for h, v in zip(handles, values, strict=True):
                v = round(float(v) / step) * step
                bound = math.ceil(abs(v) / 10.0) * 10.0
                if bound > h.max:
                    h.max, h.min = bound, -bound
                if h.value != v:
                    h.value = v

    def show_mode(self, on: bool, *, has_estimate: bool) -> None:
        """The mode's checkbox as the selection has it; Reset only where it can return."""
        if self.mode.value != on:
            self.mode.value = on
        self.reset_button.disabled = not (on or has_estimate)

    def show_sweep(self, text: str, figure: Any = None) -> None:
        """The sweep's status line, and its plot (added on the first sweep)."""
        self.sweep_status.content = text
        if figure is None:
            return
        if self.sweep_plot is None:
            with self.folder:
                self.sweep_plot = self._gui.add_plotly(figure, aspect=0.7)
        else:
            self.sweep_plot.figure = figure

    def _changed(self, event: viser.GuiEvent) -> None:
        if event.client is None:
            return
        self._on_change(*self.get())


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
