"""A SIGKILLed ``graspbench run`` on a local Ray leaves no process behind.

``graspbench run --workers 2`` (the Ray executor, a local instance) is killed with SIGKILL at
seeded random moments: while Ray starts, while the library stage runs, while the evaluation runs.
Every process the run started (Ray's GCS server, raylet, agents and the trial workers) is in the
session the run is started in, and carries an environment variable this test sets on the run
(the watcher too, which has a session of its own); after each kill, none may remain after a few
seconds, and the run's Ray folder is gone. Both, because a process that sets its title (Ray's
agents) may wipe the start of its environment as ``/proc`` shows it.
"""

from __future__ import annotations

import contextlib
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
    lingered: list[tuple[int, float, list[str]]] = []  # (kill, seconds, processes left)
    waits: list[float] = []
    kills = 0
    for k in range(KILLS):
        token = f"kill-{k}-{os.getpid()}"
        env = {**os.environ, MARK: token, "TMPDIR": str(tmp)}
        proc = subprocess.Popen(
            cmd,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=env,
            start_new_session=True,  # its session: every process it starts (unless setsid)
        )
        time.sleep(rng.uniform(0.5, 6.0))
        finished = proc.poll() is not None
        kills += not finished
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        t_kill = time.monotonic()
        while _of_the_run(proc.pid, token) and time.monotonic() - t_kill < 30:
            time.sleep(0.1)
        left = _of_the_run(proc.pid, token)
        what = [_command_line(pid) for pid in left]
        for pid in left:  # do not leave them to the next test either
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        took = time.monotonic() - t_kill
        waits.append(took)
        if left or took > GRACE_S:
            lingered.append((k, round(took, 2), what))
        if finished:
            break  # the run completed before this kill: nothing more to kill
    assert not lingered, f"(kill, seconds until none left, alive at 30 s): {lingered}"
    assert kills >= KILLS // 2, f"only {kills} runs were killed before the store was complete"
    print(
        f"\n{kills} kills; every process gone within {max(waits):.2f} s (median "
        f"{sorted(waits)[len(waits) // 2]:.2f} s)"
    )
    time.sleep(1.0)
    assert not list(tmp.glob("graspbench-ray-*")), "the killed runs' Ray folders were kept"
    tmp.rmdir()


def _of_the_run(session: int, token: str) -> list[int]:
    """The live processes of the run: in its session, or marked with ``token``."""
    out = set(processes_with_token(token, variable=MARK))
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == session and fields[0] != "Z":  # zombies: gone, not reaped yet
            out.add(int(entry.name))
    return sorted(out)


def _command_line(pid: int) -> str:
    """``pid``'s command line (and its parent), for the failure message."""
    try:
        proc = Path(f"/proc/{pid}")
        cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        ppid = (proc / "stat").read_text().rsplit(")", 1)[1].split()[1]
    except OSError:
        return f"{pid}: gone"
    return f"{pid} (parent {ppid}): {cmd[:160]}"
