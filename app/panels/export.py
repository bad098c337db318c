"""Export the current replay as a ``.viser`` recording and a static page that plays it."""

from __future__ import annotations

import html
from collections.abc import Callable

import viser

__all__ = ["ExportPanel"]


class ExportPanel:
    """Folder "Export". ``on_export()`` returns the folder written (or raises ValueError)."""

    def __init__(self, gui: viser.GuiApi, *, on_export: Callable[[], str]) -> None:
        self._on_export = on_export
        with gui.add_folder("Export", expand_by_default=False):
            self.button = gui.add_button("Export replay")
            self.status = gui.add_markdown("")
        self.button.on_click(self._clicked)

    def _clicked(self, event: viser.GuiEvent) -> None:
        if event.client is None:
            return
        self.button.disabled = True
        self.status.content = "_exporting…_"
        try:
            out = self._on_export()
            self.status.content = (
                f"written to `{html.escape(out)}`: serve it with "
                f"`python -m http.server -d {html.escape(out)}` and open `/open.html`"
            )
        except (ValueError, OSError) as exc:
            self.status.content = f"export failed: {html.escape(str(exc))}"
        finally:
            self.button.disabled = False
