"""``graspbench status``: progress of a results store per task kind and per stage."""

from __future__ import annotations

import argparse
import json
from collections.abc import Hashable
from dataclasses import asdict
from pathlib import Path
from typing import Any


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``status`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "status",
        help="print the progress of a results store",
        description=(
            "Print tasks done / failed (/ planned) per task kind, rows and outcome counts per "
            "stage, and the latest failed tasks of a results store."
        ),
    )
    p.add_argument("store", type=Path, metavar="STORE", help="results store folder")
    p.add_argument("--json", action="store_true", help="print machine-readable JSON instead")
    p.add_argument(
        "--failures", type=int, default=10, metavar="N", help="show the last N failed tasks (10)"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print the store's progress."""
    from ..store import ResultsStore
    from ..vocabulary import OUTCOMES

    store = ResultsStore.open(args.store)
    prog = store.progress()
    failures = store.failures()
    if args.json:
        out = asdict(prog)
        out["config_hashes"] = list(store.config_hashes)
        out["failures"] = {t: asdict(f) for t, f in failures.items()}
        counts, ci, ci_robust = _s_est_tables(store)
        out["instances"] = counts.to_dict("records")
        out["s_est"] = ci.to_dict("records")
        out["s_est_robust"] = ci_robust.to_dict("records")
        out["gripper_choice"] = store.planned_gripper_choice()
        print(json.dumps(out, indent=2, sort_keys=True, default=_json_scalar))
        return 0
    meta = store.metadata
    print(f"results store {store.root}")
    print(f"  config hash {', '.join(store.config_hashes)}; created {meta.get('created_utc', '?')}")
    kinds = sorted(set(prog.tasks_done) | set(prog.tasks_failed) | set(prog.tasks_planned or {}))
    print()
    print(f"{'tasks':<10}{'done':>10}{'failed':>10}{'planned':>10}{'left':>10}")
    for kind in kinds or ["(none)"]:
        done = prog.tasks_done.get(kind, 0)
        failed = prog.tasks_failed.get(kind, 0)
        if prog.tasks_planned is not None:
            planned = prog.tasks_planned.get(kind, 0)
            left = f"{planned - done:>10,}"
            planned_s = f"{planned:>10,}"
        else:
            planned_s = left = f"{'-':>10}"
        print(f"{kind:<10}{done:>10,}{failed:>10,}{planned_s}{left}")
    print()
    print(f"{'stage':<10}{'rows':>12}" + "".join(f"{o:>12}" for o in OUTCOMES))
    for s in prog.stages:
        counts = "".join(f"{s.outcome_counts[o]:>12,}" for o in OUTCOMES)
        print(f"{s.stage:<10}{s.n_rows:>12,}{counts}")
    print(f"{'total':<10}{prog.n_rows:>12,}")
    choice = store.planned_gripper_choice()
    if choice:
        print()
        print("evaluated with the best gripper of each object's library:")
        for c in choice:
            tie = f", tied with {c['tied_with']}" if c.get("tied_with") else ""
            print(
                f"  obj {c['obj_id']} ({c['mesh_source']}): {c['gripper']} "
                f"(S_gen {float(c['s_gen']):.3f}; {c['why']}{tie})"
            )
    rate = store.recent_task_rate(window_s=600.0)
    if rate > 0:
        line = f"recent rate: {rate * 60:.1f} tasks/min (last 10 min)"
        if prog.tasks_planned is not None:
            left = sum(prog.tasks_planned.values()) - sum(prog.tasks_done.values())
            if left > 0:
                line += f"; {left:,} tasks left, ETA {left / rate / 60:.0f} min at this rate"
        print(line)
    _print_s_est(store)
    if failures:
        print()
        print(
            f"{len(failures)} failed task(s) not done; latest {min(args.failures, len(failures))}:"
        )
        latest = sorted(failures.values(), key=lambda f: f.time_utc)[-args.failures :]
        for f in latest:
            print(f"  {f.task_id}  ({f.attempts} attempt(s), {f.time_utc}): {f.error}")
    return 0


def _json_scalar(v):
    return v.item() if hasattr(v, "item") else str(v)


def _s_est_tables(store):
    """The instance counts and the S_est intervals per (estimator, condition[, gripper]): on
    every library grasp (the paper's S_est) and on the robust ones (knife edges left out)."""
    import pandas as pd

    from ..metrics import s_est_table
    from ..statistics import instance_count_table, s_est_ci_table

    rows = store.read(where={"stage": ["gt", "est"]}, categorical=False)
    s_est = s_est_table(rows)
    counts = instance_count_table(s_est, store.planned_instances())

    def intervals(table):
        return pd.concat(
            [
                s_est_ci_table(table, by=("estimator", "condition")).assign(gripper="all"),
                s_est_ci_table(table, by=("estimator", "condition", "gripper")),
            ],
            ignore_index=True,
        )

    return counts, intervals(s_est), intervals(s_est_table(rows, robust_only=True))


def _print_s_est(store) -> None:
    """Per estimator: instances, detected, missed, empty G_gt, and S_est with its interval, on
    all library grasps and on the robust ones."""
    counts, table, robust = _s_est_tables(store)
    if counts.empty:
        return
    # the rows are namedtuples of each table's columns, a type the pandas stubs cannot name
    ci: dict[tuple[Hashable, ...], Any] = {
        (r.estimator, r.condition, r.gripper): r for r in table.itertuples(index=False)
    }
    ci_r: dict[tuple[Hashable, ...], Any] = {
        (r.estimator, r.condition, r.gripper): r for r in robust.itertuples(index=False)
    }
    print()
    print("S_est per estimator (mean over instances and grippers; 95 % bootstrap interval over")
    print("instances; missed instances count as 0 under missing=fail, empty G_gt is left out);")
    print("'robust': over the library grasps whose outcome survived the knife-edge check only:")
    w = max(12, *(len(str(e)) for e in counts["estimator"])) + 2
    head = f"{'estimator':<{w}}{'condition':<14}{'gripper':<16}{'instances':>10}{'detected':>10}"
    print(
        head + f"{'missed':>14}{'empty G_gt':>12}{'in S_est':>10}  {'S_est [95 % CI]':<20}"
        "  S_est robust [95 % CI]"
    )
    for (est, cond), grp in counts.groupby(["estimator", "condition"], sort=True):
        first: Any = next(grp.itertuples(index=False))
        for r in grp.itertuples(index=False):
            key = (est, cond, r.gripper)
            print(_s_est_line(r, ci.get(key), ci_r.get(key), w))
        if len(grp) > 1:
            overall = ci.get((est, cond, "all"))
            total = first._replace(  # empty G_gt: the (instance, gripper) pairs add up
                gripper="all",
                n_empty_G_gt=f"{int(grp['n_empty_G_gt'].sum())} pairs",
                n_in_s_est=0 if overall is None else int(overall.n_instances),
            )
            key = (est, cond, "all")
            print(_s_est_line(total, ci.get(key), ci_r.get(key), w))


def _ci_text(ci) -> str:
    return "-" if ci is None else f"{ci.mean_s_est:.2f} [{ci.ci_low:.2f}, {ci.ci_high:.2f}]"


def _s_est_line(r, ci, ci_robust, w: int) -> str:
    missed = f"{r.n_missed} ({r.missing})"
    return (
        f"{r.estimator:<{w}}{r.condition:<14}{r.gripper:<16}{r.n_instances:>10}{r.n_detected:>10}"
        f"{missed:>14}{r.n_empty_G_gt:>12}{r.n_in_s_est:>10}  {_ci_text(ci):<20}"
        f"  {_ci_text(ci_robust)}"
    )
