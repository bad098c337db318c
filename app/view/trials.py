"""Trials of one page: a Run trial click, its replay, its tolerance sweeps and its export.

:class:`TrialController` is the part of :class:`app.view.session.ClientSession` that runs the
selected grasp on the worker pool (``queued (n ahead)`` while every worker is busy), streams and
plays its frames (speed, loop, phases, pause on contact), states what happened (the core's
:mod:`graspbench_core.trial_story`), marks a shown trial stale when the selection moves, sweeps
the grasp along its error (:mod:`app.model.sweeps`) and exports the replay
(:mod:`app.view.export`). The session mixes it in: it provides the page's panels, player, scene
view, pool, model and lock.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from app.model.selection_model import outcome_key
from app.model.state import Resolved
from app.view.replay import phase_starts
from app.workers.jobs import TrialJob, TrialRequest
from graspbench_core.trial_recording import TrialFrame
from graspbench_core.trial_story import story_markdown, story_reason, trial_story

if TYPE_CHECKING:
    from graspbench_core.grippers.display import GripperDisplay

__all__ = ["QUEUED_AFTER_S", "TrialController", "TrialRecord"]

log = logging.getLogger(__name__)

QUEUED_AFTER_S = 0.3
"""A click still waiting for a worker after this long (s) says "queued (n ahead)"."""


@dataclass
class TrialRecord:
    job: TrialJob
    resolved: Resolved
    frames: list[TrialFrame] = field(default_factory=list)


class TrialController:
    """Runs, replays, sweeps and exports the page's trials (mixed into the session)."""

    # provided by the session
    data: Any
    pool: Any
    model: Any
    view: Any
    client: Any
    options: Any
    player: Any
    trial_panel: Any
    whatif: Any
    resolved: Resolved
    trial_history: list[tuple[Resolved, str]]
    last_sweep: Any
    _lock: Any
    _closed: bool
    _touched: bool
    _gripper_display: GripperDisplay | None
    _gripper: Callable[[str], GripperDisplay]
    _update_candidates: Callable[[Resolved], None]
    _update_panels: Callable[[Resolved], None]
    _update_plots: Callable[[], None]

    def tolerance_sweep(self, along: str, *, wait: bool = False) -> threading.Thread | None:
        """Run the selected grasp along ``along`` (the estimate's error scaled 0-2x, or an axis)
        on the pool in the background and plot outcome against error (the What-if folder);
        says why when the selection cannot be swept."""
        from app.model.sweeps import SWEEP_STEPS, SweepRefusedError, run_sweep
        from app.view.panels.whatif import sweep_figure

        r = self.resolved
        panel = self.whatif

        def body() -> None:
            try:
                sweep = run_sweep(
                    self.data,
                    self.pool,
                    r,
                    along,
                    progress=lambda k, n: panel.show_sweep(f"_sweep: {k}/{n} trials…_"),
                )
            except SweepRefusedError as exc:
                panel.show_sweep(f"cannot sweep: {exc}")
                return
            except Exception as exc:  # shown, never raised into the GUI thread
                log.exception("tolerance sweep failed")
                panel.show_sweep(f"sweep failed: {exc}")
                return
            if self._closed:
                return
            self.last_sweep = sweep
            panel.show_sweep(
                f"grasp **{r.selection.grasp}** ({r.selection.gripper}): {sweep.summary()}",
                sweep_figure(sweep),
            )

        panel.show_sweep(f"_sweep: 0/{SWEEP_STEPS} trials…_")
        thread = threading.Thread(target=body, name="tolerance-sweep", daemon=True)
        thread.start()
        if wait:
            thread.join()
        return thread

    @staticmethod
    def _trial_key(r: Resolved) -> tuple[object, ...]:
        """What a trial's outcome depends on: the selection without its filter."""
        return (*outcome_key(r), r.selection.grasp, r.selection.execute_at)

    def _mark_stale_trial(self) -> None:
        """A shown trial of another grasp or pose is marked as the previous one's (its replay
        pauses and its 3D marks go), so no outcome is read as the current selection's."""
        rec = self.trial
        if rec is None or self._trial_key(rec.resolved) == self._trial_key(self.resolved):
            return
        s = rec.resolved.selection
        where = "the estimate" if s.execute_at == "est" else "the GT pose"
        what = f"grasp {s.grasp} at {where}, {s.gripper}, {s.estimator}"
        if s.is_what_if:
            what += f" what-if {s.what_if_t_mm} mm / {s.what_if_r_deg} deg"
        outcome = rec.job.outcome.outcome if rec.job.outcome is not None else None
        self.player.pause()
        self.trial_panel.set_playing(False)
        self.trial_panel.stale(what, outcome)
        self.view.set_contacts(None)
        self.view.set_penetration(None)

    def trial_request(self, r: Resolved | None = None) -> TrialRequest | None:
        """The request :meth:`run_trial` would submit for ``r`` (default: the current one)."""
        r = r or self.resolved
        if r.instance is None or r.poses is None or r.T_w2g_exec is None or r.width_m is None:
            return None
        spec = self.data.gripper(r.selection.gripper)
        return TrialRequest(
            spec=spec,
            mesh=self.data.gt_mesh(r.instance.obj_id),
            T_w2o=r.poses.T_w2o_gt,
            T_w2g=r.T_w2g_exec,
            width_m=r.width_m,
            mesh_key=f"gt:{r.instance.obj_id}",
            settings=self.data.trial_settings(
                r.instance.obj_id, full_lift=bool(self.trial_panel.full_lift.value)
            ),
        )

    def run_trial(self) -> TrialJob | None:
        """Start the selected grasp's trial on the pool; the replay follows it."""
        with self._lock:
            if self._closed:
                return None
            self.view.set_penetration(None)
            self.view.set_contacts(None)
            r = self.resolved
            try:
                req = self.trial_request(r)
            except (FileNotFoundError, ValueError) as exc:
                self.trial_panel.finished("error", str(exc), stored=None, timing="")
                return None
            if req is None:
                self.trial_panel.finished(
                    "error", "nothing to run: " + "; ".join(r.problems), stored=None, timing=""
                )
                return None
            if self.trial is not None and not self.trial.job.done.is_set():
                self.trial.job.cancel()
            self._touched = True  # the user is working here: a first view found later waits
            self.trial_panel.running()
            job = self.pool.submit(req)
            self.trial = TrialRecord(job=job, resolved=r)
            job.add_done_callback(lambda j, r=r: self._trial_done(j, r))
            self.player.load(job)
            self.trial_panel.set_playing(True)
            threading.Thread(
                target=self._watch_queue, args=(job,), name="queue-watch", daemon=True
            ).start()
            return job

    def _watch_queue(self, job: TrialJob) -> None:
        """While every worker is busy, say so: ``queued (n ahead)`` until one takes the job."""
        shown = None
        while not self._closed and not job.done.is_set() and job.picked_s is None:
            n = self.pool.ahead(job)
            if n is None:
                break
            if n != shown and time.perf_counter() - job.started_s > QUEUED_AFTER_S:
                self.trial_panel.show_queued(n)
                shown = n
            job.done.wait(0.1)

    def _trial_done(self, job: TrialJob, r: Resolved) -> None:
        if self._closed or job.error == "cancelled" or job.cancelled.is_set():
            return  # a superseded trial that ended before it saw its cancel shows nothing
        out = job.outcome
        assert out is not None
        stored = self.model.stored_outcome(r)
        picked = job.picked_s or job.started_s
        first = (job.first_frame_s - picked) * 1e3 if job.first_frame_s else float("nan")
        waited = picked - job.started_s
        timing = (
            (f"waited {waited:.1f} s for a free worker · " if waited >= QUEUED_AFTER_S else "")
            + f"sim {out.sim_time_s:.2f} s in {out.wall_time_s * 1e3:.0f} ms wall · first "
            f"frame {first:.0f} ms after a worker took it · {len(job.frames)} frames"
        )
        whole_lift = job.request.settings is not None and not job.request.settings.early_lift_end
        frames = job.snapshot()
        story = trial_story(frames, out.result)
        # every phase on the timeline, even when the replay paused (first contact) before the
        # trial had simulated them
        self.trial_panel.show_phases(phase_starts(frames), len(frames), max(self.player.index, 0))
        # the 3D mark before the label: a finished label means the whole outcome is shown
        if story.penetration is not None:
            part, point_w, depth_m = story.penetration
            self.view.set_penetration(point_w, f"{part}: {depth_m * 1e3:.1f} mm deep")
        reason = story_reason(story, out.outcome)
        self.trial_panel.finished(
            out.outcome,
            f"{reason} (trial: {out.reason})" if reason and out.reason else reason or out.reason,
            stored=stored,
            timing=timing,
            whole_lift=whole_lift,
            story=story_markdown(story),
        )
        with self._lock:
            self.model.record_click(r, out.outcome)
            self.trial_history.append((r, out.outcome))
            if r is self.resolved:
                self._update_candidates(r)
                self._update_panels(r)
            self._update_plots()

    def _show_frame(self, frame: TrialFrame, index: int, n: int) -> None:
        if self._closed:
            return
        display = self._gripper_display
        links = display.link_poses(frame.joint_q) if display is not None else None
        contacts = np.array([xyz for _, xyz in frame.contacts], dtype=np.float64).reshape(-1, 3)
        with self.client.atomic():
            self.view.apply_frame(
                frame.T_w2g, links, frame.T_w2o, contacts, [part for part, _ in frame.contacts]
            )
        total = 0.0  # progress bar: only while the trial still runs (frames being streamed)
        job = self.trial.job if self.trial is not None else None
        if job is not None and not job.done.is_set():
            # the longest this trial can simulate (a fast one ends sooner and fills the bar then)
            from graspbench_core.trial_settings import TrialSettings  # physics: imported late

            total = (job.request.settings or TrialSettings()).max_sim_time_s
        starts = phase_starts(job.snapshot()) if job is not None else None
        self.trial_panel.show_frame(frame.phase, frame.t_s, index, n, total, starts)

    def seek(self, index: int) -> None:
        self.player.seek(index)
        self.trial_panel.set_playing(False)

    def _on_play(self, playing: bool) -> None:
        if playing:
            self.player.play()
        else:
            self.player.pause()

    def _on_speed(self, factor: float) -> None:
        self.player.speed = factor

    def _on_loop(self, on: bool) -> None:
        self.player.loop = on

    def _on_pause_on_contact(self, on: bool) -> None:
        self.player.pause_on_contact = on

    def step_phase(self, direction: int) -> int | None:
        """Show the first frame of the previous (-1) or next (+1) phase; returns its index."""
        frames = self.player.frames()
        if not frames:
            return None
        starts = [i for i, _ in phase_starts(frames)]
        here = max(self.player.index, 0)
        if direction > 0:
            target = next((i for i in starts if i > here), len(frames) - 1)
        else:
            target = next((i for i in reversed(starts) if i < here), 0)
        self.seek(target)
        return target

    @staticmethod
    def _shown_reason(rec: TrialRecord) -> str:
        """The outcome label's reason of a finished trial (as the page shows it)."""
        out = rec.job.outcome
        if out is None:
            return ""
        return story_reason(trial_story(rec.job.snapshot(), out.result), out.outcome) or str(
            out.reason
        )

    def export(self) -> str:
        """Write the current replay (self-contained ``replay.html``, recording, player) under
        the export folder and send its zip to the browser as a download; returns the folder."""
        from app.view.export import default_export_root, export_replay

        rec = self.trial
        if rec is None or not rec.job.done.is_set() or not rec.job.frames:
            raise ValueError("run a trial first: there is no replay to export")
        display = self._gripper(rec.resolved.selection.gripper)
        out = export_replay(
            self.options.export_dir or default_export_root(),
            data=self.data,
            resolved=rec.resolved,
            frames=rec.job.snapshot(),
            display=display,
            outcome=rec.job.outcome.outcome if rec.job.outcome else "",
            reason=self._shown_reason(rec),
        )
        archive = out.with_suffix(".zip")
        try:
            self.client.send_file_download(
                archive.name, archive.read_bytes(), save_immediately=True
            )
        except Exception:
            log.debug("file download failed", exc_info=True)
        return str(out)
