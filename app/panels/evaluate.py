"""Evaluate all candidates of the selection: the protocol's three stages, with progress."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import viser

if TYPE_CHECKING:
    from viser._gui_handles import GuiProgressBarHandle  # not re-exported by viser 1.1

__all__ = ["EvaluatePanel"]


class EvaluatePanel:
    """Folder "Evaluate": a button that runs every candidate through the protocol's plan
    (:mod:`graspbench_core.protocol`), a progress bar and a status line."""

    def __init__(self, gui: viser.GuiApi, *, on_evaluate: Callable[[], None]) -> None:
        with gui.add_folder("Evaluate", expand_by_default=False):
            gui.add_markdown(
                "Run every candidate at the canonical pose, the library at the GT pose and its "
                "GT successes at the estimate, as the batch runner does (fills the outcome "
                "colours, the transition filters and the charts, for every tab)."
            )
            self.button: viser.GuiButtonHandle = gui.add_button("Evaluate all candidates")
            self.progress: GuiProgressBarHandle = gui.add_progress_bar(0.0)
            self.status: viser.GuiMarkdownHandle = gui.add_markdown("")
        self.button.on_click(lambda e: on_evaluate() if e.client is not None else None)

    def set_progress(self, done: int, total: int) -> None:
        """Show ``done`` of ``total`` trials."""
        self.progress.value = float(100.0 * done / max(total, 1))
        self.status.content = f"{done}/{total} trials"

    def set_running(self, running: bool) -> None:
        """Disable the button while an evaluation runs."""
        self.button.disabled = running

    def set_status(self, text: str) -> None:
        """The status line (markdown)."""
        self.status.content = text
