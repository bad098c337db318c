"""What-if pose error: translation (mm) and rotation (deg) sliders added to the GT pose."""

from __future__ import annotations

from collections.abc import Callable

import viser

__all__ = ["WhatIfPanel"]

MAX_T_MM = 50.0
MAX_R_DEG = 45.0


class WhatIfPanel:
    """Folder "What-if pose error". ``on_change(t_mm, r_deg)`` on every user edit."""

    def __init__(
        self,
        gui: viser.GuiApi,
        *,
        on_change: Callable[[tuple[float, float, float], tuple[float, float, float]], None],
    ) -> None:
        self._on_change = on_change
        with gui.add_folder("What-if pose error", expand_by_default=False):
            gui.add_markdown("Error in the object frame, added to the GT pose.")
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
            self.reset_button = gui.add_button("Reset error")
        for h in (*self.t, *self.r):
            h.on_update(self._changed)
        self.reset_button.on_click(self._reset)

    def get(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        t = tuple(float(h.value) for h in self.t)
        r = tuple(float(h.value) for h in self.r)
        return t, r  # type: ignore[return-value]

    def set(self, t_mm: tuple[float, float, float], r_deg: tuple[float, float, float]) -> None:
        for h, v in zip(self.t, t_mm, strict=True):
            h.value = float(v)
        for h, v in zip(self.r, r_deg, strict=True):
            h.value = float(v)

    def _changed(self, event: viser.GuiEvent) -> None:
        if event.client is None:
            return
        self._on_change(*self.get())

    def _reset(self, event: viser.GuiEvent) -> None:
        self.set((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self._on_change(*self.get())
