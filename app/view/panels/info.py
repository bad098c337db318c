"""Data problems and the current instance's pose errors."""

from __future__ import annotations

import html
from collections.abc import Sequence

import numpy as np
import viser

from graspbench_core.pose_errors import PoseErrors

__all__ = ["InfoPanel", "errors_markdown", "problems_markdown"]


def errors_markdown(
    errors: PoseErrors | None, *, s_est: float | None = None, s_est_robust: float | None = None
) -> str:
    """A markdown table of the six BOP errors (and ``S_est`` when known: on all library grasps,
    the paper's reading, and on the knife-edge-checked robust ones)."""
    if errors is None:
        return "_no estimate: pose errors unavailable_"
    rows = [
        ("te", f"{errors.te_mm:.1f} mm"),
        ("re", f"{errors.re_deg:.2f} deg"),
        ("ADD", f"{errors.add_mm:.1f} mm"),
        ("ADI", f"{errors.adi_mm:.1f} mm"),
        ("MSSD", f"{errors.mssd_mm:.1f} mm"),
        ("MSPD", f"{errors.mspd_px:.1f} px"),
    ]
    if s_est is not None:
        rows.append(("S_est", "n/a" if not np.isfinite(s_est) else f"{s_est:.2f}"))
        robust = (
            "n/a"
            if s_est_robust is None or not np.isfinite(s_est_robust)
            else (f"{s_est_robust:.2f}")
        )
        rows.append(("S_est, robust grasps", robust))
    return "| error | value |\n|---|---|\n" + "\n".join(f"| {a} | {b} |" for a, b in rows)


def problems_markdown(problems: Sequence[str], *, limit: int = 12) -> str:
    if not problems:
        return ""
    items = [f"- {html.escape(p)}" for p in problems[:limit]]
    if len(problems) > limit:
        items.append(f"- ... and {len(problems) - limit} more (see the server log)")
    return "**Problems**\n\n" + "\n".join(items)


class InfoPanel:
    """Folder "Info": what was loaded, problems of the data and of the selection, pose errors."""

    def __init__(self, gui: viser.GuiApi, *, summary: str) -> None:
        with gui.add_folder("Info"):
            self.summary = gui.add_markdown(summary)
            self.first_view = gui.add_markdown("")
            self.gripper = gui.add_markdown("")
            self.data_problems = gui.add_markdown("")
            self.selection_problems = gui.add_markdown("")
            self.status = gui.add_markdown("")
        with gui.add_folder("Pose errors"):
            self.errors = gui.add_markdown("")
            self.estimate = gui.add_markdown("")

    def show_data_problems(self, problems: Sequence[str]) -> None:
        self.data_problems.content = problems_markdown(problems)

    def show_selection_problems(self, problems: Sequence[str]) -> None:
        self.selection_problems.content = (
            "" if not problems else "\n".join(f"⚠ {html.escape(p)}  " for p in problems)
        )

    def show_gripper(self, display_name: str, model_source: str, source: str) -> None:
        """Which gripper model the scene and the live trials use (approximate ones say so)."""
        label = {
            "real": "real model",
            "packaged": "packaged model",
            "approximate": "**APPROXIMATE** model, generated from published dimensions",
        }.get(model_source, f"{model_source} model")
        self.gripper.content = (
            f"Gripper **{html.escape(display_name)}**: {label}  \n_{html.escape(source)}_"
        )

    def show_first_view(self, text: str) -> None:
        """Where the page opened and why (or that the scout is still looking)."""
        self.first_view.content = text

    def show_status(self, text: str) -> None:
        self.status.content = text

    def show_errors(
        self,
        errors: PoseErrors | None,
        *,
        s_est: float | None = None,
        s_est_robust: float | None = None,
        note: str = "",
    ) -> None:
        self.errors.content = errors_markdown(errors, s_est=s_est, s_est_robust=s_est_robust)
        self.estimate.content = note
