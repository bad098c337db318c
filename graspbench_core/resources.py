"""What this machine can give a run: usable CPUs, available memory, and the worker count that
follows from them and from the work to do."""

from __future__ import annotations

import logging
import os

from .tolerances import tol

__all__ = ["available_memory_bytes", "usable_cpus", "worker_count"]

log = logging.getLogger(__name__)


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def available_memory_bytes() -> int | None:
    """Memory available to new processes (``MemAvailable`` of ``/proc/meminfo``); None when
    the OS does not say."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, OSError, ValueError):  # pragma: no cover
        return None


def worker_count(requested: int | None, *, n_tasks: int) -> int:
    """How many worker processes to start for ``n_tasks`` tasks.

    ``requested`` (None: one per usable CPU) is capped by the tasks (no idle worker), the usable
    CPUs (trials are CPU-bound: more workers only add memory) and the available memory
    (``tol.worker_memory_mb`` per worker). 0 for no task, else at least 1. A cap below an
    explicit request is logged.
    """
    if n_tasks <= 0:
        return 0
    cpus = usable_cpus()
    want = cpus if requested is None else max(1, int(requested))
    memory = available_memory_bytes()
    by_memory = want if memory is None else max(1, int(memory // (tol.worker_memory_mb * 2**20)))
    n = max(1, min(want, n_tasks, cpus, by_memory))
    if requested is not None and n < min(want, n_tasks):
        log.warning(
            "%d workers asked for; starting %d (%d usable CPUs, room for %d workers of %.0f MB "
            "in the available memory)",
            want,
            n,
            cpus,
            by_memory,
            tol.worker_memory_mb,
        )
    return n
