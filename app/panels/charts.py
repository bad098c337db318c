"""The "Charts" folder: opens the plotly side panel on request (plotly ships ~3.5 MB of
JavaScript to the page, so only when asked for)."""

from __future__ import annotations

from collections.abc import Callable

import viser

__all__ = ["ChartsPanel"]


class ChartsPanel:
    """Folder "Charts" with the button that opens the side panel (disabled once open)."""

    def __init__(self, gui: viser.GuiApi, *, on_open: Callable[[], object]) -> None:
        with gui.add_folder("Charts", expand_by_default=False):
            self.button: viser.GuiButtonHandle = gui.add_button("Open charts panel")
        self.button.on_click(lambda e: on_open() if e.client is not None else None)

    def opened(self) -> None:
        """The side panel is open: the button has done its job."""
        self.button.disabled = True
