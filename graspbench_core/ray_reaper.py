"""Nothing of a local Ray instance outlives the run that started it, however that run ends.

A run that starts its own Ray instance (``ray.init()`` without an address) owns a GCS server, a
raylet, its agents and the trial workers. ``ray.shutdown()`` ends them when the run ends
normally; a SIGKILLed run cannot, and Ray's processes notice their driver's death only after
seconds, some never. So before Ray starts, :func:`start_reaper` launches a small watcher process
(in a session of its own, so the signal that ends the run's process group does not end it) and
marks the run's environment with a token that every Ray process inherits
(:data:`TOKEN_VARIABLE`). The watcher blocks on a pipe from the run; when the pipe closes (the run
exited, whichever way), it SIGKILLs every process whose environment carries the token, until none
is left, and removes the run's Ray scratch folder. Processes are found through ``/proc`` (Linux);
elsewhere the watcher only removes the folder.
"""

from __future__ import annotations

import contextlib
import os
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


def start_reaper(token: str, scratch: Path | None) -> subprocess.Popen[bytes]:
    """Launch the watcher of the processes marked ``token`` (and of ``scratch``, removed at the
    end); it acts when the returned process's stdin is closed, by :func:`stop_reaper` or by the
    death of this process."""
    env = {k: v for k, v in os.environ.items() if k != TOKEN_VARIABLE}
    args = [sys.executable, "-m", "graspbench_core.ray_reaper", token]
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


def _reap(token: str, scratch: Path | None) -> None:
    deadline = time.monotonic() + _SETTLE_S
    quiet_scans = 0
    while time.monotonic() < deadline and quiet_scans < 3:
        pids = processes_with_token(token)
        quiet_scans = 0 if pids else quiet_scans + 1
        for pid in pids:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)
        time.sleep(0.1)
    if scratch is not None:
        shutil.rmtree(scratch, ignore_errors=True)


def main(argv: list[str]) -> int:
    """``python -m graspbench_core.ray_reaper TOKEN [SCRATCH]``: wait for stdin to close, then
    reap."""
    token = argv[0]
    scratch = Path(argv[1]) if len(argv) > 1 else None
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C of the run is the run's, not ours
    with contextlib.suppress(OSError):
        sys.stdin.buffer.read()  # returns at EOF: the run closed the pipe or died
    _reap(token, scratch)
    return 0


if __name__ == "__main__":  # pragma: no cover - the watcher process
    sys.exit(main(sys.argv[1:]))
