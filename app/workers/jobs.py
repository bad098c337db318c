"""Live trials: a request, the job that runs it on the worker pool, and what comes back.

- :class:`TrialRequest` is everything one trial needs (gripper spec, the physical mesh at its true
  pose, the executed TCP pose, the jaw width). :func:`run_trial_request` calls **the** trial
  function of :mod:`graspbench_core.trial` (the batch runner's): there is no second physics here.
- :class:`TrialJob` runs a request on the shared worker pool (:mod:`app.workers.trial_pool`,
  never in the event loop) and collects the trial's
  :class:`~graspbench_core.trial_recording.TrialFrame` values as they are produced; the player
  (:mod:`app.view.replay`) follows it.
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh
from numpy.typing import NDArray

from graspbench_core.grippers import GripperSpec
from graspbench_core.trial_recording import TrialFrame

__all__ = [
    "TrialCancelledError",
    "TrialJob",
    "TrialOutcome",
    "TrialRequest",
    "frames_from_recording",
    "run_trial_request",
    "trial_api",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrialRequest:
    """Inputs of one live trial (the same as a batch trial's)."""

    spec: GripperSpec
    mesh: trimesh.Trimesh
    """The physical (GT) object mesh, metres, object frame."""
    T_w2o: NDArray[np.float64]
    """True object pose in the world."""
    T_w2g: NDArray[np.float64]
    """Executed TCP pose (``T_w2g_est``, or ``T_w2g_gt``)."""
    width_m: float
    mesh_key: str = ""
    """Identifies ``mesh`` (for reusing a physics world)."""
    settings: Any = None
    """The trial's ``TrialSettings`` (``None``: the defaults)."""


@dataclass(frozen=True)
class TrialOutcome:
    """What the live trial returned (a view of the trial's own result)."""

    outcome: str
    phase: str
    n_steps: int
    wall_time_s: float
    sim_time_s: float
    reason: str = ""
    result: Any = None
    """The trial function's own return value (None when it raised)."""


# ---------------------------------------------------------------------------------------------
# The trial function (graspbench_core.trial): adapter
# ---------------------------------------------------------------------------------------------


def trial_api() -> Any:
    """The :mod:`graspbench_core.trial` module (ImportError when it is not there)."""
    from graspbench_core import trial

    return trial


def frames_from_recording(recording: Any) -> list[TrialFrame]:
    """The frames of a :class:`~graspbench_core.trial_recording.TrialRecording` (none for
    ``None``)."""
    return [] if recording is None else recording.frames()


class TrialCancelledError(Exception):
    """Raised inside the frame callback to stop a trial whose client left."""


def run_trial_request(
    req: TrialRequest,
    *,
    on_frame: Callable[[TrialFrame], None] | None = None,
    settings: Any = None,
) -> tuple[TrialOutcome, list[TrialFrame], bool]:
    """Run ``req`` with :func:`graspbench_core.trial.run_trial`; ``(outcome, frames, streamed)``.

    ``streamed`` is True when the frames reached ``on_frame`` while the trial ran (then they are
    not returned again: ``frames`` is empty); otherwise the recording's frames are returned. The
    outcome's ``result`` is the trial's own result without its recording, so a finished trial
    travels back once. ``settings`` defaults to the request's own. The physics world is the
    trial module's cached one (per thread).
    """
    trial = trial_api()
    fn = trial.run_trial
    kwargs: dict[str, Any] = {"record": True}
    settings = settings if settings is not None else req.settings
    if settings is not None:
        kwargs["settings"] = settings
    streamed = on_frame is not None
    if streamed:
        kwargs["on_frame"] = on_frame
    result = fn(req.spec, req.mesh, req.T_w2o, req.T_w2g, req.width_m, **kwargs)
    frames = [] if streamed else frames_from_recording(result.recording)
    result = dataclasses.replace(result, recording=None)
    out = TrialOutcome(
        outcome=str(result.outcome),
        phase=str(result.phase),
        n_steps=int(result.n_steps),
        wall_time_s=float(result.wall_time_s),
        sim_time_s=float(result.sim_time_s),
        reason=str(result.reason or ""),
        result=result,
    )
    return out, frames, streamed


@dataclass
class TrialJob:
    """One running (or finished) live trial and the frames it has produced so far."""

    request: TrialRequest
    frames: list[TrialFrame] = field(default_factory=list)
    outcome: TrialOutcome | None = None
    error: str | None = None
    streamed: bool = False
    started_s: float = field(default_factory=time.perf_counter)
    first_frame_s: float | None = None
    picked_s: float | None = None
    """When a worker took the job from its queue (``perf_counter``)."""
    done_s: float | None = None
    cancelled: threading.Event = field(default_factory=threading.Event)
    done: threading.Event = field(default_factory=threading.Event)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    on_done: list[Callable[[TrialJob], None]] = field(default_factory=list)
    future: Future | None = None

    def _add_frame(self, frame: TrialFrame) -> None:
        if self.cancelled.is_set():
            raise TrialCancelledError
        with self._lock:
            self.frames.append(frame)
            if self.first_frame_s is None:
                self.first_frame_s = time.perf_counter()

    def snapshot(self) -> list[TrialFrame]:
        with self._lock:
            return list(self.frames)

    def run(self) -> None:
        """Body of a thread worker: runs the trial here."""
        if self.cancelled.is_set():
            self.error = "cancelled"
            self._finish()
            return
        try:
            outcome, frames, streamed = run_trial_request(self.request, on_frame=self._add_frame)
            self.complete(outcome, frames, streamed)
        except TrialCancelledError:
            self.error = "cancelled"
            self._finish()
        except Exception as exc:  # a failing trial is shown as `error`
            self.fail(exc)

    def complete(self, outcome: TrialOutcome, frames: list[TrialFrame], streamed: bool) -> None:
        with self._lock:
            if not streamed or len(frames) > len(self.frames):
                self.frames = frames
            if self.first_frame_s is None and frames:
                self.first_frame_s = time.perf_counter()
        self.streamed = streamed
        self.outcome = outcome
        self._finish()

    def fail(self, exc: BaseException) -> None:
        log.error("live trial failed: %s: %s", type(exc).__name__, exc)
        self.error = f"{type(exc).__name__}: {exc}"
        self.outcome = TrialOutcome("error", "", 0, 0.0, 0.0, reason=self.error)
        self._finish()

    def add_done_callback(self, cb: Callable[[TrialJob], None]) -> None:
        """Call ``cb(job)`` when the job is done (at once if it already is)."""
        with self._lock:
            if not self.done.is_set():
                self.on_done.append(cb)
                return
        self._call(cb)

    def _call(self, cb: Callable[[TrialJob], None]) -> None:
        try:
            cb(self)
        except Exception:
            log.exception("trial done callback failed")

    def _finish(self) -> None:
        with self._lock:
            self.done_s = time.perf_counter()
            self.done.set()
            callbacks = list(self.on_done)
        for cb in callbacks:
            self._call(cb)

    def cancel(self) -> None:
        self.cancelled.set()
        if self.future is not None:
            self.future.cancel()
