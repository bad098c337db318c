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
            name = html.escape(out.rstrip("/").rsplit("/", 1)[-1])
            self.status.content = (
                f"<span data-export='{name}'>downloaded as **{name}.zip**: open `replay.html` "
                f"from it (works from disk or any static host). Also kept on the server in "
                f"`{html.escape(out)}`.</span>"
            )
        except (ValueError, OSError) as exc:
            self.status.content = f"export failed: {html.escape(str(exc))}"
        finally:
            self.button.disabled = False
