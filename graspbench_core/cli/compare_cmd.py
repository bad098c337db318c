"""``graspbench compare``: the paired S_est difference of two estimators in a results store."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``compare`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "compare",
        help="compare the S_est of two estimators, paired on the instances both saw",
        description=(
            "Print S_est(A) - S_est(B) on the instances both estimators were run on (S_est "
            "averaged over the grippers per instance), with its paired bootstrap interval, "
            "e.g. 'A - B = +0.16 [0.09, 0.23] on 36 instances'."
        ),
    )
    p.add_argument("store", type=Path, metavar="STORE", help="results store folder")
    p.add_argument("--a", required=True, metavar="NAME", help="first estimator")
    p.add_argument("--b", required=True, metavar="NAME", help="second estimator")
    p.add_argument(
        "--condition",
        choices=("gt->gt", "gt->recon", "recon->recon"),
        default=None,
        help="condition (default: the first both were run under)",
    )
    p.add_argument("--level", type=float, default=0.95, help="interval level (0.95)")
    p.add_argument("--seed", type=int, default=0, help="bootstrap seed (0)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print the one-line comparison."""
    from ..metrics import s_est_table
    from ..statistics import paired_comparison
    from ..store import ResultsStore

    store = ResultsStore.open(args.store, read_only=True)
    rows = store.read(where={"stage": ["gt", "est"]}, categorical=False)
    if rows.empty:
        raise ValueError(f"results store {args.store}: no evaluation rows (gt / est) to compare")
    cmp = paired_comparison(
        s_est_table(rows), args.a, args.b, condition=args.condition, level=args.level,
        seed=args.seed,
    )  # fmt: skip
    print(cmp.line())
    return 0
