"""Time to build every report figure from a results store of ~1 million SYNTHETIC rows.

Target: under 10 s for reading the store and building every figure and table.
The rows are synthetic test input (``graspbench_core.synthetic_rows``), not simulated results.
The store has one file per task as the runner writes it (~2,100 tasks), then is compacted
(``ResultsStore.compact``); both read times are reported, the target is checked on the compacted
store (what a finished run leaves).
Run: ``.venv/bin/python benchmarks/figures.py [--candidates 540] [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from graspbench_core.figures import all_figures
from graspbench_core.grippers import GRIPPER_NAMES
from graspbench_core.store import ResultsStore
from graspbench_core.synthetic_rows import synthetic_rows

TARGET_S = 10.0


def build_store(path: Path, *, n_candidates: int) -> int:
    rows = synthetic_rows(
        seed=0,
        obj_ids=tuple(range(1, 22)),
        grippers=GRIPPER_NAMES,
        recon_methods=("instant_ngp", "neuralangelo"),
        estimators=(("gdrnpp", "gt"), ("zs6d", "gt"), ("foundationpose", "instant_ngp")),
        n_candidates=n_candidates,
        instances_per_obj=2,
    )
    store = ResultsStore.open(path, config_hash="synthetic-benchmark")
    for task_id, part in rows.groupby("task_id", sort=False):
        store.write_task(str(task_id), part)
    return len(rows)


def main() -> None:
    """Build the store once, then time read + every figure (best of --repeat runs)."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--candidates", type=int, default=540, help="library candidates per task")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--keep", type=Path, help="build / reuse the store in this folder")
    args = parser.parse_args()
    tmp = None
    if args.keep is not None and (args.keep / "store.json").is_file():
        path = args.keep
        print(f"reusing store {path}")
    else:
        path = args.keep or Path(tempfile.mkdtemp(prefix="graspbench-figbench-")) / "store"
        tmp = None if args.keep else path.parent
        t0 = time.perf_counter()
        n = build_store(path, n_candidates=args.candidates)
        print(f"built synthetic store: {n:,} rows in {time.perf_counter() - t0:.1f} s ({path})")
    try:
        store = ResultsStore.open(path, config_hash="synthetic-benchmark")
        n_loose = len(list(store.tasks_dir.glob("t_*.parquet")))
        if n_loose:
            t0 = time.perf_counter()
            n_loose_rows = len(store.read())
            t_loose = time.perf_counter() - t0
            print(f"read of {n_loose:,} loose task files ({n_loose_rows:,} rows): {t_loose:.2f} s")
            t0 = time.perf_counter()
            merged = store.compact()
            print(f"compact: {merged:,} task files in {time.perf_counter() - t0:.1f} s")
        best = None
        for i in range(args.repeat):
            t0 = time.perf_counter()
            df = store.read()
            t_read = time.perf_counter() - t0
            results = all_figures(df)
            t_total = time.perf_counter() - t0
            n_traces = sum(len(r.figure.data) for r in results)
            print(
                f"run {i + 1}: {len(df):,} rows, read {t_read:.2f} s, {len(results)} figures "
                f"({n_traces} traces) in {t_total - t_read:.2f} s, total {t_total:.2f} s"
            )
            best = t_total if best is None else min(best, t_total)
        assert best is not None
        print(
            f"best total (read compacted store + all figures): {best:.2f} s; target "
            f"{TARGET_S:.0f} s; ratio to target {best / TARGET_S:.2f} "
            f"({'PASS' if best < TARGET_S else 'FAIL'})"
        )
        print("(2 shared cores, other jobs running: timings are noisy)")
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
