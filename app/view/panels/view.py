"""The "View" folder: what the 3D view shows, how the GT object is drawn, the camera, the legend."""

from __future__ import annotations

from collections.abc import Callable

import viser

from app.view.scene import (
    COLOR_EST,
    COLOR_EST_GRIPPER,
    COLOR_GT,
    CONTACT_COLOR,
    GT_STYLES,
    PARTS_SHOWN_AT_START,
    PENETRATION_COLOR,
    SELECTED_COLOR,
    UNTESTED_COLOR,
)
from graspbench_core.vocabulary import OUTCOME_COLORS, OUTCOMES

__all__ = ["PART_LABELS", "ViewPanel", "compact_legend_html", "legend_html"]

PART_LABELS: dict[str, str] = {
    "gt": "GT object",
    "est": "Estimate",
    "context": "Other objects",
    "candidates": "Candidates",
    "ghost": "Ghost gripper at GT",
    "gripper": "Executing gripper",
    "axes": "World axes",
}
"""The toggle of each of :data:`app.view.scene.PARTS`."""


def _swatch(rgb: tuple[int, int, int], text: str, *, opacity: float = 1.0) -> str:
    r, g, b = rgb
    return (
        f'<span style="display:inline-block;width:0.8em;height:0.8em;margin-right:0.3em;'
        f'background:rgba({r},{g},{b},{opacity})"></span>{text}'
    )


def legend_html() -> str:
    """What each colour of the 3D view means (``data-legend`` for tests)."""
    items = [
        _swatch(COLOR_GT, "GT object: the physical object, true pose"),
        _swatch(COLOR_EST, "estimate: the object at the estimated pose (red outline)"),
        _swatch(COLOR_EST_GRIPPER, "gripper executing the grasp (at the estimate)"),
        _swatch(COLOR_GT, "ghost gripper: the same grasp at the GT pose", opacity=0.25),
        _swatch(SELECTED_COLOR, "selected candidate"),
        _swatch(UNTESTED_COLOR, "candidate not tested yet"),
        *(_swatch(_hex_rgb(OUTCOME_COLORS[o]), o) for o in OUTCOMES if o in OUTCOME_COLORS),
        _swatch(CONTACT_COLOR, "contact point (replay)"),
        _swatch(PENETRATION_COLOR, "deepest penetration (collision)"),
    ]
    return (
        '<div data-legend="1" style="font-size:0.85em;line-height:1.5">'
        + "<br>".join(items)
        + "<br>black line: GT origin → estimate origin, with the error</div>"
    )


def _hex_rgb(color: str) -> tuple[int, int, int]:
    c = color.lstrip("#")
    return (int(c[0:2], 16), int(c[2:4], 16), int(c[4:6], 16))


def compact_legend_html() -> str:
    """The colours of the 3D view in three short lines, always on screen (``data-legend``;
    the View folder holds the long one)."""
    objects = " ".join(
        [
            _swatch(COLOR_GT, "GT (true pose)"),
            _swatch(COLOR_EST, "estimate (red outline)"),
            _swatch(COLOR_EST_GRIPPER, "gripper at the estimate"),
            _swatch(COLOR_GT, "ghost at GT", opacity=0.25),
        ]
    )
    outcomes = " ".join(_swatch(_hex_rgb(OUTCOME_COLORS[o]), o) for o in OUTCOMES if o != "missed")
    marks = " ".join(
        [
            _swatch(SELECTED_COLOR, "selected"),
            _swatch(UNTESTED_COLOR, "untested"),
            _swatch(CONTACT_COLOR, "contact"),
            _swatch(PENETRATION_COLOR, "penetration"),
        ]
    )
    return (
        '<div data-legend="compact" style="font-size:0.78em;line-height:1.45">'
        f"{objects}<br>candidates: {outcomes}<br>{marks}</div>"
    )


class ViewPanel:
    """Folder "View". Callbacks: ``on_toggle(part, visible)``, ``on_style(style)``,
    ``on_frame()`` (frame the selected grasp; its result is ignored), ``on_follow(bool)``
    (re-frame on every selection change; off: the camera stays where the user put it)."""

    def __init__(
        self,
        gui: viser.GuiApi,
        *,
        on_toggle: Callable[[str, bool], None],
        on_style: Callable[[str], None],
        on_frame: Callable[[], object],
        on_follow: Callable[[bool], None],
    ) -> None:
        with gui.add_folder("View", expand_by_default=False):
            self.toggles: dict[str, viser.GuiCheckboxHandle] = {}
            for part, label in PART_LABELS.items():
                box = gui.add_checkbox(label, initial_value=PARTS_SHOWN_AT_START[part])
                box.on_update(
                    lambda e, part=part: (
                        on_toggle(part, bool(e.target.value)) if e.client is not None else None
                    )
                )
                self.toggles[part] = box
            self.gt_style = gui.add_dropdown(
                "GT drawn as",
                GT_STYLES,
                initial_value="solid",
                hint="translucent automatically while a reconstruction overlay is shown",
            )
            self.frame_button = gui.add_button(
                "Frame the grasp", hint="camera on the selected grasp, across its closing axis"
            )
            self.follow = gui.add_checkbox(
                "Re-frame on selection change",
                initial_value=True,
                hint="frame the object and the gripper on every selection change; turns off "
                "when you move the camera (tick it to frame again)",
            )
            self.legend = gui.add_html(legend_html())
        self.gt_style.on_update(
            lambda e: on_style(str(e.target.value)) if e.client is not None else None
        )

        def frame(e: viser.GuiEvent) -> None:
            if e.client is not None:
                on_frame()

        self.frame_button.on_click(frame)
        self.follow.on_update(
            lambda e: on_follow(bool(e.target.value)) if e.client is not None else None
        )
