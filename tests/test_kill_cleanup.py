"""A SIGKILLed ``graspbench run`` on a local Ray leaves no process behind.

``graspbench run --workers 2`` (the Ray executor, a local instance) is killed with SIGKILL at
seeded random moments: while Ray starts, while the library stage runs, while the evaluation runs.
Every process the run started (Ray's GCS server, raylet, agents and the trial workers) carries an
environment variable this test sets on the run; after each kill, none may remain after a few
seconds, and the run's Ray folder is gone.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from graspbench_core.ray_reaper import processes_with_token

from .conftest import experiment_toml

pytestmark = pytest.mark.slow  # twenty killed Ray runs

KILLS = 20
GRACE_S = 5.0
"""Longest a process of a killed run may stay alive (s)."""
MARK = "GRASPBENCH_TEST_KILLED_RUN"


def test_twenty_kills_at_random_moments_leave_no_process_behind(
    tmp_path: Path, shared_data: Path
) -> None:
    pytest.importorskip("ray")
    cfg = experiment_toml(
        tmp_path / "exp.toml",
        store=tmp_path / "store",
        objects=(2, 5, 6),
        grippers=("franka", "robotiq_2f_85"),
        n_candidates=60,
    )
    cmd = [sys.executable, "-m", "graspbench_core.cli", "run", str(cfg), "--workers", "2"]
    rng = random.Random(7)
    tmp = Path(tempfile.mkdtemp(prefix="gbkill-", dir="/tmp"))  # short: Ray's socket paths
    lingered: list[tuple[int, float, int]] = []  # (kill, seconds, processes)
    waits: list[float] = []
    kills = 0
    for k in range(KILLS):
        token = f"kill-{k}-{os.getpid()}"
        env = {**os.environ, MARK: token, "TMPDIR": str(tmp)}
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        time.sleep(rng.uniform(0.5, 6.0))
        finished = proc.poll() is not None
        kills += not finished
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        t_kill = time.monotonic()
        while processes_with_token(token, variable=MARK) and time.monotonic() - t_kill < 30:
            time.sleep(0.1)
        left = processes_with_token(token, variable=MARK)
        for pid in left:  # do not leave them to the next test either
            os.kill(pid, signal.SIGKILL)
        took = time.monotonic() - t_kill
        waits.append(took)
        if left or took > GRACE_S:
            lingered.append((k, took, len(left)))
        if finished:
            break  # the run completed before this kill: nothing more to kill
    assert not lingered, f"(kill, seconds until none left, still alive at 30 s): {lingered}"
    assert kills >= KILLS // 2, f"only {kills} runs were killed before the store was complete"
    print(
        f"\n{kills} kills; every process gone within {max(waits):.2f} s (median "
        f"{sorted(waits)[len(waits) // 2]:.2f} s)"
    )
    time.sleep(1.0)
    assert not list(tmp.glob("graspbench-ray-*")), "the killed runs' Ray folders were kept"
    tmp.rmdir()
