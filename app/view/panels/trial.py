"""Run trial: the button, phase, progress, outcome label, what happened, and the replay
timeline with its phase marks and controls."""

from __future__ import annotations

import contextlib
import html
from collections.abc import Callable

import viser
from viser._messages import GuiSliderMark  # viser 1.1 sets slider marks only at creation

from graspbench_core.vocabulary import OUTCOME_COLORS

__all__ = ["SPEEDS", "TrialPanel", "outcome_html", "phase_html", "phase_marks_html"]

SPEEDS: dict[str, float] = {"0.1x": 0.1, "0.25x": 0.25, "0.5x": 0.5, "1x": 1.0, "2x": 2.0}


def outcome_html(
    outcome: str | None, *, reason: str = "", stored: str | None = None, protocol_note: str = ""
) -> str:
    """The outcome label in its colour (``data-outcome`` attribute for tests and scripts)."""
    if outcome is None:
        return '<div data-outcome="">Outcome: –</div>'
    color = OUTCOME_COLORS.get(outcome, "#000000")
    text = (
        f'<div data-outcome="{html.escape(outcome)}">Outcome: '
        f'<b style="color:{color}">{html.escape(outcome)}</b>'
    )
    if reason:
        text += f'<br><span style="font-size:0.85em">{html.escape(reason)}</span>'
    if stored is not None:
        flag = "" if stored == outcome else ' <b style="color:#d62728">(mismatch!)</b>'
        text += f"<br>stored: <b>{html.escape(stored)}</b>{flag}"
        if protocol_note:
            text += f'<br><span style="font-size:0.85em">{html.escape(protocol_note)}</span>'
    return text + "</div>"


def phase_marks_html(starts: list[tuple[int, str]], n: int, current: int) -> str:
    """The timeline's phases as a strip: each phase's first frame (``data-phase-marks``)."""
    if not starts:
        return '<div data-phase-marks=""></div>'
    cells = []
    for k, (i, phase) in enumerate(starts):
        end = starts[k + 1][0] - 1 if k + 1 < len(starts) else n - 1
        here = i <= current <= end
        style = "font-weight:bold;text-decoration:underline" if here else ""
        cells.append(f'<span style="{style}">{html.escape(phase)} {i + 1}&ndash;{end + 1}</span>')
    names = ",".join(p for _, p in starts)
    return (
        f'<div data-phase-marks="{html.escape(names)}" style="font-size:0.85em">'
        + " · ".join(cells)
        + "</div>"
    )


def phase_html(phase: str, t_s: float, index: int, n: int) -> str:
    return (
        f'<div data-phase="{html.escape(phase)}">Phase: <b>{html.escape(phase)}</b> '
        f"· t = {t_s:.2f} s · frame {index + 1}/{n}</div>"
    )


class TrialPanel:
    """Folder "Trial". Callbacks: ``on_run()``, ``on_seek(index)``, ``on_play(bool)``,
    ``on_speed(factor)`` (what ``on_run`` and ``on_phase_step`` return is ignored)."""

    def __init__(
        self,
        gui: viser.GuiApi,
        *,
        on_run: Callable[[], object],
        on_seek: Callable[[int], None],
        on_play: Callable[[bool], None],
        on_speed: Callable[[float], None],
        on_phase_step: Callable[[int], object] = lambda d: None,
        on_loop: Callable[[bool], None] = lambda on: None,
        on_pause_on_contact: Callable[[bool], None] = lambda on: None,
        replay: bool = True,
    ) -> None:
        """``replay=False``: the replay controls are added later, where :meth:`build_replay`
        is called (the Run trial button and the outcome first, the selection between)."""
        self._on_seek, self._on_play, self._on_speed = on_seek, on_play, on_speed
        self._on_phase_step, self._on_loop = on_phase_step, on_loop
        self._on_pause_on_contact = on_pause_on_contact
        with gui.add_folder("Trial"):
            self.run_button = gui.add_button("Run trial", hint="simulate the selected grasp")
            self.outcome = gui.add_html(outcome_html(None))
            self.known = gui.add_html("")
            """What the experiment's rows say of the selected grasp (before any click)."""
            self.phase = gui.add_html('<div data-phase="">Phase: –</div>')
            self.progress = gui.add_progress_bar(0.0, animated=False)
            self.story = gui.add_markdown("")
            self.full_lift = gui.add_checkbox(
                "Whole lift",
                initial_value=True,
                hint="run the whole lift and hold; off: end at rest a millimetre or two into the "
                "lift, as the batch runner's fast protocol does (same outcome as the store)",
            )
            self.timing = gui.add_markdown("")
        self._marks_key: tuple[tuple[int, str], ...] = ()
        self._playing = False

        def run(e: viser.GuiEvent) -> None:
            if e.client is not None:
                on_run()

        self.run_button.on_click(run)
        if replay:
            self.build_replay(gui)

    def build_replay(self, gui: viser.GuiApi) -> None:
        """Folder "Replay": the timeline, its phase marks, play / pause, phase steps, speed,
        loop and pause-on-contact."""
        with gui.add_folder("Replay"):
            self.timeline = gui.add_slider(
                "Timeline", min=0, max=1, step=1, initial_value=0, disabled=True
            )
            self.phase_marks = gui.add_html(phase_marks_html([], 0, 0))
            self.play_button = gui.add_button("Play / pause", disabled=True)
            self.phase_step = gui.add_button_group("Phase", ("◀ previous phase", "next phase ▶"))
            self.speed = gui.add_dropdown("Speed", tuple(SPEEDS), initial_value="0.25x")
            self.loop = gui.add_checkbox("Loop", initial_value=False, hint="replay from the start")
            self.pause_on_contact = gui.add_checkbox(
                "Pause on first contact",
                initial_value=False,
                hint="stop the replay at the first frame where the gripper touches the object",
            )
        on_seek, on_play, on_speed = self._on_seek, self._on_play, self._on_speed
        on_phase_step, on_loop = self._on_phase_step, self._on_loop
        on_pause_on_contact = self._on_pause_on_contact
        self.timeline.on_update(
            lambda e: on_seek(int(e.target.value)) if e.client is not None else None
        )

        def play(e: viser.GuiEvent) -> None:
            if e.client is None:
                return
            self._playing = not self._playing
            on_play(self._playing)

        self.play_button.on_click(play)
        self.speed.on_update(
            lambda e: on_speed(SPEEDS[e.target.value]) if e.client is not None else None
        )

        def phase_step(e: viser.GuiEvent) -> None:
            if e.client is not None:
                on_phase_step(-1 if str(e.target.value).startswith("◀") else 1)

        self.phase_step.on_click(phase_step)
        self.loop.on_update(
            lambda e: on_loop(bool(e.target.value)) if e.client is not None else None
        )
        self.pause_on_contact.on_update(
            lambda e: on_pause_on_contact(bool(e.target.value)) if e.client is not None else None
        )

    def set_playing(self, playing: bool) -> None:
        self._playing = playing

    def running(self) -> None:
        self.run_button.disabled = True
        self.progress.value = 0.0
        self.progress.animated = True
        self.outcome.content = '<div data-outcome="running">Outcome: running…</div>'
        self.story.content = ""
        self.phase.content = '<div data-phase="">Phase: starting</div>'
        self.timeline.disabled = True
        self.play_button.disabled = True
        self._set_marks([], 0, 0)

    def show_known(self, gt: str | None, est: str | None) -> None:
        """The selected grasp's outcomes in the known rows: at the GT pose and at the estimate
        (``data-known-gt`` / ``data-known-est``), or nothing when unknown."""
        if gt is None and est is None:
            self.known.content = ""
            return

        def word(o: str | None, where: str) -> str:
            if o is None:
                return f"not run {where}"
            color = OUTCOME_COLORS.get(o, "#000000")
            verb = "holds" if o == "success" else "ends as"
            shown = "" if o == "success" else f' <b style="color:{color}">{html.escape(o)}</b>'
            return f"{verb}{shown} {where}"

        hint = (
            " Press Run trial to watch why."
            if gt == "success" and est not in (None, "success")
            else ""
        )
        self.known.content = (
            f'<div data-known-gt="{html.escape(gt or "")}" '
            f'data-known-est="{html.escape(est or "")}" style="font-size:0.85em">'
            "In the experiment's rows this grasp "
            f"{word(gt, 'at the GT pose')} and {word(est, 'at the estimate')}.{hint}</div>"
        )

    def show_queued(self, ahead: int) -> None:
        """The click waits for a worker: how many trials go first."""
        self.phase.content = (
            f'<div data-phase="queued">Phase: <b>queued ({ahead} ahead)</b>: every worker is '
            "busy; it starts when one is free</div>"
        )

    def finished(
        self,
        outcome: str,
        reason: str,
        *,
        stored: str | None,
        timing: str,
        whole_lift: bool = False,
        story: str = "",
    ) -> None:
        self.run_button.disabled = False
        self.progress.animated = False
        self.progress.value = 100.0
        note = (
            "live: whole lift; the store used the fast protocol's early end (untick Whole lift "
            "to re-run exactly the stored trial)"
            if whole_lift and stored is not None and stored != outcome
            else ""
        )
        self.outcome.content = outcome_html(
            outcome, reason=reason, stored=stored, protocol_note=note
        )
        self.story.content = story
        self.timing.content = timing

    def stale(self, what: str, outcome: str | None) -> None:
        """The shown trial belongs to an earlier selection (``what``): say so, keep its replay."""
        if outcome is None:
            self.outcome.content = outcome_html(None)
        else:
            color = OUTCOME_COLORS.get(outcome, "#000000")
            self.outcome.content = (
                f'<div data-outcome="" data-stale-outcome="{html.escape(outcome)}">'
                f"Outcome: – <i>(not run for this selection)</i><br>"
                f'<span style="font-size:0.85em;color:#666">previous trial ({html.escape(what)}): '
                f'<b style="color:{color}">{html.escape(outcome)}</b></span></div>'
            )
        self.story.content = ""

    def show_frame(
        self,
        phase: str,
        t_s: float,
        index: int,
        n: int,
        sim_total_s: float,
        starts: list[tuple[int, str]] | None = None,
    ) -> None:
        self.phase.content = phase_html(phase, t_s, index, n)
        if starts is not None:
            self._set_marks(starts, n, index)
        if sim_total_s > 0:
            self.progress.value = float(min(100.0, 100.0 * t_s / sim_total_s))
        self.timeline.max = max(n - 1, 1)
        self.timeline.value = index
        self.timeline.disabled = n <= 1
        self.play_button.disabled = n <= 1

    def show_phases(self, starts: list[tuple[int, str]], n: int, index: int) -> None:
        """The timeline's length, phase marks and strip for the whole trial (once it ended)."""
        self.timeline.max = max(n - 1, 1)
        self.timeline.disabled = n <= 1
        self.play_button.disabled = n <= 1
        self._set_marks(starts, n, index)

    def _set_marks(self, starts: list[tuple[int, str]], n: int, index: int) -> None:
        """Phase marks on the timeline (once per phase list) and the phase strip below it."""
        self.phase_marks.content = phase_marks_html(starts, n, index)
        key = tuple(starts)
        if key != self._marks_key:
            self._marks_key = key
            # a private prop of viser 1.1's slider (cosmetic; the strip below says the same)
            with contextlib.suppress(Exception):
                self.timeline._marks = tuple(GuiSliderMark(float(i), p) for i, p in starts)

    def clear(self) -> None:
        self.run_button.disabled = False
        self.progress.value = 0.0
        self.progress.animated = False
        self.outcome.content = outcome_html(None)
        self.phase.content = '<div data-phase="">Phase: –</div>'
        self.timeline.disabled = True
        self.play_button.disabled = True
        self.timing.content = ""
        self.story.content = ""
        self._set_marks([], 0, 0)
