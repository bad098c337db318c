"""Nothing of a local Ray instance outlives the run that started it, however that run ends.

A run that starts its own Ray instance (``ray.init()`` without an address) owns a GCS server, a
raylet, its agents and the trial workers. ``ray.shutdown()`` ends them when the run ends
normally; a SIGKILLed run cannot, and Ray's processes notice their driver's death only after
seconds, some never (the raylet's agents, re-parented to init, stay). So before Ray starts,
:func:`start_reaper` launches a small watcher process (in a session of its own, so the signal
that ends the run's process group does not end it) and marks the run's environment with a token
that every Ray process inherits (:data:`TOKEN_VARIABLE`).

While the run lives, the watcher follows the run's processes: every :data:`_POLL_S` it notes
each new process that carries the token or whose parent is one it already follows. The token
alone is not enough: a Python process that sets its title (Ray's agents and workers:
``ray::DashboardAgent``) may overwrite the start of its environment block, and with it the
token, as ``/proc/PID/environ`` shows it. When the pipe from the run closes (the run exited,
whichever way), the watcher SIGKILLs every process it follows (the same process: its start time
is checked) and every marked one, until none is left, and removes the run's Ray scratch folder.
Processes are found through ``/proc`` (Linux); elsewhere the watcher only removes the folder.
"""

from __future__ import annotations

import contextlib
import os
import select
import shutil
import signal
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

__all__ = [
    "TOKEN_VARIABLE",
    "processes_with_token",
    "reaped_ray_environment",
    "start_reaper",
    "stop_reaper",
]

TOKEN_VARIABLE = "GRASPBENCH_RAY_RUN"
"""The environment variable whose value marks the processes of one run's Ray instance."""
_SETTLE_S = 10.0
"""How long the watcher keeps looking for marked processes after the run ended (s)."""
_POLL_S = 0.5
"""How often the watcher looks for the run's new processes while the run lives (s)."""
_QUIET_SCANS = 5
"""Scans in a row that find none of the run's processes before the watcher is done."""


def processes_with_token(token: str, *, variable: str = TOKEN_VARIABLE) -> list[int]:
    """Process ids whose environment holds ``variable=token`` (readable ones: this user's)."""
    marker = f"{variable}={token}".encode()
    me = os.getpid()
    out = []
    for entry in Path("/proc").iterdir() if Path("/proc").is_dir() else ():
        if not entry.name.isdigit() or int(entry.name) == me:
            continue
        try:
            env = (entry / "environ").read_bytes()
        except OSError:  # gone, or another user's
            continue
        if marker in env.split(b"\0"):
            out.append(int(entry.name))
    return out


def _stat(pid: int) -> tuple[int, int] | None:
    """``(parent pid, start time in clock ticks)`` of ``pid``, None when it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return int(fields[1]), int(fields[19])
    except (OSError, IndexError, ValueError):
        return None


class _RunProcesses:
    """The processes of one run's Ray instance, followed while they live: those marked with the
    token and, transitively, their children (pid -> start time, so a reused pid is not taken
    for one of them)."""

    def __init__(self, token: str) -> None:
        self.marker = f"{TOKEN_VARIABLE}={token}".encode()
        self.known: dict[int, int] = {}
        self._seen: set[tuple[int, int]] = set()

    def scan(self) -> None:
        """Note the run's processes that appeared since the last scan."""
        if not Path("/proc").is_dir():
            return
        new: dict[int, tuple[int, int]] = {}
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit() or int(entry.name) == os.getpid():
                continue
            pid = int(entry.name)
            st = _stat(pid)
            if st is None or (pid, st[1]) in self._seen:
                continue
            self._seen.add((pid, st[1]))
            try:
                marked = self.marker in (entry / "environ").read_bytes().split(b"\0")
            except OSError:  # gone, or another user's
                continue
            if marked:
                self.known[pid] = st[1]
            else:
                new[pid] = st
        grown = True
        while grown:  # children of followed processes (a parent may be scanned after its child)
            grown = False
            for pid, (ppid, start) in list(new.items()):
                if ppid in self.known:
                    self.known[pid] = start
                    del new[pid]
                    grown = True

    def alive(self) -> list[int]:
        """The followed processes still running (zombies count as gone); forgets the others."""
        out = []
        for pid, start in list(self.known.items()):
            st = _stat(pid)
            if st is None or st[1] != start or _is_zombie(pid):
                del self.known[pid]
            else:
                out.append(pid)
        return out


def _is_zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except (OSError, IndexError):
        return True


def start_reaper(token: str, scratch: Path | None) -> subprocess.Popen[bytes]:
    """Launch the watcher of the processes marked ``token`` (and of ``scratch``, removed at the
    end); it acts when the returned process's stdin is closed, by :func:`stop_reaper` or by the
    death of this process."""
    env = {k: v for k, v in os.environ.items() if k != TOKEN_VARIABLE}
    # the file itself, not ``-m graspbench_core.ray_reaper``: the package's imports would take
    # seconds on a loaded machine, seconds in which the run could die unwatched; isolated
    # (``-I``), so this folder's modules (statistics.py, ...) cannot shadow the standard library
    args = [sys.executable, "-I", str(Path(__file__).resolve()), token]
    if scratch is not None:
        args.append(str(scratch))
    return subprocess.Popen(
        args,
        stdin=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
        start_new_session=True,
    )


def stop_reaper(reaper: subprocess.Popen[bytes], *, timeout_s: float = _SETTLE_S + 5) -> None:
    """Let the watcher clean up now (the run is ending normally) and wait for it."""
    if reaper.stdin is not None:
        with contextlib.suppress(OSError):
            reaper.stdin.close()
    try:
        reaper.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        reaper.kill()


@contextlib.contextmanager
def reaped_ray_environment(scratch: Path | None) -> Iterator[str]:
    """For the body, this process's environment carries a fresh token (so the Ray instance
    started in the body inherits it) and a watcher reaps the marked processes when the body
    ends or this process dies."""
    token = uuid.uuid4().hex
    reaper = start_reaper(token, scratch)
    before = os.environ.get(TOKEN_VARIABLE)
    os.environ[TOKEN_VARIABLE] = token
    try:
        yield token
    finally:
        if before is None:
            os.environ.pop(TOKEN_VARIABLE, None)
        else:
            os.environ[TOKEN_VARIABLE] = before
        stop_reaper(reaper)


def _reap(procs: _RunProcesses, scratch: Path | None) -> None:
    deadline = time.monotonic() + _SETTLE_S
    quiet_scans = 0
    while time.monotonic() < deadline and quiet_scans < _QUIET_SCANS:
        procs.scan()
        pids = procs.alive()
        quiet_scans = 0 if pids else quiet_scans + 1
        for pid in pids:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)
        time.sleep(0.1)
    if scratch is not None:
        shutil.rmtree(scratch, ignore_errors=True)


def _wait_for_the_run(procs: _RunProcesses) -> None:
    """Follow the run's processes until stdin closes (the run ended or died)."""
    stdin = sys.stdin.buffer
    while True:
        procs.scan()
        try:
            ready, _, _ = select.select([stdin], [], [], _POLL_S)
            if ready and not os.read(stdin.fileno(), 4096):
                return  # EOF: the run closed the pipe or died
        except (OSError, ValueError):  # no usable stdin: nothing to wait on
            return


def main(argv: list[str]) -> int:
    """``python ray_reaper.py TOKEN [SCRATCH]``: follow the run's processes until stdin closes,
    then reap them."""
    token = argv[0]
    scratch = Path(argv[1]) if len(argv) > 1 else None
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C of the run is the run's, not ours
    procs = _RunProcesses(token)
    _wait_for_the_run(procs)
    _reap(procs, scratch)
    return 0


if __name__ == "__main__":  # pragma: no cover - the watcher process
    sys.exit(main(sys.argv[1:]))
