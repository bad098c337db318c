"""The selection's outcomes: computed in the background (or on request), with progress."""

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

    def __init__(self, gui: viser.GuiApi, *, on_evaluate: Callable[[], object]) -> None:
        """``on_evaluate()``: run the evaluation (what it returns is ignored)."""
        with gui.add_folder("Evaluate"):
            gui.add_markdown(
                "Outcomes of the selection's candidates, as the batch runner computes them "
                "(every candidate at the canonical pose, the library at the GT pose, its GT "
                "successes at the estimate). Unknown ones are computed in the background when "
                "the selection changes; they colour the candidates, fill the filters and the "
                "charts, for every tab, and are kept across reloads."
            )
            self.button: viser.GuiButtonHandle = gui.add_button("Evaluate all candidates")
            self.progress: GuiProgressBarHandle = gui.add_progress_bar(0.0)
            self.status: viser.GuiMarkdownHandle = gui.add_markdown("")

        def clicked(e: viser.GuiEvent) -> None:
            if e.client is not None:
                on_evaluate()

        self.button.on_click(clicked)

    def set_progress(self, fraction: float, text: str) -> None:
        """Show a step's progress: ``fraction`` (0-1) on the bar, ``text`` below it."""
        self.progress.value = float(100.0 * min(max(fraction, 0.0), 1.0))
        self.status.content = text

    def clear(self) -> None:
        """No evaluation shown: an empty bar and status."""
        self.progress.value = 0.0
        self.status.content = ""

    def set_running(self, running: bool) -> None:
        """Disable the button while an evaluation runs."""
        self.button.disabled = running

    def set_status(self, text: str) -> None:
        """The status line (markdown)."""
        self.status.content = text
