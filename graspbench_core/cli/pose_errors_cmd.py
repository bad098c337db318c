"""``graspbench pose-errors``: BOP pose errors of a results CSV against a dataset's GT."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from .common import check_output_file


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "pose-errors",
        help="BOP pose errors (te, re, ADD, ADI, MSSD, MSPD) of a results CSV, per GT instance",
        description="Match the estimates of a BOP results CSV to the GT instances of a dataset "
        "split and write one row per GT instance (missed instances included, matched=False).",
    )
    p.add_argument("--dataset", required=True, type=Path, help="BOP dataset folder (has models/)")
    p.add_argument("--results", required=True, type=Path, help="BOP results CSV")
    p.add_argument("--split", default="test", help="split folder (default: test)")
    p.add_argument("--out", required=True, type=Path, help="output table: .csv or .parquet")
    p.add_argument(
        "--orthonormalize",
        action="store_true",
        help="replace a results rotation that is not orthonormal by the nearest rotation "
        "instead of refusing the file",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..atomic import atomic_write
    from ..bop import (
        BopDataset,
        distance_problems,
        match_estimates,
        parse_results_name,
        read_results,
    )
    from ..pose_errors import ERROR_COLUMNS, pose_error_table

    suffix = args.out.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise ValueError(f"--out {args.out}: expected a .csv or .parquet file name")
    check_output_file(args.out, option="--out", inputs={"--results": args.results})
    try:
        _, dataset_name, split = parse_results_name(args.results)
        if split != args.split:
            print(
                f"note: {args.results.name} names split {split!r}, evaluating --split {args.split}"
            )
        if dataset_name != args.dataset.resolve().name:
            print(
                f"note: {args.results.name} names dataset {dataset_name!r}, "
                f"the dataset folder is {args.dataset.resolve().name!r}"
            )
    except ValueError as exc:
        print(f"note: {exc}")
    t0 = time.perf_counter()
    # cheap: fail on a bad file before the heavy work
    estimates = read_results(args.results, orthonormalize=args.orthonormalize)
    dataset = BopDataset(args.dataset, split=args.split)
    instances = dataset.instances()
    print(
        f"{len(instances)} GT instances in {args.dataset}/{args.split}, "
        f"{len(estimates)} estimates in {args.results}"
    )
    matches = match_estimates(instances, estimates)
    problems = distance_problems(matches, source=args.results)
    if problems:
        more = f" (and {len(problems) - 1} more rows)" if len(problems) > 1 else ""
        raise ValueError(problems[0] + more)
    table = pose_error_table(dataset, matches)
    if suffix == ".csv":
        atomic_write(args.out, lambda fh: fh.write(table.to_csv(index=False).encode("utf-8")))
    else:  # a reader (or a full disk) never sees a half-written table in place of the last
        atomic_write(args.out, lambda fh: table.to_parquet(fh, index=False))
    matched = table[table["matched"]]
    print(
        f"matched {len(matched)} / {len(table)} instances "
        f"({len(table) - len(matched)} missed) in {time.perf_counter() - t0:.2f} s"
    )
    if len(matched):
        medians = ", ".join(f"{c} {np.median(matched[c]):.2f}" for c in ERROR_COLUMNS)
        print(f"medians: {medians}  (mm; re in deg, mspd in px)")
    print(f"wrote {args.out}")
    return 0
