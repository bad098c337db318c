"""Where tasks run: in this process (``serial``), in a local process pool (``process``) or on
Ray (``ray``, a local instance by default or an existing cluster by address).

Every executor takes a picklable ``fn(item) -> result`` and yields :class:`TaskOutcome` values
as tasks finish (unordered). A task that raises becomes a ``TaskOutcome`` with ``error`` set and
the others go on. A worker process that dies (segfault, OOM kill, ``os._exit``) is replaced and
its tasks are retried once (``max_retries``); a task whose worker dies again is reported failed.

Workers are long-lived: module-level caches in the worker (PyBullet worlds per object and
gripper) survive from one task to the next. They never outlive the process that started them:
a process worker exits within ``tol.parent_watch_interval_s`` of its parent's death
(:func:`watch_parent`); a local Ray instance's processes share the fate of the driver that
started them (Ray's own mechanism), and on a cluster Ray ends a job's workers when its driver
is gone.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import logging
import multiprocessing
import os
import shutil
import tempfile
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, Literal, TypeVar

from .ray_reaper import reaped_ray_environment
from .resources import worker_count
from .tolerances import tol

__all__ = [
    "DEFAULT_NODE_LOSS_TIMEOUT_S",
    "EXECUTORS",
    "ClusterLostError",
    "ExecutorName",
    "TaskOutcome",
    "process_session",
    "ray_session",
    "run_tasks",
]

log = logging.getLogger(__name__)

T = TypeVar("T")
R = TypeVar("R")

ExecutorName = Literal["serial", "process", "ray"]
DEFAULT_NODE_LOSS_TIMEOUT_S = 180.0
"""How long a Ray run waits with no node left that can take its tasks before it stops (s)."""
_RAY_POLL_S = 2.0
"""How often a Ray run that waits for a result looks at the cluster's nodes (s)."""


class ClusterLostError(OSError):
    """No node of the Ray cluster can run the remaining tasks (every worker node is gone): an
    environment failure, like a lost connection (the command line prints it as one line)."""


RAY_TEMP_DIR_MAX_CHARS = 40
"""Longest temp folder handed to a local Ray: its unix sockets sit ~62 characters deeper and
Linux allows 107 in all; a longer one is replaced by a fresh folder in the system temp folder."""
EXECUTORS: tuple[str, ...] = ("serial", "process", "ray")


@dataclass(frozen=True)
class TaskOutcome(Generic[T, R]):
    """What became of one task."""

    item: T
    result: R | None
    """The task's return value (None when it failed)."""
    error: str | None = None
    """Traceback text of the exception, or why the worker was lost."""
    attempts: int = 1


def _call(fn: Callable[[T], R], item: T) -> tuple[R | None, str | None]:
    """Run in the worker: turn exceptions into values so one bad task never stops the run."""
    try:
        return fn(item), None
    except Exception:
        return None, traceback.format_exc()


def _serial(fn: Callable[[T], R], items: list[T]) -> Iterator[TaskOutcome[T, R]]:
    for item in items:
        result, error = _call(fn, item)
        yield TaskOutcome(item, result, error)


def watch_parent(parent_pid: int, *, interval_s: float | None = None) -> None:
    """In a worker process: exit as soon as ``parent_pid`` is no longer this process's parent.

    A daemon thread polls ``os.getppid()`` every ``tol.parent_watch_interval_s``: when the
    process that started the worker dies (even by SIGKILL, which runs no clean-up) the worker is
    re-parented and leaves with ``os._exit`` instead of living on as an orphan. (Linux's
    ``PR_SET_PDEATHSIG`` is not used: it fires when the parent *thread* that started the worker
    ends, and pool workers may be started from short-lived threads.) Once the workers are gone,
    multiprocessing's resource tracker sees its pipe close and exits too.
    """
    interval = tol.parent_watch_interval_s if interval_s is None else interval_s

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(interval)
        os._exit(1)

    threading.Thread(target=watch, name="graspbench-parent-watch", daemon=True).start()


class _ProcessPool:
    """A spawn-context process pool that can be rebuilt after a worker dies.

    Kept open across calls inside :func:`process_session`, so worker start-up (imports) and the
    workers' caches (PyBullet worlds) are paid once per run, not once per stage.
    """

    def __init__(self, workers: int, *, warm_up: Callable[[], Any] | None = None) -> None:
        self.workers = workers
        self._ctx = multiprocessing.get_context("spawn")  # no forked PyBullet / thread state
        self._pool: cf.ProcessPoolExecutor | None = None
        self._warm_up = warm_up

    def get(self) -> cf.ProcessPoolExecutor:
        """The pool, started on first use (its workers get ``warm_up`` first)."""
        if self._pool is None:
            self._pool = cf.ProcessPoolExecutor(
                max_workers=self.workers,
                mp_context=self._ctx,
                initializer=watch_parent,
                initargs=(os.getpid(),),
            )
            if self._warm_up is not None:
                for _ in range(self.workers):
                    self._pool.submit(self._warm_up)
        return self._pool

    def discard(self, *, wait: bool) -> None:
        """Shut the current pool down (a broken one without waiting); the next get() rebuilds."""
        if self._pool is not None:
            self._pool.shutdown(wait=wait, cancel_futures=True)
            self._pool = None


_SESSION_POOL: _ProcessPool | None = None
_UNKNOWN_TASKS = 1 << 30
"""Stands for "as many tasks as workers could take" when the count is not known yet."""


@contextlib.contextmanager
def process_session(
    *,
    workers: int | None = None,
    warm_up: Callable[[], Any] | None = None,
    tasks: int | None = None,
) -> Iterator[None]:
    """One process pool for every ``executor="process"`` call inside the body.

    ``warm_up`` (picklable, no arguments) is sent to each worker at once, so the workers start
    and import while this process goes on (planning, reading the dataset). ``tasks``: how many
    tasks the body will run, when known: the pool has no more workers than that (nor than the
    machine holds, :func:`graspbench_core.resources.worker_count`), and with ``tasks=0`` it is
    started only if a call needs it after all. Nested sessions reuse the outer one.
    """
    global _SESSION_POOL
    if _SESSION_POOL is not None:
        yield
        return
    n = worker_count(workers, n_tasks=_UNKNOWN_TASKS if tasks is None else max(tasks, 1))
    pool = _ProcessPool(n, warm_up=warm_up)
    if tasks != 0:
        pool.get()  # start the workers now, while the caller plans
    _SESSION_POOL = pool
    try:
        yield
    finally:
        _SESSION_POOL = None
        pool.discard(wait=True)


def _process(
    fn: Callable[[T], R], items: list[T], workers: int | None, max_retries: int
) -> Iterator[TaskOutcome[T, R]]:
    """A process pool that survives worker deaths.

    At most ``2 * workers`` tasks are in flight (each worker has the next one queued, so it never
    waits for this process to hand it work), so when a worker dies the suspects are exactly the
    in-flight tasks. The pool is rebuilt and each suspect is re-run **alone**, so an innocent task
    that happened to run beside a crashing one is not blamed; a task that dies again while alone
    is reported failed. Inside :func:`process_session` the session's pool (and its size) is used.
    """
    holder = _SESSION_POOL or _ProcessPool(worker_count(workers, n_tasks=len(items)))
    max_inflight = 2 * holder.workers
    attempts = dict.fromkeys(range(len(items)), 0)
    queue = deque(range(len(items)))
    suspects: deque[int] = deque()
    try:
        while queue or suspects:
            pool = holder.get()
            inflight: dict[cf.Future[tuple[R | None, str | None]], int] = {}

            def submit(i: int, pool=pool, inflight=inflight) -> None:
                attempts[i] += 1
                inflight[pool.submit(_call, fn, items[i])] = i

            broken = False
            try:
                while not broken and (queue or suspects or inflight):
                    if suspects:
                        if not inflight:
                            submit(suspects.popleft())
                    else:
                        while queue and len(inflight) < max_inflight:
                            submit(queue.popleft())
                    done, _ = cf.wait(inflight, return_when=cf.FIRST_COMPLETED)
                    for fut in done:
                        if isinstance(fut.exception(), BrokenProcessPool):
                            broken = True
                            continue
                        i = inflight.pop(fut)
                        yield TaskOutcome(items[i], *fut.result(), attempts[i])
            finally:
                if broken or holder is not _SESSION_POOL:
                    holder.discard(wait=not broken)
                else:  # an abandoned generator must not leave tasks running in the session pool
                    for fut in inflight:
                        fut.cancel()
            if broken:
                for fut, i in inflight.items():
                    if fut.done() and fut.exception() is None:
                        yield TaskOutcome(items[i], *fut.result(), attempts[i])
                    elif attempts[i] > max_retries:
                        yield TaskOutcome(
                            items[i], None, "worker process died (retried once)", attempts[i]
                        )
                    else:
                        suspects.append(i)
                log.warning(
                    "a worker process died; re-running %d task(s) one at a time", len(suspects)
                )
    finally:
        if holder is not _SESSION_POOL:
            holder.discard(wait=True)


def _ray(
    fn: Callable[[T], R],
    items: list[T],
    workers: int | None,
    address: str | None,
    temp_dir: Path | None,
    max_retries: int,
    node_loss_timeout_s: float = DEFAULT_NODE_LOSS_TIMEOUT_S,
) -> Iterator[TaskOutcome[T, R]]:
    try:
        import ray
    except ImportError as exc:  # pragma: no cover - ray is a declared dependency
        raise RuntimeError("the ray executor needs the 'ray' package (pip install ray)") from exc
    with ray_session(workers=workers, address=address, temp_dir=temp_dir):
        yield from _ray_map(ray, fn, items, max_retries, node_loss_timeout_s)


def _ray_map(ray, fn, items, max_retries, node_loss_timeout_s=DEFAULT_NODE_LOSS_TIMEOUT_S):
    remote = ray.remote(num_cpus=1, max_retries=max_retries)(_call)
    refs = {remote.remote(fn, item): i for i, item in enumerate(items)}
    waiting = list(refs)
    lost_since: float | None = None
    while waiting:
        done, waiting = ray.wait(waiting, num_returns=1, timeout=_RAY_POLL_S)
        if not done:  # waiting: is there still a node that can run the tasks?
            capable, lost = _ray_nodes(ray)
            if capable:
                lost_since = None
                continue
            now = time.monotonic()
            if lost_since is None:
                lost_since = now
                log.warning("no Ray node with CPUs is alive (lost: %s)", ", ".join(lost) or "-")
            if now - lost_since >= node_loss_timeout_s:
                for ref in waiting:
                    with contextlib.suppress(Exception):
                        ray.cancel(ref)
                raise ClusterLostError(
                    f"the Ray cluster has had no node with CPUs for {node_loss_timeout_s:g} s "
                    f"(lost: {', '.join(lost) or 'none listed'}); {len(waiting)} of {len(items)} "
                    "tasks not run. Finished tasks are kept: run the same command again once "
                    "nodes are back"
                )
            continue
        lost_since = None
        for ref in done:
            i = refs[ref]
            try:
                result, error = ray.get(ref)
            except ray.exceptions.WorkerCrashedError:
                result, error = None, "worker process died (retried once)"
            except ray.exceptions.RayError as exc:
                result, error = None, f"ray error: {exc}"
            yield TaskOutcome(items[i], result, error)


def _ray_nodes(ray: Any) -> tuple[int, list[str]]:
    """``(alive nodes with CPUs, descriptions of dead nodes)`` of the connected cluster."""
    capable, lost = 0, []
    for node in ray.nodes():
        if node.get("Alive"):
            capable += (node.get("Resources") or {}).get("CPU", 0) > 0
        else:
            lost.append(f"{node.get('NodeManagerAddress', '?')} ({node.get('NodeID', '?')[:8]})")
    return capable, lost


@contextlib.contextmanager
def ray_session(
    *, workers: int | None = None, address: str | None = None, temp_dir: Path | None = None
) -> Iterator[None]:
    """Ray initialised for the body (a local instance, or the cluster at ``address``).

    A local instance keeps its session files (sockets, logs) in ``temp_dir`` when given, else in
    a scratch folder under the system's temp folder that is removed when the session ends (so
    nothing piles up, in a results store or in Ray's ``/tmp/ray``). Nested sessions reuse the
    outer one; only the session that started Ray shuts it down.
    """
    import ray

    if ray.is_initialized():
        yield
        return
    kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
    scratch: Path | None = None
    if address:
        kwargs["address"] = address
    else:
        if workers:
            kwargs["num_cpus"] = worker_count(workers, n_tasks=_UNKNOWN_TASKS)
        if temp_dir is None:
            scratch = Path(tempfile.mkdtemp(prefix="graspbench-ray-"))
            if len(str(scratch)) > RAY_TEMP_DIR_MAX_CHARS:  # a long $TMPDIR: sockets too long
                scratch.rmdir()
                scratch = Path(tempfile.mkdtemp(prefix="graspbench-ray-", dir="/tmp"))
            kwargs["_temp_dir"] = str(scratch)
        else:
            resolved = temp_dir.resolve()
            if len(str(resolved)) > RAY_TEMP_DIR_MAX_CHARS:
                short = Path(tempfile.mkdtemp(prefix="gbray-"))
                log.info(
                    "Ray's temp folder %s is too long for its socket paths; using %s",
                    resolved,
                    short,
                )
                resolved = short
                scratch = short
            resolved.mkdir(parents=True, exist_ok=True)
            kwargs["_temp_dir"] = str(resolved)
    # Workers must import graspbench the same way this process does.
    kwargs["runtime_env"] = {"env_vars": {"PYTHONPATH": os.pathsep.join(_import_roots())}}
    log.info("starting Ray (%s)", address or "local")
    # a local instance is this run's: its processes end with the run, even a SIGKILLed one
    reaped = contextlib.nullcontext() if address else reaped_ray_environment(scratch)
    with reaped:
        ray.init(**kwargs)
        try:
            yield
        finally:
            ray.shutdown()
            if scratch is not None:
                shutil.rmtree(scratch, ignore_errors=True)


def _import_roots() -> list[str]:
    import graspbench_core

    roots = [str(Path(graspbench_core.__file__).resolve().parents[1])]
    if os.environ.get("PYTHONPATH"):
        roots.append(os.environ["PYTHONPATH"])
    return roots


def run_tasks(
    fn: Callable[[T], R],
    items: Iterable[T],
    *,
    executor: ExecutorName = "serial",
    workers: int | None = None,
    address: str | None = None,
    temp_dir: Path | None = None,
    max_retries: int = 1,
    node_loss_timeout_s: float = DEFAULT_NODE_LOSS_TIMEOUT_S,
) -> Iterator[TaskOutcome[T, R]]:
    """Run ``fn`` over ``items`` and yield an :class:`TaskOutcome` per item as each finishes.

    ``fn`` and the items must be picklable (module-level function, plain values) for ``process``
    and ``ray``. ``workers`` defaults to the number of CPUs; it is capped by the tasks and by
    what the machine holds (:func:`graspbench_core.resources.worker_count`), and no worker is
    started for no task. ``address`` joins a running Ray
    cluster; ``temp_dir`` is where a local Ray instance keeps its files (default: a scratch
    folder, removed after). On Ray, when no alive node with CPUs is left for
    ``node_loss_timeout_s`` while tasks wait, :class:`ClusterLostError` is raised (naming the
    lost nodes); the outcomes yielded before stand.
    """
    items = list(items)
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; expected one of {', '.join(EXECUTORS)}")
    if not items:
        return iter(())
    if executor == "serial":
        return _serial(fn, items)
    if executor == "process":
        return _process(fn, items, workers, max_retries)
    return _ray(fn, items, workers, address, temp_dir, max_retries, node_loss_timeout_s)
