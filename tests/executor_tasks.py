"""Module-level task functions for the executor tests (workers import them by name)."""

from __future__ import annotations

import os


def square_or_fail(x: int) -> int:
    """x squared; raises for 3, kills its worker process for 5 (like a segfault would)."""
    if x == 3:
        raise ValueError("three is not allowed")
    if x == 5:
        os._exit(17)
    return x * x


def pid_of_worker(x: int) -> tuple[int, int]:
    return x, os.getpid()


def record_spawned_workers(monkeypatch) -> list[int]:
    """Record the pid of every worker process the executors start (spawn context)."""
    import multiprocessing.context

    started: list[int] = []
    real = multiprocessing.context.SpawnProcess._Popen

    def popen(process_obj):
        out = real(process_obj)
        started.append(out.pid)
        return out

    monkeypatch.setattr(multiprocessing.context.SpawnProcess, "_Popen", staticmethod(popen))
    return started
