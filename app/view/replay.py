"""The per-client replay player: plays a live trial's frames into a client's scene.

:class:`ReplayPlayer` plays a job's frames (:mod:`app.workers.jobs`) at real-time pace
(``speed``), each
frame inside ``atomic()``; it follows a running job (first frame as soon as it exists) and
scrubs / pauses / resumes.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import numpy as np

from app.workers.jobs import TrialJob
from graspbench_core.trial_recording import TrialFrame
from graspbench_core.vocabulary import PHASES

__all__ = ["DEFAULT_SPEED", "FRAME_RATE_HZ", "PHASES", "ReplayPlayer", "phase_starts"]

log = logging.getLogger(__name__)


FRAME_RATE_HZ = 30.0
"""Rate the player sends frames at (the browser draws ~20 fps in software rendering)."""
DEFAULT_SPEED = 0.25
"""Playback speed (x real time): a trial simulates 0.5-1.5 s, watchable at a quarter speed."""


def phase_starts(frames: list[TrialFrame]) -> list[tuple[int, str]]:
    """``(frame index, phase)`` of the first frame of every phase, in order."""
    out: list[tuple[int, str]] = []
    for i, f in enumerate(frames):
        if not out or out[-1][1] != f.phase:
            out.append((i, f.phase))
    return out


# ---------------------------------------------------------------------------------------------
# Player
# ---------------------------------------------------------------------------------------------


class ReplayPlayer:
    """Plays frames into a scene at real-time pace on its own thread.

    ``show(frame, index)`` is called for every displayed frame (the caller applies it inside
    ``atomic()`` and updates its GUI). The player follows a growing frame list (a running job)
    and stops at its end when the job is done.
    """

    def __init__(
        self,
        show: Callable[[TrialFrame, int, int], None],
        *,
        rate_hz: float = FRAME_RATE_HZ,
    ) -> None:
        self._show = show
        self._rate_hz = rate_hz
        self._job: TrialJob | None = None
        self._frames: list[TrialFrame] = []
        self._t_s = 0.0
        self.speed = DEFAULT_SPEED
        self.loop = False
        """Start over at the end (of a finished trial) instead of stopping."""
        self.pause_on_contact = False
        """Pause at the first frame where the gripper touches the object (once per load)."""
        self._contact_paused = False
        self.on_pause: Callable[[], None] | None = None
        """Called when the player pauses by itself (first contact)."""
        self.playing = False
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._last_index = -1
        self._thread = threading.Thread(target=self._loop, name="replay", daemon=True)
        self._thread.start()

    # ---- control --------------------------------------------------------------------------
    def load(self, job: TrialJob | None, frames: list[TrialFrame] | None = None) -> None:
        with self._lock:
            self._job = job
            self._frames = frames if frames is not None else []
            self._t_s = 0.0
            self._last_index = -1
            self._contact_paused = False
            self.playing = True
        self._wake.set()

    def frames(self) -> list[TrialFrame]:
        with self._lock:
            if self._job is not None:
                self._frames = self._job.snapshot()
            return self._frames

    def play(self) -> None:
        frames = self.frames()
        with self._lock:
            if frames and self._t_s >= frames[-1].t_s - 1e-9 and self._job_done():
                self._t_s = 0.0
            self.playing = True
        self._wake.set()

    def pause(self) -> None:
        with self._lock:
            self.playing = False

    def seek(self, index: int) -> None:
        """Show frame ``index`` and pause there."""
        frames = self.frames()
        if not frames:
            return
        i = int(np.clip(index, 0, len(frames) - 1))
        with self._lock:
            self.playing = False
            self._t_s = frames[i].t_s
            self._last_index = i
        self._show(frames[i], i, len(frames))

    @property
    def index(self) -> int:
        """The frame shown last (-1 before the first)."""
        return self._last_index

    def _job_done(self) -> bool:
        return self._job is None or self._job.done.is_set()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()

    def _first_contact(self, frames: list[TrialFrame], shown: int, i: int) -> int | None:
        """The first frame with a contact in ``(shown, i]`` when the player should pause there."""
        if not self.pause_on_contact or self._contact_paused:
            return None
        for k in range(max(shown + 1, 0), i + 1):
            if frames[k].contacts:
                return k
        return None

    # ---- loop -----------------------------------------------------------------------------
    def _loop(self) -> None:
        period = 1.0 / self._rate_hz
        last = time.perf_counter()
        while not self._stop.is_set():
            if not self.playing:
                self._wake.wait(0.2)
                self._wake.clear()
                last = time.perf_counter()
                continue
            now = time.perf_counter()
            dt, last = now - last, now
            frames = self.frames()
            if not frames:
                time.sleep(0.002)  # waiting for the first frame: poll fast
                continue
            with self._lock:
                if self._last_index < 0:
                    self._t_s = frames[0].t_s
                else:
                    self._t_s += dt * self.speed
                end = frames[-1].t_s
                if self._t_s >= end:
                    self._t_s = end
                    if self._job_done():
                        if self.loop and len(frames) > 1:
                            self._t_s = frames[0].t_s
                            self._last_index = -1
                        else:
                            self.playing = False
                t = self._t_s
            i = int(np.searchsorted([f.t_s for f in frames], t, side="right") - 1)
            i = max(i, 0)
            if i != self._last_index:
                first = self._first_contact(frames, self._last_index, i)
                if first is not None:  # never skip past the first touch: show it and pause
                    i = first
                    with self._lock:
                        self._t_s = frames[i].t_s
                        self.playing = False
                        self._contact_paused = True
                    if self.on_pause is not None:
                        self.on_pause()
                self._last_index = i
                try:
                    self._show(frames[i], i, len(frames))
                except Exception:  # a client that left must not kill the loop
                    log.debug("replay show failed", exc_info=True)
            time.sleep(max(0.0, period - (time.perf_counter() - now)))
