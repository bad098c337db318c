"""Evaluations in the background, shared by every tab of a server.

An evaluation runs the protocol's stage sequence for one selection (instance, gripper, estimator,
condition: :func:`app.model.live.evaluate_candidates`) on the trial pool's batch lane, so a Run
trial
click always goes first. :class:`BackgroundEvaluations` runs each selection's evaluation once:
a second tab (or the first-view scout) asking for the same selection follows the running one.
Rows go to the shared results cache (:meth:`app.model.data.InspectorData.record_rows`) as soon as
the
evaluation ends, so every tab, a reload and a restarted server see them.

An evaluation nobody follows any more (its tabs closed or moved on) is cancelled between trials.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from app.model.data import InspectorData
from app.model.live import EvalProgress, EvaluationCancelledError, evaluate_candidates
from app.model.state import GraspOutcomes, Resolved
from app.workers.trial_pool import TrialPool

__all__ = ["BackgroundEvaluations", "Evaluation", "background_evaluations", "evaluation_key"]

log = logging.getLogger(__name__)

Listener = Callable[["Evaluation"], None]


def evaluation_key(r: Resolved) -> tuple[object, ...]:
    """What an evaluation's rows depend on: instance, gripper, estimator and condition."""
    s = r.selection
    return (s.image, s.inst, s.gripper, s.estimator, s.condition)


@dataclass
class Evaluation:
    """One selection's evaluation: progress while it runs, rows and outcomes when done."""

    key: tuple[object, ...]
    resolved: Resolved
    progress: EvalProgress | None = None
    """The current step's progress (None before the first trial ended)."""
    trials: int = 0
    """Trials simulated so far."""
    rows: Any = None
    outcomes: GraspOutcomes | None = None
    error: str = ""
    """Why it failed ('' when it did not); ``cancelled`` when nobody followed it any more."""
    finished: threading.Event = field(default_factory=threading.Event)
    """Set once the evaluation ended and its followers were told."""
    _ended: bool = False
    _followers: dict[int, tuple[Listener | None, Listener | None]] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    @property
    def running(self) -> bool:
        return not self._ended

    def follow(
        self, token: int, *, on_progress: Listener | None = None, on_done: Listener | None = None
    ) -> None:
        """Be told of progress and the end (``on_done`` at once when already finished)."""
        with self._lock:
            if not self._ended:
                self._followers[token] = (on_progress, on_done)
                return
        self.finished.wait()
        if on_done is not None:
            on_done(self)

    def unfollow(self, token: int) -> None:
        with self._lock:
            self._followers.pop(token, None)

    def abandoned(self) -> bool:
        with self._lock:
            return not self._followers

    def _progress(self, p: EvalProgress) -> None:
        self.progress = p
        self.trials += 1
        with self._lock:
            callbacks = [p for p, _ in self._followers.values() if p is not None]
        for cb in callbacks:
            _quietly(cb, self)

    def _finish(self) -> None:
        with self._lock:
            self._ended = True
            callbacks = [d for _, d in self._followers.values() if d is not None]
            self._followers.clear()
        for cb in callbacks:
            _quietly(cb, self)
        self.finished.set()


def _quietly(cb: Listener, ev: Evaluation) -> None:
    try:
        cb(ev)
    except Exception:  # a tab that went away must not stop the evaluation
        log.debug("evaluation listener failed", exc_info=True)


class BackgroundEvaluations:
    """The running evaluations of one server (one per selection at a time)."""

    def __init__(self, data: InspectorData, pool: TrialPool) -> None:
        self.data = data
        self.pool = pool
        self._running: dict[tuple[object, ...], Evaluation] = {}
        self._lock = threading.Lock()
        self._tokens = 0

    def token(self) -> int:
        """A fresh follower id (one per tab, or per scout)."""
        with self._lock:
            self._tokens += 1
            return self._tokens

    def running(self, r: Resolved) -> Evaluation | None:
        with self._lock:
            ev = self._running.get(evaluation_key(r))
        return ev if ev is not None and ev.running else None

    def start(
        self,
        r: Resolved,
        token: int,
        *,
        on_progress: Listener | None = None,
        on_done: Listener | None = None,
    ) -> Evaluation:
        """Evaluate ``r`` (or follow its running evaluation) for follower ``token``."""
        key = evaluation_key(r)
        with self._lock:
            ev = self._running.get(key)
            fresh = ev is None or not ev.running
            if fresh:
                ev = self._running[key] = Evaluation(key=key, resolved=r)
            assert ev is not None
            ev.follow(token, on_progress=on_progress, on_done=on_done)
        if fresh:
            threading.Thread(target=self._run, args=(ev,), name="evaluate", daemon=True).start()
        return ev

    def _run(self, ev: Evaluation) -> None:
        try:
            rows, outcomes = evaluate_candidates(
                self.data,
                ev.resolved,
                pool=self.pool,
                progress=ev._progress,
                cancelled=ev.abandoned,
            )
            self.data.record_rows(rows)  # before anyone is told: every tab reads them
            ev.rows, ev.outcomes = rows, outcomes
        except EvaluationCancelledError:
            ev.error = "cancelled"
            log.info("evaluation of %s stopped: nobody follows it any more", ev.key)
        except Exception as exc:
            ev.error = str(exc) or type(exc).__name__
            log.warning("evaluation of %s failed: %s", ev.key, ev.error)
        finally:
            with self._lock:
                if self._running.get(ev.key) is ev:
                    del self._running[ev.key]
            ev._finish()


def background_evaluations(data: InspectorData, pool: TrialPool) -> BackgroundEvaluations:
    """The server's :class:`BackgroundEvaluations` of ``data`` on ``pool`` (one per pair)."""
    return data.cached(
        ("background_evaluations", id(pool)), lambda: BackgroundEvaluations(data, pool)
    )
