"""Executors: same results serially, in a process pool and on Ray; failures and worker deaths."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import pytest

from graspbench_core.executors import run_tasks

from .executor_tasks import pid_of_worker, record_spawned_workers, square_or_fail

pytestmark = pytest.mark.slow  # worker processes and local Ray: not in the fast tier

ITEMS = [0, 1, 2, 3, 4, 6, 7]


def _by_item(outcomes):
    return {o.item: o for o in outcomes}


@pytest.mark.parametrize("executor", ["serial", "process"])
def test_results_and_task_errors(executor: str) -> None:
    out = _by_item(run_tasks(square_or_fail, ITEMS, executor=executor, workers=2))
    assert sorted(out) == ITEMS
    assert {k: o.result for k, o in out.items() if k != 3} == {k: k * k for k in ITEMS if k != 3}
    assert out[3].result is None and "three is not allowed" in out[3].error
    assert all(o.error is None for k, o in out.items() if k != 3)


def test_process_worker_death_is_retried_once_and_blamed_alone() -> None:
    items = [*ITEMS, 5]
    out = _by_item(run_tasks(square_or_fail, items, executor="process", workers=2))
    assert sorted(out) == sorted(items)
    assert out[5].result is None and "worker process died" in out[5].error
    assert out[5].attempts == 2
    # Innocent tasks that ran beside the crashing one were re-run and succeeded.
    for k in ITEMS:
        if k != 3:
            assert out[k].result == k * k, out[k]


def test_process_workers_are_long_lived() -> None:
    out = list(run_tasks(pid_of_worker, range(20), executor="process", workers=2))
    pids = {o.result[1] for o in out}
    assert len(out) == 20 and 1 <= len(pids) <= 2


def test_ray_local_matches_serial(monkeypatch) -> None:
    pytest.importorskip("ray")
    # Ray's socket paths must stay under 107 bytes: a short folder, removed afterwards.
    ray_dir = Path(tempfile.mkdtemp(prefix="gbray-", dir="/tmp"))
    tests_dir = str(Path(__file__).resolve().parent.parent)
    monkeypatch.setenv("PYTHONPATH", tests_dir)
    items = [*ITEMS, 5]
    ray_out = _by_item(
        run_tasks(square_or_fail, items, executor="ray", workers=2, temp_dir=ray_dir)
    )
    shutil.rmtree(ray_dir, ignore_errors=True)
    serial = _by_item(run_tasks(square_or_fail, ITEMS, executor="serial"))
    assert {k: o.result for k, o in ray_out.items() if k != 5} == {
        k: o.result for k, o in serial.items()
    }
    assert "three is not allowed" in ray_out[3].error
    assert ray_out[5].result is None and "died" in ray_out[5].error


def test_unknown_executor() -> None:
    with pytest.raises(ValueError, match="unknown executor 'dask'"):
        run_tasks(square_or_fail, [1], executor="dask")  # type: ignore[arg-type]


# ----------------------------------------------------------------- resources


def test_worker_count_is_capped_by_the_work_and_the_machine(monkeypatch) -> None:
    from graspbench_core import resources
    from graspbench_core.tolerances import tol

    cpus = resources.usable_cpus()
    assert resources.worker_count(100_000, n_tasks=10_000) <= cpus
    assert resources.worker_count(100_000, n_tasks=1) == 1
    assert resources.worker_count(None, n_tasks=10_000) == min(
        cpus, resources.worker_count(10_000, n_tasks=10_000)
    )
    assert resources.worker_count(3, n_tasks=0) == 0
    # memory: room for exactly two workers of the budget
    monkeypatch.setattr(resources, "usable_cpus", lambda: 64)
    monkeypatch.setattr(
        resources, "available_memory_bytes", lambda: int(2.5 * tol.worker_memory_mb * 2**20)
    )
    assert resources.worker_count(100_000, n_tasks=100) == 2
    monkeypatch.setattr(resources, "available_memory_bytes", lambda: 0)
    assert resources.worker_count(8, n_tasks=100) == 1  # never below one for work to do


def test_a_huge_worker_request_starts_at_most_one_worker_per_cpu(monkeypatch) -> None:
    from graspbench_core import resources
    from graspbench_core.executors import process_session

    started = record_spawned_workers(monkeypatch)
    with process_session(workers=100_000, warm_up=int):
        out = list(run_tasks(pid_of_worker, range(6), executor="process", workers=100_000))
    assert len(out) == 6
    assert 1 <= len(started) <= min(6, resources.usable_cpus())


def test_no_pool_for_zero_tasks(monkeypatch) -> None:
    from graspbench_core.executors import process_session

    started = record_spawned_workers(monkeypatch)
    with process_session(workers=3, warm_up=int, tasks=0):
        assert list(run_tasks(pid_of_worker, [], executor="process", workers=3)) == []
    assert started == []


# ----------------------------------------------------- orphaned workers

_ORPHAN_SCRIPT = """
import multiprocessing.resource_tracker as rt, sys, time
sys.path.insert(0, {root!r})
from graspbench_core.executors import process_session, run_tasks
from tests.executor_tasks import pid_of_worker
with process_session(workers=2):
    pids = {{o.result[1] for o in run_tasks(pid_of_worker, range(8), executor="process")}}
    print(" ".join(map(str, sorted(pids))), rt._resource_tracker._pid, flush=True)
    time.sleep(600)
"""


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False
    return "\nState:\tZ" not in state  # a zombie has exited (pid 1 may not reap it)


def test_workers_exit_when_the_parent_is_killed() -> None:
    import os
    import signal
    import subprocess
    import sys
    import time

    from graspbench_core.tolerances import tol

    root = str(Path(__file__).resolve().parents[1])
    proc = subprocess.Popen(
        [sys.executable, "-c", _ORPHAN_SCRIPT.format(root=root)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline().split()
        assert line, "the script printed no worker pids"
        pids = [int(p) for p in line if p != "None"]
        assert len(pids) >= 1 and all(_alive(p) for p in pids)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    deadline = time.monotonic() + 3 * tol.parent_watch_interval_s + 5
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.1)
    left = [p for p in pids if _alive(p)]
    for p in left:  # do not leave them behind when the test fails
        os.kill(p, signal.SIGKILL)
    assert left == [], f"processes {left} outlived their parent"


_RAY_ORPHAN_SCRIPT = """
import os, sys, time
sys.path.insert(0, {root!r})
import ray
from graspbench_core.executors import ray_session, run_tasks
from tests.executor_tasks import pid_of_worker
from pathlib import Path
with ray_session(workers=2, temp_dir=Path({tmp!r})):
    pids = {{o.result[1] for o in run_tasks(pid_of_worker, range(4), executor="ray")}}
    node = ray._private.worker._global_node
    pids |= {{p.process.pid for infos in node.all_processes.values() for p in infos}}
    print(" ".join(map(str, sorted(pids))), flush=True)
    time.sleep(600)
"""


def test_local_ray_processes_exit_when_the_driver_is_killed(tmp_path: Path) -> None:
    """The Ray executor's side of orphaned workers: Ray's own fate sharing ends a local instance."""
    pytest.importorskip("ray")
    import os
    import signal
    import subprocess
    import sys
    import time

    root = str(Path(__file__).resolve().parents[1])
    ray_dir = tempfile.mkdtemp(prefix="gbray-", dir="/tmp")
    proc = subprocess.Popen(
        [sys.executable, "-c", _RAY_ORPHAN_SCRIPT.format(root=root, tmp=ray_dir)],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        pids = [int(p) for p in proc.stdout.readline().split()]
        assert len(pids) >= 3 and all(_alive(p) for p in pids)  # workers, raylet, GCS ...
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.2)
    left = [p for p in pids if _alive(p)]
    for p in left:
        os.kill(p, signal.SIGKILL)
    shutil.rmtree(ray_dir, ignore_errors=True)
    assert left == [], f"Ray processes {left} outlived their driver"
