"""Benchmark: full demo dataset generation (target: under 60 s on one core) and cache reuse.

Run as ``.venv/bin/python benchmarks/demo_generation.py``. Prints wall time, this process's CPU
time (the shared machine inflates wall time; CPU time is what one free core would take), the
per-stage breakdown, the dataset size, and the ratios against the 60 s target; then the reuse
of the existing dataset in-process and by the CLI in a fresh process (``graspbench data
make-demo --out``, interpreter start-up included; target: well under 1.5 s).
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from graspbench_core.demo.make import make_demo

TARGET_S = 60.0
CLI_REUSE_TARGET_S = 1.5


def main() -> None:
    """Generate the full demo twice into a temporary folder (the second call must reuse it)."""
    stages: list[str] = []

    class _Grab(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            stages.append(record.getMessage())

    log = logging.getLogger("graspbench_core.demo")
    log.setLevel(logging.INFO)
    log.addHandler(_Grab())
    load_before = os.getloadavg()[0]  # before generating: what the other users were doing
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "demo"
        w0, c0 = time.perf_counter(), time.process_time()
        first = make_demo(root, seed=0)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        size = sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
        w1 = time.perf_counter()
        second = make_demo(root, seed=0)
        reuse = time.perf_counter() - w1
        cli = [
            sys.executable,
            "-c",
            "from graspbench_core.cli import main; raise SystemExit(main())",
        ]
        cli += ["data", "make-demo", "--out", str(root)]
        cli_s = []
        for _ in range(3):
            w2 = time.perf_counter()
            run = subprocess.run(cli, capture_output=True, text=True, check=True)
            cli_s.append(time.perf_counter() - w2)
        cli_reused = "demo dataset reused" in run.stdout
    print(f"load average before: {load_before:.2f}, after: {os.getloadavg()[0]:.2f} ", end="")
    print("(2 shared cores: wall time is noisy)")
    print(f"generation: wall {wall:.1f} s, CPU {cpu:.1f} s, dataset {size / 1e6:.1f} MB")
    for s in stages:
        print(f"  {s}")
    print(f"ratio to the {TARGET_S:.0f} s target: wall {wall / TARGET_S:.2f}, ", end="")
    print(f"CPU {cpu / TARGET_S:.2f}")
    print(f"second call: reused={second.reused} in {reuse * 1000:.1f} ms ", end="")
    print(f"(first reused={first.reused})")
    best = min(cli_s)
    print(
        f"CLI make-demo on the existing dataset: reused={cli_reused}, best of 3 {best:.2f} s ",
        end="",
    )
    print(
        f"(all: {', '.join(f'{x:.2f}' for x in cli_s)}), ratio to {CLI_REUSE_TARGET_S} s: ", end=""
    )
    print(f"{best / CLI_REUSE_TARGET_S:.2f}")


if __name__ == "__main__":
    main()
