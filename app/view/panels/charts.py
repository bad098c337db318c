"""The "Charts" tab's start: shows the plotly charts on request (plotly ships ~3.5 MB of
JavaScript to the page, so only when asked for); they are drawn in the same tab."""

from __future__ import annotations

from collections.abc import Callable

import viser

__all__ = ["ChartsPanel"]


class ChartsPanel:
    """What the Charts tab holds and the button that shows them (hidden once they are shown)."""

    def __init__(self, gui: viser.GuiApi, *, on_open: Callable[[], object]) -> None:
        self.intro = gui.add_markdown(
            "S_est against each of the six pose errors for every known instance of the "
            "gripper and condition, the outcome shares per stage, S_gen per gripper and the "
            "worst cases (choosing one selects that instance; hover a point for its instance)."
        )
        self.button: viser.GuiButtonHandle = gui.add_button("Show charts")

        def clicked(e: viser.GuiEvent) -> None:
            if e.client is not None:
                on_open()

        self.button.on_click(clicked)

    def opened(self) -> None:
        """The charts are shown: the button has done its job."""
        self.button.visible = False
