"""Reconstruction overlay: a reconstruction drawn on the GT mesh, coloured by its distance."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import viser

from app.view.overlay import RANGES

__all__ = ["CONDITION", "OFF", "OverlayPanel"]

OFF = "(off)"
CONDITION = "the condition's reconstruction"
"""The overlay follows the selected condition's reconstruction (none for gt->gt)."""


class OverlayPanel:
    """Folder "Reconstruction overlay". ``on_change(choice)`` on a user choice of method
    (:data:`OFF`, :data:`CONDITION` or a method's name) or colour range."""

    def __init__(
        self,
        gui: viser.GuiApi,
        *,
        methods: Sequence[str],
        on_change: Callable[[str], None],
        on_range: Callable[[str], None] = lambda r: None,
    ) -> None:
        self._gui = gui
        with gui.add_folder("Reconstruction overlay", expand_by_default=False) as folder:
            self.folder = folder
            self.method = gui.add_dropdown(
                "Overlay",
                (OFF, CONDITION, *methods) if methods else (OFF,),
                hint="a reconstruction at the GT pose, coloured by its distance to the GT mesh",
            )
            self.range = gui.add_dropdown(
                "Colour range",
                tuple(RANGES),
                hint="auto: red at the distances' 95th percentile; fixed: one scale for all",
            )
            self.stats = gui.add_markdown(
                "" if methods else "_no reconstructions loaded (--recon or [mesh_sources])_"
            )
        self.histogram: Any = None
        self.method.on_update(
            lambda e: on_change(str(e.target.value)) if e.client is not None else None
        )
        self.range.on_update(
            lambda e: on_range(str(e.target.value)) if e.client is not None else None
        )

    def show_stats(self, text: str, histogram: Any = None) -> None:
        """The summary line, and the distances' histogram (hidden without one)."""
        self.stats.content = text
        if histogram is None:
            if self.histogram is not None:
                self.histogram.visible = False
            return
        if self.histogram is None:
            with self.folder:
                self.histogram = self._gui.add_plotly(histogram, aspect=0.6)
        else:
            self.histogram.figure = histogram
            self.histogram.visible = True
