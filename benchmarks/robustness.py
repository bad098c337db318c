"""Robustness of every reader a user can feed: many random byte flips, byte edits and
truncations of real files; prints per reader the cases, the results, the clean errors (one of
the project's error types, naming the file), the unclear errors (clean type, no file named) and
the tracebacks; target: 0 tracebacks and 0 unclear errors.

Run: ``.venv/bin/python benchmarks/robustness.py [--cases 200] [--seed 0]``. The readers and
their real seed files (YCB-V slice, GDRNPP results, franka URDF, an experiment TOML, a candidate
set and a small results store built once) are ``tests/fuzz_targets.py``, shared with the
hypothesis suite ``tests/test_fuzz.py``.
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.fuzz_targets import CLEAN_ERRORS, TARGETS, mutate, names_the_file  # noqa: E402

SLOW = {"model.ply": 0.25, "model.urdf": 0.25, "experiment.toml": 0.5}
"""Share of ``--cases`` for the slower readers."""


def _case(rng: np.random.Generator, size: int) -> tuple[list[tuple[int, int]], int | None]:
    kind = rng.integers(3)
    if kind == 0:  # one bit flipped: the classic damaged file
        return [(int(rng.integers(size)), -1)], None
    if kind == 1:  # a few bytes overwritten
        n = int(rng.integers(1, 5))
        return [(int(rng.integers(size)), int(rng.integers(256))) for _ in range(n)], None
    return [], int(rng.integers(size))  # cut off (a full disk, a killed writer)


def main() -> int:
    """Fuzz every reader; print the counts; exit 1 on any traceback or unclear error."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=200, help="cases per reader (200)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    logging.disable(logging.WARNING)  # readers log skipped lines; the counts are the output
    warnings.simplefilter("ignore")
    rng = np.random.default_rng(args.seed)
    totals = dict(cases=0, ok=0, clean=0, unclear=0, traceback=0)
    print(f"{'reader':<20}{'cases':>7}{'read':>7}{'clean':>7}{'unclear':>9}{'traceback':>11}  s")
    with tempfile.TemporaryDirectory(prefix="gbfuzz-") as tmp:
        scratch = Path(tmp)
        for target in TARGETS:
            folder = scratch / target.name.replace(".", "_")
            folder.mkdir()
            path = target.seed(folder)
            original = path.read_bytes()
            target.read(path)
            counts = dict(cases=0, ok=0, clean=0, unclear=0, traceback=0)
            examples: list[str] = []
            t0 = time.perf_counter()
            for _ in range(max(1, int(args.cases * SLOW.get(target.name, 1.0)))):
                edits, cut = _case(rng, len(original))
                if edits and edits[0][1] == -1:  # flip one bit of the byte
                    pos = edits[0][0]
                    edits = [(pos, original[pos] ^ (1 << int(rng.integers(8))))]
                path.write_bytes(mutate(original, edits, cut))
                counts["cases"] += 1
                try:
                    target.read(path)
                    counts["ok"] += 1
                except CLEAN_ERRORS as exc:
                    key = "clean" if names_the_file(exc, path) else "unclear"
                    counts[key] += 1
                    if key == "unclear" and len(examples) < 3:
                        examples.append(f"{type(exc).__name__}: {exc}"[:160])
                except Exception as exc:
                    counts["traceback"] += 1
                    if len(examples) < 3:
                        examples.append(f"{type(exc).__name__}: {exc}"[:160])
            dt = time.perf_counter() - t0
            print(
                f"{target.name:<20}{counts['cases']:>7}{counts['ok']:>7}{counts['clean']:>7}"
                f"{counts['unclear']:>9}{counts['traceback']:>11}  {dt:.1f}"
            )
            for e in examples:
                print(f"    {e}")
            for k in totals:
                totals[k] += counts[k]
    print(
        f"{'all':<20}{totals['cases']:>7}{totals['ok']:>7}{totals['clean']:>7}"
        f"{totals['unclear']:>9}{totals['traceback']:>11}"
    )
    print(f"tracebacks: {totals['traceback']} (target 0); unclear errors: {totals['unclear']}")
    return 1 if totals["traceback"] or totals["unclear"] else 0


if __name__ == "__main__":
    sys.exit(main())
