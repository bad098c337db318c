"""One connected browser: its selection, its scene, its panels, its trials and replay.

Every client gets a :class:`ClientSession` (per-client state: two browsers choose, run and
replay independently). GUI callbacks run on viser's thread pool; a session serialises its own
updates with a lock, runs trials on the server's shared
:class:`~app.workers.trial_pool.TrialPool` (never in
the event loop) and plays replays on its own :class:`~app.view.replay.ReplayPlayer` thread, each
frame inside ``client.atomic()``. :meth:`close` (client left) cancels its work.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import viser

from app.model.background import Evaluation, background_evaluations, evaluation_key
from app.model.data import WHAT_IF, InspectorData
from app.model.first_view import FirstView, first_view_scout
from app.model.live import LiveRows
from app.model.selection_model import SelectionModel
from app.model.state import GraspOutcomes, Resolved, Selection, filter_grasps, resolve
from app.view.panels import (
    ChartsPanel,
    EvaluatePanel,
    ExportPanel,
    InfoPanel,
    OverlayPanel,
    PlotsPanel,
    SelectionPanel,
    TrialPanel,
    ViewPanel,
    WhatIfPanel,
    compact_legend_html,
)
from app.view.replay import ReplayPlayer
from app.view.scene import SceneView, frame_grasp, look_from, outcome_rgb
from app.view.trials import TrialController, TrialRecord
from app.workers.trial_pool import TrialPool
from graspbench_core import metrics
from graspbench_core.grippers.display import GripperDisplay

__all__ = ["ClientSession", "SessionOptions"]

log = logging.getLogger(__name__)

PANEL_WIDTH_PX = 380
"""The control panel's width: at 1024 px the 3D view keeps 63 % of the window."""
CAMERA_MOVED_M = 1e-3
"""The browser's camera this far (m) from where the page put it: the user moved it."""
CAMERA_ECHO_S = 1.0
"""Camera updates this soon (s) after the page placed the camera are the browser's echo."""


@dataclass(frozen=True)
class SessionOptions:
    """Options every session of a server shares."""

    export_dir: str = ""
    """Folder exports are written to ('': ``<per-user cache>/exports``, never the working
    directory)."""
    charts: bool = True
    """Add the plotly side panel (ships ~3.5 MB of JavaScript to each client)."""
    auto_evaluate: bool = True
    """Compute the outcomes of the selection's candidates in the background when they are not
    known (the transition filters fill without a click)."""
    first_view: bool = True
    """Open on the first view worth looking at (:mod:`app.model.first_view`)."""


def _triple(v: tuple[float, float, float]) -> str:
    return "(" + ", ".join(f"{x:.1f}" for x in v) + ")"


class ClientSession(TrialController):
    """State, scene and panels of one client.

    ``client`` is a viser ``ClientHandle`` (or anything with ``.scene``, ``.gui``, ``.atomic()``
    and ``.camera``); everything here also works on an export server's scene.
    """

    def __init__(
        self,
        client: viser.ClientHandle,
        data: InspectorData,
        pool: TrialPool,
        *,
        options: SessionOptions | None = None,
    ) -> None:
        self.client = client
        self.data = data
        self.pool = pool
        self.options = options or SessionOptions()
        self._lock = threading.RLock()
        self._closed = False
        self.model = SelectionModel(data)
        """What the page knows of its selections (known rows, outcomes, S_est; no GUI)."""
        self.live = LiveRows()
        self.trial: TrialRecord | None = None
        self.trial_history: list[tuple[Resolved, str]] = []
        self.last_sweep: Any = None
        """The last tolerance sweep's :class:`~graspbench_core.tolerance.ToleranceSweep`."""
        self.evaluations = background_evaluations(data, pool)
        self._eval_token = self.evaluations.token()
        self._following: Evaluation | None = None
        """The background evaluation this page follows (its selection's)."""
        self._touched = False
        """The user (or a caller of :meth:`select`) chose something: the page stays there."""
        self.first_view: FirstView | None = None
        self._shown: dict[str, object] = {}
        self._gripper_display: GripperDisplay | None = None
        self.view = SceneView(client.scene)

        gui = client.gui
        try:
            gui.main_panel.dock_right()
            gui.main_panel.set_width(PANEL_WIDTH_PX)
        except Exception:  # placement is cosmetic (and absent on export scenes)
            log.debug("main panel placement failed", exc_info=True)
        estimators = [*data.estimators, WHAT_IF]
        grippers = data.gripper_names()
        # one panel, three tabs: what a person needs first (run the grasp, see its outcome,
        # choose it) on "Grasp"; the charts on "Charts" (not a second panel: the 3D view keeps
        # its width); everything else on "Details"
        self.tabs = gui.add_tab_group()
        self.grasp_tab = self.tabs.add_tab("Grasp")
        self.charts_tab = self.tabs.add_tab("Charts")
        self.details_tab = self.tabs.add_tab("Details")
        with self.grasp_tab:
            self.headline = gui.add_markdown("")
            """What the page opened on and why (the first view), at the top."""
            self.legend = gui.add_html(compact_legend_html())
            self.what_if_banner = gui.add_markdown("")
            self.trial_panel = TrialPanel(
                gui,
                on_run=self.run_trial,
                on_seek=self.seek,
                on_play=self._on_play,
                on_speed=self._on_speed,
                on_phase_step=self.step_phase,
                on_loop=self._on_loop,
                on_pause_on_contact=self._on_pause_on_contact,
                replay=False,
            )
            self.select_panel = SelectionPanel(
                gui,
                images=data.images,
                grippers=grippers,
                estimators=estimators,
                on_change=self._on_select,
            )
            self.trial_panel.build_replay(gui)
        with self.details_tab:
            self.info = InfoPanel(gui, summary=data.summary() + "\n\n" + data.settings_summary())
            self.whatif = WhatIfPanel(
                gui,
                on_change=self._on_what_if,
                on_mode=self.set_what_if,
                on_reset=self.reset_what_if,
                on_sweep=self.tolerance_sweep,
            )
            self.view_panel = ViewPanel(
                gui,
                on_toggle=self.set_visible,
                on_style=self.set_gt_style,
                on_frame=self.frame_grasp,
                on_follow=self._on_follow,
            )
            self.eval_panel = EvaluatePanel(gui, on_evaluate=self.evaluate_all)
            self.overlay = OverlayPanel(
                gui,
                methods=list(data.recon_dirs),
                on_change=self.set_overlay,
                on_range=self.set_overlay_range,
            )
            self.export_panel = ExportPanel(gui, on_export=self.export)
        self._follow = True
        """Re-frame the camera on every selection change; turned off when the user moves the
        camera (and on again with the View folder's checkbox)."""
        self._framed: tuple[np.ndarray, np.ndarray] | None = None
        """``(position, look_at)`` of the camera as this page last placed it."""
        self._framed_key: tuple[object, ...] | None = None
        self._framed_at = 0.0
        cam = getattr(client, "camera", None)
        if cam is not None and hasattr(cam, "on_update"):
            cam.on_update(lambda c: self._on_camera_moved(c.position, c.look_at))
        self.plots: PlotsPanel | None = None
        with self.charts_tab:
            self.charts_panel = (
                ChartsPanel(gui, on_open=self.open_charts) if self.options.charts else None
            )
        self.player = ReplayPlayer(self._show_frame)
        self.player.on_pause = lambda: self.trial_panel.set_playing(False)

        first_estimator = next(iter(data.estimators), WHAT_IF)
        self.selection = Selection(
            image=data.images[0] if data.images else None,
            gripper=grippers[0],
            estimator=first_estimator,
            condition=data.conditions(first_estimator)[0],
        )
        self._scout = first_view_scout(data, pool) if self.options.first_view else None
        if self._scout is not None:
            self.first_view = self._scout.known()
            start = (
                self.first_view.selection
                if self.first_view is not None
                else self._scout.fallback()
                if data.store_path is None
                else None
            )
            if start is not None:
                self.selection = start
        self.resolved: Resolved = Resolved(selection=self.selection)
        self.info.show_data_problems(data.problems)
        data.on_rows_changed(self._on_rows_changed)
        self._show_first_view_note()
        self.refresh(first=True)
        if self._scout is not None and self.first_view is None:
            self._scout.subscribe(self._on_first_view)

    # ---- selection ------------------------------------------------------------------------
    def _on_select(self, name: str, value: object) -> None:
        changes: dict[str, object] = {name: value}
        if name == "image":
            changes["inst"] = 0
        if name == "estimator":
            conds = self.data.conditions(str(value))
            if self.selection.condition not in conds:
                changes["condition"] = conds[0]
        if name in ("image", "inst", "gripper", "condition"):
            changes["grasp"] = 0
        self.select(**changes)

    def _on_what_if(
        self, t_mm: tuple[float, float, float], r_deg: tuple[float, float, float]
    ) -> None:
        # a slider moved: what-if mode (the Estimator dropdown keeps its estimator)
        self.select(what_if=True, what_if_t_mm=t_mm, what_if_r_deg=r_deg)

    def set_what_if(self, on: bool) -> None:
        """Turn what-if mode on (the sliders' error) or off (back to the estimate)."""
        self.select(what_if=bool(on))

    def reset_what_if(self) -> None:
        """Back to the estimate: what-if mode off, the sliders at the estimate's error."""
        r = self.resolved
        t, rot = r.estimate_error or ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self.select(what_if=False, what_if_t_mm=t, what_if_r_deg=rot)

    def _on_pick(self, key: tuple[int, int, int]) -> None:
        """Select ``(scene_id, im_id, inst)`` (from the worst-cases list)."""
        self.select(image=(key[0], key[1]), inst=key[2], grasp=0)

    def select(self, **changes: object) -> Resolved:
        """Apply selection changes and refresh the scene and panels; returns the resolution.
        The page stays on what was chosen (a first view found later does not move it)."""
        self._touched = True
        return self._apply(changes)

    def _apply(self, changes: Mapping[str, object], *, reframe: bool = False) -> Resolved:
        with self._lock:
            self.selection = self.selection.with_(**changes)
            self.refresh(first=reframe)
            return self.resolved

    # ---- first view -----------------------------------------------------------------------
    def _on_first_view(self, found: FirstView | None) -> None:
        """The scout ended: an untouched page moves to what it found."""
        if self._closed:
            return
        self.first_view = found
        if found is not None and not self._touched:
            s = found.selection
            self._apply(
                {
                    "image": s.image,
                    "inst": s.inst,
                    "gripper": s.gripper,
                    "estimator": s.estimator,
                    "condition": s.condition,
                    "grasp_filter": s.grasp_filter,
                    "grasp": 0,
                },
                reframe=True,  # the camera moves with the page (the user has not chosen)
            )
        self._show_first_view_note()

    def _show_first_view_note(self) -> None:
        scout = self._scout
        if scout is None:
            return
        if self.first_view is not None:
            text = f"**First view**: {self.first_view.describe()}."
        elif scout.done.is_set() or self.data.store_path is not None:
            text = (
                "_No known selection shows grasps that hold at the GT pose and fail at the "
                "estimate yet: evaluate more (Evaluate folder) or run `graspbench run`._"
            )
        else:
            text = (
                "_Looking for grasps that hold at the GT pose and fail at the estimate "
                "(evaluating likely selections in the background; the page moves there unless "
                "you choose something first)…_"
            )
        self.info.show_first_view(text)
        self.headline.content = text

    # ---- refresh --------------------------------------------------------------------------
    def refresh(self, *, first: bool = False) -> None:
        with self._lock:
            if self._closed:
                return
            t0 = time.perf_counter()
            self.info.show_status("_loading…_")
            r = resolve(self.data, self.selection)
            self.selection = r.selection
            self.resolved = r
            self._auto_evaluate(r)  # before the panels: their hints say it runs
            problems = list(r.problems)
            display = None
            try:
                display = self._gripper(r.selection.gripper)
                spec = display.spec
                self.info.show_gripper(spec.display_name, spec.model_source, spec.source)
            except (FileNotFoundError, ValueError, RuntimeError) as exc:
                problems.append(f"gripper {r.selection.gripper}: {exc}")
            self._update_panels(r)
            try:
                self._update_scene(r, display, first=first)
                self._update_overlay(self.resolved)
            except (FileNotFoundError, ValueError) as exc:
                problems.append(str(exc))
            self.info.show_selection_problems(problems)
            self._mark_stale_trial()
            self.info.show_status(f"_updated in {1e3 * (time.perf_counter() - t0):.0f} ms_")
            self._update_plots()

    def _gripper(self, name: str) -> GripperDisplay:
        if self._gripper_display is not None and self._gripper_display.spec.name == name:
            return self._gripper_display
        spec = self.data.gripper(name)
        display = self.data.cached(("gripper_display", name), lambda: GripperDisplay(spec))
        self._gripper_display = display
        return display

    def outcomes_for(self, r: Resolved) -> GraspOutcomes:
        """Known outcomes of ``r``'s candidate set (:meth:`SelectionModel.outcomes_for`)."""
        return self.model.outcomes_for(r)

    def _update_panels(self, r: Resolved) -> None:
        s = r.selection
        sp = self.select_panel
        sp.show_image(s.image)
        sp.show_instances([i.obj_id for i in r.instances], s.inst)
        sp.show_gripper(s.gripper)
        sp.show_estimator(s.estimator, self.data.conditions(s.estimator), s.condition)
        sp.execute_at.value = "GT pose" if s.execute_at == "gt" else "estimated pose"
        sp.grasp_filter.value = s.grasp_filter
        n = 0 if r.grasps is None else len(r.grasps)
        outcomes = self.outcomes_for(r)
        ids = filter_grasps(n, outcomes, s.grasp_filter)
        if len(ids) and s.grasp not in ids:
            # keep the selection inside the filter
            s = s.with_(grasp=int(ids[0]))
            self.selection = s
            r = resolve(self.data, s)
            self.resolved = r
        text = "no candidates"
        if n and not len(ids):
            ev = self._following
            computing = None
            if ev is not None and ev.running and ev.key == evaluation_key(r):
                computing = "" if ev.progress is None else ev.progress.text()
            hint = self.model.empty_filter_hint(r, outcomes, computing=computing)
            text = f"**no grasp passes the filter**: {hint}"
        elif n:
            w = r.width_m or 0.0
            gt_o = outcomes.gt.get(s.grasp, "–")
            est_o = outcomes.est.get(s.grasp, "–")
            text = (
                f"grasp **{s.grasp}** of {n} ({len(ids)} pass the filter) · width "
                f"{w * 1e3:.1f} mm · gt: {gt_o} · est: {est_o}"
            )
        sp.show_grasps(ids, s.grasp, n, text)
        self.trial_panel.show_known(outcomes.gt.get(s.grasp), outcomes.est.get(s.grasp))
        if s.is_what_if:
            self.whatif.set(s.what_if_t_mm, s.what_if_r_deg)
        elif r.estimate_error is not None:  # the sliders start at the estimate's own error
            self.whatif.set(*r.estimate_error)
        self.whatif.show_mode(s.what_if, has_estimate=r.estimate_error is not None)
        self.what_if_banner.content = (
            f"**What-if mode**: the red estimate is the GT pose plus the sliders' error "
            f"(t = {_triple(s.what_if_t_mm)} mm, r = {_triple(s.what_if_r_deg)} deg), not "
            f"{s.estimator}'s estimate · Details → What-if → *Reset to the estimate*"
            if s.what_if
            else ""
        )
        note = ""
        if s.what_if:
            note = f"what-if: GT pose plus the sliders' error (started at {s.estimator}'s)"
        elif r.score is not None:
            note = f"estimator **{s.estimator}** (score {r.score:.3f}, mesh {r.est_mesh})"
        elif s.estimator == WHAT_IF:
            note = "what-if: GT pose plus the sliders' error"
        self.info.show_errors(
            r.errors,
            s_est=self.model.s_est(r),
            s_est_robust=self.model.s_est(r, robust=True),
            note=note,
        )

    def _update_scene(self, r: Resolved, display: GripperDisplay | None, *, first: bool) -> None:
        inst = r.instance
        if inst is None:
            return
        view = self.view
        s = r.selection
        with self.client.atomic():
            image_key = (s.image,)
            if self._shown.get("image") != image_key:
                view.set_camera(inst.T_w2c, inst.K)
                self._shown["image"] = image_key
                self._shown.pop("object", None)
            # the context is every other instance of the image: rebuilt when the selected
            # instance changes too, so the selection is never drawn twice and none is missing
            context_key = (s.image, inst.inst)
            if self._shown.get("context") != context_key:
                ctx = []
                for other in r.instances:
                    if other.inst == inst.inst:
                        continue
                    try:
                        mesh = self.data.display_mesh("gt", other.obj_id)
                    except (FileNotFoundError, ValueError) as exc:
                        self.data.add_problem(f"object {other.obj_id}: {exc}")
                        continue
                    label = f"inst{other.inst}_obj{other.obj_id}"
                    ctx.append((label, mesh, other.T_w2c @ other.T_c2o_gt))
                view.set_context(ctx)
                self._shown["context"] = context_key
            if r.poses is None:
                # no estimate: show the GT object only
                gt = self.data.display_mesh("gt", inst.obj_id)
                T = inst.T_w2c @ inst.T_c2o_gt
                obj_key = ("gt-only", s.image, inst.inst)
                if self._shown.get("object") != obj_key:
                    view.set_objects(gt, gt, T, T)
                    self._shown["object"] = obj_key
                view.move_est(np.diag([1e-6, 1e-6, 1e-6, 1.0]) @ T)  # hide
                view.clear_error_marker()
                view.set_gripper(None, None, None, None)
                view.clear_candidates()
                self._frame_selection(r, force=first)
                return
            obj_key = (s.image, inst.inst, r.est_mesh)
            if self._shown.get("object") != obj_key:
                gt = self.data.display_mesh("gt", inst.obj_id)
                try:
                    est = self.data.display_mesh(r.est_mesh, inst.obj_id)
                except (FileNotFoundError, ValueError) as exc:
                    self.data.add_problem(f"est mesh {r.est_mesh} obj {inst.obj_id}: {exc}")
                    est = gt
                view.set_objects(gt, est, r.poses.T_w2o_gt, r.poses.T_w2o_est)
                self._shown["object"] = obj_key
            else:
                view.move_gt(r.poses.T_w2o_gt)
                view.move_est(r.poses.T_w2o_est)
            view.set_error_marker(r.poses.T_w2o_gt, r.poses.T_w2o_est, self._error_text(r))
            if r.width_m is not None and display is not None:
                links = display.link_poses_for_width(
                    min(display.spec.max_width_m, r.width_m + 0.01)
                )
                view.set_gripper(display, r.poses.T_w2g_est, r.poses.T_w2g_gt, links)
            else:
                view.set_gripper(None, None, None, None)
            self._update_candidates(r)
            self._frame_selection(r, force=first)

    @staticmethod
    def _error_text(r: Resolved) -> str:
        e = r.errors
        if e is None:
            return "estimate"
        return f"error: {e.te_mm:.1f} mm, {e.re_deg:.1f} deg"

    def _update_candidates(self, r: Resolved) -> None:
        if r.grasps is None or r.poses is None or not len(r.grasps):
            self.view.clear_candidates()
            return
        o = self.outcomes_for(r)
        where = r.selection.execute_at
        colors = np.array(
            [outcome_rgb(o.at(i, where)) for i in range(len(r.grasps))], dtype=np.uint8
        )
        shown = np.zeros(len(r.grasps), bool)
        shown[filter_grasps(len(r.grasps), o, r.selection.grasp_filter)] = True
        T_w2o = r.poses.T_w2o_est if where == "est" else r.poses.T_w2o_gt
        self.view.set_candidates(
            T_w2o,
            r.grasps.T_o2g,
            r.grasps.width_m,
            colors,
            selected=r.selection.grasp,
            shown=shown,
        )

    def _diameter(self, obj_id: int) -> float:
        try:
            return float(self.data.dataset.info(obj_id).diameter_m)  # type: ignore[union-attr]
        except (AttributeError, ValueError):
            return 0.15

    def _frame_selection(self, r: Resolved, *, force: bool = False) -> None:
        """Frame the selected object and the gripper executing the grasp, from the image
        camera's side, when the selection changed (or ``force``) and the page follows it."""
        inst = r.instance
        if inst is None or not (force or self._follow):
            return
        s = r.selection
        key = (s.image, s.inst, s.gripper, s.estimator, s.condition, s.grasp, s.execute_at)
        if key == self._framed_key and not force:
            return
        self._framed_key = key
        T_w2o = r.poses.T_w2o_gt if r.poses is not None else inst.T_w2c @ inst.T_c2o_gt
        points = [np.asarray(T_w2o)[:3, 3]]
        if r.T_w2g_exec is not None:
            points.append(np.asarray(r.T_w2g_exec)[:3, 3])
        if r.poses is not None:
            points.append(np.asarray(r.poses.T_w2o_est)[:3, 3])
        self._place_camera(np.mean(points, axis=0), self._diameter(inst.obj_id), points)

    def _place_camera(
        self, target: np.ndarray, diameter_m: float, points: Sequence[np.ndarray] = ()
    ) -> None:
        cam = getattr(self.client, "camera", None)
        if cam is None:
            return
        inst = self.resolved.instance
        spread = max((float(np.linalg.norm(p - target)) for p in points), default=0.0)
        T = np.eye(4)
        T[:3, 3] = target
        pos, look = look_from(
            T,
            # the object, the gripper around it (about 0.12 m) and the estimate
            max(0.3, 2.6 * max(diameter_m, 0.12) + 2.0 * spread),
            None if inst is None else np.asarray(inst.T_w2c)[:3, 3],
        )
        try:
            cam.position = pos
            cam.look_at = look
            cam.up_direction = (0.0, 0.0, 1.0)
            self._framed = (np.asarray(pos, float), np.asarray(look, float))
            self._framed_at = time.monotonic()
        except Exception:  # a client without a camera yet (export server)
            log.debug("camera placement failed", exc_info=True)

    # ---- trials ---------------------------------------------------------------------------
    # ---- view -----------------------------------------------------------------------------
    def set_visible(self, part: str, visible: bool) -> None:
        """Show or hide a part of the view (:data:`app.view.scene.PARTS`)."""
        with self._lock, self.client.atomic():
            self.view.set_visible(part, visible)

    def set_gt_style(self, style: str) -> None:
        """Draw the GT object solid, translucent or as wireframe."""
        with self._lock, self.client.atomic():
            self.view.set_gt_style(style)

    def _on_follow(self, on: bool) -> None:
        self._follow = on
        if on:
            self._framed_key = None
            with self._lock:
                self._frame_selection(self.resolved, force=True)

    def _on_camera_moved(self, position: Any, look_at: Any) -> None:
        """The browser's camera changed: when it is not where this page put it, the user moved
        it, and selection changes stop re-framing (until *Re-frame on selection change*)."""
        framed = self._framed
        if framed is None or not self._follow:
            return
        if time.monotonic() - self._framed_at < CAMERA_ECHO_S:
            return  # the browser reporting the placement itself, one message at a time
        moved = np.linalg.norm(np.asarray(position, float) - framed[0]) > CAMERA_MOVED_M
        turned = np.linalg.norm(np.asarray(look_at, float) - framed[1]) > CAMERA_MOVED_M
        if moved or turned:
            log.info(
                "camera moved by the user (%.1f mm, look-at %.1f mm from the framing): "
                "selection changes keep it",
                1e3 * float(np.linalg.norm(np.asarray(position, float) - framed[0])),
                1e3 * float(np.linalg.norm(np.asarray(look_at, float) - framed[1])),
            )
            self._follow = False
            self.view_panel.follow.value = False

    def frame_grasp(self) -> bool:
        """Point the camera at the selected grasp (False when there is none)."""
        r = self.resolved
        if r.T_w2g_exec is None or r.instance is None:
            return False
        cam = getattr(self.client, "camera", None)
        if cam is None:
            return False
        pos, target, up = frame_grasp(
            r.T_w2g_exec, max(0.22, 2.2 * self._diameter(r.instance.obj_id))
        )
        try:
            cam.position = pos
            cam.look_at = target
            cam.up_direction = tuple(up)
        except Exception:  # a client without a camera yet
            log.debug("camera placement failed", exc_info=True)
            return False
        return True

    # ---- evaluation of all candidates -----------------------------------------------------
    def _auto_evaluate(self, r: Resolved) -> None:
        """Follow (or start) the background evaluation of ``r`` when its outcomes are unknown;
        stop following one of an earlier selection."""
        if not self.options.auto_evaluate:
            return
        evaluable = (
            not r.selection.is_what_if
            and r.instance is not None
            and r.poses is not None
            and r.grasps is not None
            and len(r.grasps) > 0
        )
        ev = self._following
        if ev is not None and ev.running and evaluable and ev.key == evaluation_key(r):
            return
        if ev is not None:
            ev.unfollow(self._eval_token)
            self._following = None
            self.eval_panel.set_running(False)
            self.eval_panel.clear()  # the old selection's progress is not this one's
        if evaluable and self.model.instance_rows(r) is None:
            self._follow_evaluation(r)

    def _follow_evaluation(self, r: Resolved) -> Evaluation:
        prev = self._following
        if prev is not None and prev.key != evaluation_key(r):
            prev.unfollow(self._eval_token)
        self.eval_panel.set_running(True)
        self.eval_panel.set_status("_starting…_")
        ev = self.evaluations.start(
            r, self._eval_token, on_progress=self._eval_progress, on_done=self._eval_done
        )
        self._following = ev
        return ev

    def _eval_progress(self, ev: Evaluation) -> None:
        if ev is self._following and not self._closed:
            p = ev.progress
            if p is not None:
                self.eval_panel.set_progress(p.done / max(p.total, 1), p.text())

    def _eval_done(self, ev: Evaluation) -> None:
        if self._closed:
            return
        with self._lock:
            if ev is self._following:
                self._following = None
                self.eval_panel.set_running(False)
            if ev.error:
                if ev.error != "cancelled":
                    self.eval_panel.set_status(f"error: {ev.error}")
                return
            if self.data.store_path is None:
                self.model.forget(ev.resolved)  # rebuilt from the shared cache (+ clicks)
            elif ev.outcomes is not None:  # a store is never written: keep them in the page
                self.model.keep(ev.resolved, ev.outcomes)
            self.live.extend(ev.rows)
            current = evaluation_key(self.resolved) == ev.key
            if current:
                self._update_panels(self.resolved)
                self._update_candidates(self.resolved)
            self._update_plots()
        s_gen = metrics.s_gen_table(ev.rows)["s_gen"]  # the store's definitions
        s_est = self.model.s_est(ev.resolved)
        s_rob = self.model.s_est(ev.resolved, robust=True)
        if current:
            self.eval_panel.set_status(
                f"done: {ev.trials} trials simulated, {len(ev.rows)} rows · S_gen "
                f"{float(s_gen.iloc[0]) if len(s_gen) else float('nan'):.2f} · S_est "
                f"{'n/a' if s_est is None else f'{s_est:.2f}'} (robust grasps: "
                f"{'n/a' if s_rob is None else f'{s_rob:.2f}'})"
            )

    def evaluate_all(self, *, wait: bool = False) -> Evaluation | None:
        """Run every candidate of the selection (library, gt, est stages) in the background,
        even when its outcomes are known (a rerun replaces them in the shared cache)."""
        with self._lock:
            r = self.resolved
            if r.instance is None or r.grasps is None or r.poses is None:
                self.eval_panel.set_status("nothing to evaluate: " + "; ".join(r.problems))
                return None
            if r.selection.is_what_if:
                self.eval_panel.set_status(
                    "nothing to evaluate: a what-if pose is not an estimator's result"
                )
                return None
            ev = self._following
            if ev is None or not ev.running or ev.key != evaluation_key(r):
                ev = self._follow_evaluation(r)
        if wait:
            ev.finished.wait()
            # the page's own callback ran in the evaluation thread before ``finished``
        return ev

    # ---- plots and export -----------------------------------------------------------------
    def _rows_for_plots(self) -> pd.DataFrame | None:
        known = self.data.known_rows()  # the store's, or every tab's evaluations
        return known if known is not None else self.live.frame()

    def _on_rows_changed(self) -> None:
        """A background run stored rows: the selection's outcomes, panels and charts follow
        (an evaluation of this selection that is no longer needed stops)."""
        if self._closed:
            return
        with self._lock:
            r = self.resolved
            self.model.forget(r)  # rebuilt from the known rows
            self._update_panels(r)
            self._update_candidates(r)
            self._update_plots()
            self._auto_evaluate(r)

    def _update_plots(self) -> None:
        if self.plots is None:
            return
        try:
            self.plots.update(
                self._rows_for_plots(),
                self.resolved,
                from_store=self.data.store_path is not None,
                worst=self._worst(),
                note=self.data.rows_note(),
            )
        except Exception:
            log.exception("side panel update failed")

    def open_charts(self) -> PlotsPanel:
        """Create the plotly side panel (once)."""
        with self._lock:
            if self.plots is None:
                self.plots = PlotsPanel(
                    self.client.gui,
                    on_pick=self._on_pick,
                    df=self._rows_for_plots(),
                    resolved=self.resolved,
                    container=self.charts_tab,
                )
                if self.charts_panel is not None:
                    self.charts_panel.opened()
                self._update_plots()
            return self.plots

    def set_overlay(self, choice: str | None) -> None:
        """Overlay a reconstruction on the GT mesh, coloured by distance: ``choice`` a method,
        :data:`~app.view.panels.overlay.CONDITION` (the selected condition's reconstruction) or
        None / :data:`~app.view.panels.overlay.OFF`."""
        from app.view.panels.overlay import OFF

        with self._lock:
            self._overlay = None if choice in (None, OFF) else choice
            self._update_overlay(self.resolved)

    def set_overlay_range(self, label: str) -> None:
        """The overlay's colour range: a key of :data:`app.view.overlay.RANGES`."""
        with self._lock:
            self._overlay_range = label
            self._update_overlay(self.resolved)

    def _update_overlay(self, r: Resolved) -> None:
        from app.view.overlay import (
            RANGES,
            colour_scale_mm,
            distance_coloured,
            distance_histogram,
            overlay_summary,
        )
        from app.view.panels.overlay import CONDITION
        from graspbench_core.surface_distance import (
            nearest_sample_distance_m,
            surface_to_surface_mm,
        )

        choice = getattr(self, "_overlay", None)
        if choice is None or r.instance is None:
            self.view.set_overlay(None, np.eye(4))
            self.overlay.show_stats("")
            return
        # the condition's reconstruction: planned on (recon->recon) or estimated against it
        mine = r.plan_mesh if r.plan_mesh != "gt" else r.est_mesh
        method = mine if choice == CONDITION else choice
        if method == "gt":
            self.view.set_overlay(None, np.eye(4))
            self.overlay.show_stats(
                f"the selected condition ({r.selection.condition}) uses no reconstruction: "
                "choose one by name to see it"
            )
            return
        obj = r.instance.obj_id
        try:
            recon = self.data.display_mesh(method, obj)
            gt = self.data.gt_mesh(obj)
            d_mm = self.data.cached(  # per display vertex: the colours
                ("overlay-distances", method, obj),
                lambda: nearest_sample_distance_m(recon.vertices, gt) * 1e3,
            )
            d_area = self.data.cached(  # over the full mesh's surface: the numbers
                ("overlay-surface-distances", method, obj),
                lambda: surface_to_surface_mm(self.data.mesh(method, obj), gt),
            )
        except (FileNotFoundError, ValueError) as exc:
            self.overlay.show_stats(f"overlay unavailable: {exc}")
            self.view.set_overlay(None, np.eye(4))
            return
        label = getattr(self, "_overlay_range", next(iter(RANGES)))
        fixed = RANGES.get(label)
        scale = colour_scale_mm(d_area, fixed)
        mesh = distance_coloured(recon, d_mm, scale)
        size = float(np.linalg.norm(self.data.gt_mesh(obj).extents))
        self.view.set_overlay(
            mesh, r.instance.T_w2c @ r.instance.T_c2o_gt, scale_mm=scale, size_m=size,
            auto=fixed is None,
        )  # fmt: skip
        tie = (
            f"**{method}**: the selected condition's reconstruction"
            if method == mine
            else f"**{method}**: not the selected condition's ({r.selection.condition})"
        )
        self.overlay.show_stats(
            f"{tie}  \n{overlay_summary(d_area, scale, auto=fixed is None)}",
            distance_histogram(d_area, scale, title=f"{method}, object {obj}"),
        )

    def _worst(self) -> list[tuple[str, tuple[int, int, int]]] | None:
        src = self.data.source(self.selection.estimator, self.selection.condition)
        if src is None:
            return []
        return self.data.worst.get(src.name, on_ready=self._update_plots)

    # ---- lifetime -------------------------------------------------------------------------
    def close(self) -> None:
        """The client left: stop its replay, cancel its trial, stop following evaluations (one
        nobody else follows stops between trials)."""
        self._closed = True
        self.data.on_rows_changed(self._on_rows_changed, remove=True)
        if self._following is not None:
            self._following.unfollow(self._eval_token)
        if self._scout is not None:
            self._scout.unsubscribe(self._on_first_view)
        self.player.stop()
        if self.trial is not None:
            self.trial.job.cancel()
