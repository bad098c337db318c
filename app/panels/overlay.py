"""Reconstruction overlay: a reconstruction drawn on the GT mesh, coloured by its distance."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import viser

__all__ = ["OverlayPanel"]

_OFF = "(off)"


class OverlayPanel:
    """Folder "Reconstruction overlay". ``on_change(method | None)`` on user choice."""

    def __init__(
        self, gui: viser.GuiApi, *, methods: Sequence[str], on_change: Callable[[str | None], None]
    ) -> None:
        with gui.add_folder("Reconstruction overlay", expand_by_default=False):
            self.method = gui.add_dropdown(
                "Overlay", (_OFF, *methods), hint="reconstruction at the GT pose"
            )
            self.stats = gui.add_markdown(
                "" if methods else "_no reconstructions loaded (--recon)_"
            )
        self.method.on_update(
            lambda e: (
                on_change(None if e.target.value == _OFF else e.target.value)
                if e.client is not None
                else None
            )
        )

    def show_stats(self, text: str) -> None:
        self.stats.content = text
