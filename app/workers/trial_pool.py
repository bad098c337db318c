"""The server's trial workers: lanes that keep a Run trial click from ever waiting in line.

Every worker is a thread that takes jobs from two lanes: *interactive* (a client's Run trial)
first, then *batch* (an "Evaluate all" of many candidates). ``max_workers`` threads serve both
lanes and ``interactive_workers`` more serve only the interactive one, so a click starts at
once even while evaluations or a few other clients keep the others busy.

A thread either runs its trial itself (``kind="thread"``, in the trial module's world cache,
which is per thread; all threads share one GIL) or drives a worker process of its own
(``kind="process"``, the server's default: real parallelism, and a PyBullet crash costs one
trial, not the server). A worker process streams each recorded frame back over its pipe as the
trial produces it, takes a cancel between two frames (a client that leaves frees its worker),
keeps the meshes it was sent and the trial module's world cache, and is restarted if it dies.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import multiprocessing
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any, Literal

from app.workers.jobs import (
    TrialCancelledError,
    TrialJob,
    TrialOutcome,
    TrialRequest,
    run_trial_request,
    trial_api,
)

__all__ = ["TrialPool"]

log = logging.getLogger(__name__)

_POLL_S = 0.05
"""How often a lane thread checks its job for a cancel while waiting on its process."""


# ---------------------------------------------------------------------------------------------
# Worker process
# ---------------------------------------------------------------------------------------------


def _child_main(conn: Any) -> None:
    """Body of a trial worker process: run requests from ``conn``, stream frames back."""
    trial_api()  # import the physics now, not at the first click
    meshes: dict[str, Any] = {}
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        kind = msg[0]
        if kind == "stop":
            return
        if kind != "run":
            continue  # a cancel for a trial that already ended
        _, job_id, req, mesh, warm_only = msg
        if mesh is not None:
            meshes[req.mesh_key] = mesh
        req = dataclasses.replace(req, mesh=meshes[req.mesh_key] if mesh is None else mesh)
        if warm_only:  # build the physics world of (mesh, gripper) ahead of the first click
            from graspbench_core.physics_world import get_world

            get_world(req.mesh, req.spec)
            conn.send(("warm", job_id))
            continue

        def on_frame(frame: Any, job_id: int = job_id) -> None:
            while conn.poll():
                m = conn.recv()
                if m[0] == "stop":
                    raise SystemExit(0)
                if m[0] == "cancel" and m[1] == job_id:
                    raise TrialCancelledError
            conn.send(("frame", job_id, frame))

        try:
            out, frames, streamed = run_trial_request(req, on_frame=on_frame)
            conn.send(("done", job_id, out, None if streamed else frames))
        except TrialCancelledError:
            conn.send(("cancelled", job_id))
        except Exception as exc:  # shown as `error` with its reason
            conn.send(("error", job_id, f"{type(exc).__name__}: {exc}"))


class _WorkerProcess:
    """One trial worker process and its pipe, driven by one lane thread."""

    def __init__(self, name: str) -> None:
        self.name = name
        self._ctx = multiprocessing.get_context("spawn")  # no forked PyBullet / thread state
        self._proc: Any = None
        self._conn: Any = None
        self._meshes: set[str] = set()
        self._next_id = 0
        self.lock = threading.Lock()
        """Held while a trial or a warm-up uses the pipe (one reader at a time)."""

    def start(self) -> None:
        if self._proc is not None and self._proc.is_alive():
            return
        parent, child = self._ctx.Pipe()
        self._proc = self._ctx.Process(
            target=_child_main, args=(child,), name=self.name, daemon=True
        )
        self._proc.start()
        child.close()
        self._conn = parent
        self._meshes = set()

    def _send_request(self, req: TrialRequest, *, warm_only: bool) -> int:
        self.start()
        self._next_id += 1
        known = bool(req.mesh_key) and req.mesh_key in self._meshes
        light = dataclasses.replace(req, mesh=None)
        self._conn.send(("run", self._next_id, light, None if known else req.mesh, warm_only))
        if req.mesh_key:
            self._meshes.add(req.mesh_key)
        return self._next_id

    def _lost(self) -> str:
        code = self._proc.exitcode if self._proc is not None else None
        self._proc = None
        return f"the trial worker process died (exit code {code})"

    def warm(self, req: TrialRequest) -> None:
        """Build the world of ``req`` in the process (blocks until it is built)."""
        with self.lock:
            self._warm(req)

    def _warm(self, req: TrialRequest) -> None:
        job_id = self._send_request(req, warm_only=True)
        while True:
            try:
                msg = self._conn.recv()
            except (EOFError, OSError):
                log.warning("%s: %s while warming up", self.name, self._lost())
                return
            if msg[0] in ("warm", "error") and msg[1] == job_id:
                return

    def run(self, job: TrialJob) -> None:
        """Run ``job`` in the process, adding its frames to the job as they arrive."""
        with self.lock:
            self._run(job)

    def _run(self, job: TrialJob) -> None:
        try:
            job_id = self._send_request(job.request, warm_only=False)
        except (BrokenPipeError, OSError):
            self._proc = None
            job_id = self._send_request(job.request, warm_only=False)
        cancel_sent = False
        while True:
            if job.cancelled.is_set() and not cancel_sent:
                self._conn.send(("cancel", job_id))
                cancel_sent = True
            try:
                if not self._conn.poll(_POLL_S):
                    if not self._proc.is_alive():
                        job.fail(RuntimeError(self._lost()))
                        return
                    continue
                msg = self._conn.recv()
            except (EOFError, OSError):
                job.fail(RuntimeError(self._lost()))
                return
            kind, mid = msg[0], msg[1]
            if mid != job_id:
                continue  # left over from an earlier trial
            if kind == "frame":
                if not job.cancelled.is_set():
                    with job._lock:
                        job.frames.append(msg[2])
                        if job.first_frame_s is None:
                            job.first_frame_s = time.perf_counter()
            elif kind == "done" and job.cancelled.is_set():  # ended before it saw the cancel
                job.error = "cancelled"
                job._finish()
                return
            elif kind == "done":
                out: TrialOutcome = msg[2]
                frames = msg[3] if msg[3] is not None else job.snapshot()
                job.complete(out, frames, msg[3] is None)
                return
            elif kind == "cancelled":
                job.error = "cancelled"
                job._finish()
                return
            elif kind == "error":
                job.fail(RuntimeError(msg[2]))
                return

    def request_stop(self) -> None:
        """Ask the process to exit (between two frames, or when idle)."""
        if self._conn is not None:
            with contextlib.suppress(BrokenPipeError, OSError):
                self._conn.send(("stop",))

    def join(self, timeout_s: float = 2.0) -> None:
        """Wait for the process to exit; kill it after ``timeout_s``."""
        proc = self._proc
        if proc is not None:
            proc.join(timeout=timeout_s)
            if proc.is_alive():
                proc.kill()
            self._proc = None


# ---------------------------------------------------------------------------------------------
# Lanes
# ---------------------------------------------------------------------------------------------


class _Lanes:
    """Worker threads over an interactive and a batch queue (see the module docstring)."""

    def __init__(
        self,
        batch_workers: int,
        interactive_workers: int,
        run_job: Callable[[int], Callable[[TrialJob], None]],
    ) -> None:
        self._cv = threading.Condition()
        self._interactive: deque[TrialJob] = deque()
        self._batch: deque[TrialJob] = deque()
        self._closed = False
        self._threads = [
            threading.Thread(
                target=self._loop,
                args=(k < batch_workers, run_job(k)),
                name=f"trial-{k}",
                daemon=True,
            )
            for k in range(batch_workers + interactive_workers)
        ]
        for t in self._threads:
            t.start()

    def submit(self, job: TrialJob, *, interactive: bool) -> None:
        with self._cv:
            if self._closed:
                raise RuntimeError("the trial pool is shut down")
            (self._interactive if interactive else self._batch).append(job)
            self._cv.notify_all()

    def _next(self, takes_batch: bool) -> TrialJob | None:
        with self._cv:
            while not self._closed and not (self._interactive or (takes_batch and self._batch)):
                self._cv.wait()
            if self._closed:
                return None
            job = self._interactive.popleft() if self._interactive else self._batch.popleft()
            job.picked_s = time.perf_counter()
            return job

    def ahead(self, job: TrialJob) -> int | None:
        """How many queued jobs a worker takes before ``job`` (None: not queued any more)."""
        with self._cv:  # by identity: jobs are dataclasses holding arrays
            for k, queued in enumerate((*self._interactive, *self._batch)):
                if queued is job:
                    return k
            return None

    def _loop(self, takes_batch: bool, run: Callable[[TrialJob], None]) -> None:
        while (job := self._next(takes_batch)) is not None:
            if job.cancelled.is_set():
                job.error = "cancelled"
                job._finish()
                continue
            try:
                run(job)
            except Exception as exc:  # never lose a lane thread
                log.exception("trial worker failed")
                if not job.done.is_set():
                    job.fail(exc)

    def shutdown(self) -> None:
        """Stop the threads after their current trial; queued jobs end as cancelled."""
        with self._cv:
            self._closed = True
            pending = [*self._interactive, *self._batch]
            self._interactive.clear()
            self._batch.clear()
            self._cv.notify_all()
        for job in pending:
            job.error = "cancelled"
            job._finish()


# ---------------------------------------------------------------------------------------------
# Pool
# ---------------------------------------------------------------------------------------------


class TrialPool:
    """The shared trial workers of a server; PyBullet never runs in the event loop.

    ``kind="process"``: each worker thread drives its own worker process (parallel on every
    core; frames stream over a pipe). ``kind="thread"``: the threads run the trials themselves
    (one GIL; for debugging and tests that patch the trial). ``max_workers`` workers serve batch
    work and interactive trials, ``interactive_workers`` more only interactive ones.
    """

    def __init__(
        self,
        max_workers: int = 2,
        *,
        kind: Literal["process", "thread"] = "process",
        interactive_workers: int = 4,
    ) -> None:
        if kind not in ("process", "thread"):
            raise ValueError(f"TrialPool kind: expected 'process' or 'thread', got {kind!r}")
        if max_workers < 1 or interactive_workers < 0:
            raise ValueError(
                f"TrialPool: expected max_workers >= 1 and interactive_workers >= 0, got "
                f"{max_workers} and {interactive_workers}"
            )
        self.kind = kind
        self.max_workers = max_workers
        self._processes: list[_WorkerProcess] = []

        def run_job(k: int) -> Callable[[TrialJob], None]:
            if kind == "thread":
                return lambda job: job.run()
            proc = _WorkerProcess(f"graspbench-trial-{k}")
            self._processes.append(proc)
            return proc.run

        self._lanes = _Lanes(max_workers, interactive_workers, run_job)
        self._warm_thread: threading.Thread | None = None

    def submit(self, request: TrialRequest, *, interactive: bool = True) -> TrialJob:
        """Queue a trial; ``interactive=False`` for batch work (it never delays a click)."""
        job = TrialJob(request=request)
        self._lanes.submit(job, interactive=interactive)
        return job

    def ahead(self, job: TrialJob) -> int | None:
        """Jobs a worker takes before ``job``; None once a worker has it (or it ended)."""
        return self._lanes.ahead(job)

    def start_workers(self, warm: TrialRequest | None = None) -> threading.Thread:
        """Start the worker processes in the background (and build ``warm``'s world in each).

        Called once the server is ready, so process start-up never delays the page.
        """

        def body() -> None:
            # one at a time, so at most one process is importing while the first pages load
            for proc in list(self._processes):
                try:
                    with proc.lock:
                        proc.start()
                        if warm is not None:
                            proc._warm(warm)
                except Exception:
                    log.exception("%s: could not start", proc.name)

        self._warm_thread = threading.Thread(target=body, name="trial-warm", daemon=True)
        self._warm_thread.start()
        return self._warm_thread

    def shutdown(self) -> None:
        self._lanes.shutdown()
        for proc in self._processes:  # all at once, then wait: stopping takes one timeout
            proc.request_stop()
        for proc in self._processes:
            proc.join()
