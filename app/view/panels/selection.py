"""The scrubbing panel: image, instance, gripper, estimator, condition, grasp filter and grasp."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import viser

from app.model.state import FILTERS

__all__ = ["SelectionPanel", "image_label", "instance_label"]

# typed str: the dropdowns' later options are any labels, not only these first ones
_NONE: str = "(none)"
_FIRST_CONDITION: str = "gt->gt"


def image_label(scene_id: int, im_id: int) -> str:
    return f"scene {scene_id} / image {im_id}"


def instance_label(index: int, obj_id: int) -> str:
    return f"#{index}: object {obj_id}"


class SelectionPanel:
    """One folder of dropdowns and the grasp slider.

    ``on_change(field, value)`` is called for user edits only (programmatic updates of the
    widgets do not call back). ``field`` is one of ``image, inst, gripper, estimator, condition,
    grasp_filter, grasp, execute_at``.
    """

    def __init__(
        self,
        gui: viser.GuiApi,
        *,
        images: Sequence[tuple[int, int]],
        grippers: Sequence[str],
        estimators: Sequence[str],
        on_change: Callable[[str, object], None],
    ) -> None:
        self._on_change = on_change
        self._images = {image_label(*k): k for k in images}
        self._grasp_ids: np.ndarray = np.zeros(0, dtype=np.int64)
        self._inst_labels: list[str] = []
        with gui.add_folder("Selection"):
            self.image = gui.add_dropdown("Image", tuple(self._images) or (_NONE,))
            self.inst = gui.add_dropdown("Instance", (_NONE,))
            self.gripper = gui.add_dropdown("Gripper", tuple(grippers))
            self.estimator = gui.add_dropdown("Estimator", tuple(estimators))
            self.condition = gui.add_dropdown("Condition", (_FIRST_CONDITION,))
            self.execute_at = gui.add_dropdown(
                "Execute at", ("estimated pose", "GT pose"), hint="where the trial's TCP goes"
            )
            self.grasp_filter = gui.add_dropdown("Grasp filter", FILTERS)
            self.grasp = gui.add_slider("Grasp", min=0, max=1, step=1, initial_value=0)
            self.prev_next = gui.add_button_group("Prev / next grasp", ("◀ prev", "next ▶"))
            self.grasp_info = gui.add_markdown("")
        self.image.on_update(self._user(lambda v: ("image", self._images.get(v))))
        self.inst.on_update(self._user(lambda v: ("inst", self._inst_index(v))))
        self.gripper.on_update(self._user(lambda v: ("gripper", v)))
        self.estimator.on_update(self._user(lambda v: ("estimator", v)))
        self.condition.on_update(self._user(lambda v: ("condition", v)))
        self.execute_at.on_update(
            self._user(lambda v: ("execute_at", "gt" if v == "GT pose" else "est"))
        )
        self.grasp_filter.on_update(self._user(lambda v: ("grasp_filter", v)))
        self.grasp.on_update(self._user(lambda v: ("grasp", self._grasp_at(int(v)))))
        self.prev_next.on_click(self._step)

    # ---- events ---------------------------------------------------------------------------
    def _user(self, convert: Callable[[Any], tuple[str, object]]) -> Callable[[Any], None]:
        def cb(event: viser.GuiEvent) -> None:
            if event.client is None:  # programmatic update
                return
            field, value = convert(event.target.value)
            if value is not None:
                self._on_change(field, value)

        return cb

    def _inst_index(self, label: str) -> int | None:
        return self._inst_labels.index(label) if label in self._inst_labels else None

    def _grasp_at(self, pos: int) -> int | None:
        if not len(self._grasp_ids):
            return None
        return int(self._grasp_ids[int(np.clip(pos, 0, len(self._grasp_ids) - 1))])

    def _step(self, event: viser.GuiEvent) -> None:
        if event.client is None or not len(self._grasp_ids):
            return
        step = -1 if str(event.target.value).startswith("◀") else 1
        pos = int(np.clip(int(self.grasp.value) + step, 0, len(self._grasp_ids) - 1))
        self._on_change("grasp", int(self._grasp_ids[pos]))

    def step(self, direction: int) -> int | None:
        """The grasp id ``direction`` (+1 / -1) positions away in the filtered list."""
        if not len(self._grasp_ids):
            return None
        pos = int(np.clip(int(self.grasp.value) + direction, 0, len(self._grasp_ids) - 1))
        return int(self._grasp_ids[pos])

    # ---- programmatic updates -------------------------------------------------------------
    def show_image(self, image: tuple[int, int] | None) -> None:
        if image is not None:
            self.image.value = image_label(*image)

    def show_instances(self, obj_ids: Sequence[int], current: int) -> None:
        self._inst_labels = [instance_label(i, o) for i, o in enumerate(obj_ids)] or [_NONE]
        self.inst.options = tuple(self._inst_labels)
        self.inst.value = self._inst_labels[min(current, len(self._inst_labels) - 1)]

    def show_estimator(self, estimator: str, conditions: Sequence[str], condition: str) -> None:
        self.estimator.value = estimator
        self.condition.options = tuple(conditions)
        self.condition.value = condition if condition in conditions else conditions[0]

    def show_gripper(self, gripper: str) -> None:
        self.gripper.value = gripper

    def show_grasps(self, grasp_ids: np.ndarray, current: int, n_total: int, text: str) -> None:
        """The slider runs over the filtered ``grasp_ids``; ``current`` is highlighted."""
        self._grasp_ids = np.asarray(grasp_ids, dtype=np.int64)
        n = len(self._grasp_ids)
        self.grasp.disabled = n <= 1
        self.grasp.max = max(n - 1, 1)
        pos = int(np.searchsorted(self._grasp_ids, current)) if n else 0
        self.grasp.value = min(pos, max(n - 1, 0))
        self.grasp_info.content = text

    @property
    def grasp_ids(self) -> np.ndarray:
        return self._grasp_ids
