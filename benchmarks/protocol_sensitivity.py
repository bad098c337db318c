"""Benchmark: what each protocol choice does to S_gen and S_est, on the real slice.

Runs the real YCB-V slice in ``../shared/data`` (GDRNPP and ZS6D estimates, objects 2 cracker
box, 4 tomato soup can, 6 tuna fish can, franka and robotiq_2f_85, 100 candidates) once with the
defaults (the paper's definitions) and once per alternative, each into its own store:

==================  ======================================  ===================================
variant             config                                  default it is compared with
==================  ======================================  ===================================
collision_free      ``[sampling] collision_free = true``    candidates not collision-filtered
held_still          ``[trial] success_rule = "held_still"`` success = still held after the lift
opening_full        ``[trial] opening = "full"``            open to the grasp width + 1 cm
ycb_mass            ``[trial] object_mass = "ycb"``         uniform 0.2 kg
missing_skip        ``[evaluation] missing = "skip"``       a missed instance counts as S_est 0
published_code      ``[trial] protocol = "published_code"`` the paper's trial (approach, 2
                                                            fingers, 0.15 m lift, 0.5 s hold)
published_sweep     ... and ``opening = "published_sweep"`` ... (what its headless sweep opens)
==================  ======================================  ===================================

``missing_skip`` is read from the default store (skip only leaves out the tasks of missed
instances; every other trial is the same deterministic trial), the others are simulated.

Printed per variant: mean S_gen over the (object, gripper) pairs with a 95 % bootstrap interval
that resamples objects, and per estimator the mean S_est with its interval (resampling
instances) and the paired difference to the default on the instances both have.

Run: ``.venv/bin/python benchmarks/protocol_sensitivity.py [--candidates 100] [--workers 2]``
(about 15 minutes on 2 cores; ``--variants held_still`` for one).
"""

from __future__ import annotations

import argparse
import logging
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from ycbv_slice import DATA, write_slice_config

from graspbench_core.config import load_config
from graspbench_core.metrics import s_est_table, s_gen_table
from graspbench_core.runner import run_experiment
from graspbench_core.statistics import bootstrap_mean_ci, paired_comparison, s_est_ci_table
from graspbench_core.store import ResultsStore

VARIANTS: dict[str, tuple[str, str]] = {
    "default": ("", "the paper's definitions (graspbench's defaults)"),
    "collision_free": ("[sampling]\ncollision_free = true\n", "collision-free candidates"),
    "held_still": ('[trial]\nsuccess_rule = "held_still"\n', "success = held still (20 mm/deg)"),
    "opening_full": ('[trial]\nopening = "full"\n', "jaws fully open before the approach"),
    "ycb_mass": ('[trial]\nobject_mass = "ycb"\n', "measured YCB masses"),
    "missing_skip": ('[evaluation]\nmissing = "skip"\n', "missed instances left out"),
    "published_code": (
        '[trial]\nprotocol = "published_code"\n',
        "the published code's trial and settings (spawn at the grasp, 1 finger, 0.1 m lift)",
    ),
    "published_sweep": (
        '[trial]\nprotocol = "published_code"\nopening = "published_sweep"\n',
        "... opening 0.8 of the range, as its headless sweep does",
    ),
}
DERIVED = {"missing_skip"}
"""Variants computed from the default store's rows instead of simulated."""


def _config(folder: Path, name: str, *, objects: list[int], grippers: list[str], n: int) -> Path:
    extra = VARIANTS[name][0]
    sampling_extra = ""
    if extra.startswith("[sampling]"):
        sampling_extra, extra = extra.split("\n", 1)[1], ""
    return write_slice_config(
        folder / f"{name}.toml",
        objects=objects,
        grippers=grippers,
        n_candidates=n,
        store=folder / name,
        estimators=(("gdrnpp", "gdrnppso_ycbv-test.csv"), ("zs6d", "zs6d_ycbv-test.csv")),
        sampling_extra=sampling_extra,
        extra=extra,
    )


def _skip_missed(rows: pd.DataFrame) -> pd.DataFrame:
    """The rows a ``missing = "skip"`` run stores: none of the missed instances' tasks."""
    missed_tasks = set(rows.loc[~rows["detected"].astype(bool), "task_id"])
    return rows[~rows["task_id"].isin(missed_tasks)]


def _fmt(mean: float, lo: float, hi: float) -> str:
    return "-" if not np.isfinite(mean) else f"{mean:.3f} [{lo:.3f}, {hi:.3f}]"


def main() -> None:
    """Run every variant and print the sensitivity table."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--candidates", type=int, default=100)
    ap.add_argument("--objects", type=int, nargs="+", default=[2, 4, 6])
    ap.add_argument("--grippers", nargs="+", default=["franka", "robotiq_2f_85"])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--keep", type=Path, default=None, help="keep the stores in this folder")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    variants = ["default", *[v for v in args.variants if v != "default"]]
    tmp = tempfile.TemporaryDirectory(prefix="gb-sensitivity-") if args.keep is None else None
    folder = Path(tmp.name) if tmp is not None else args.keep
    folder.mkdir(parents=True, exist_ok=True)
    print(
        f"protocol sensitivity: objects {args.objects} x grippers {args.grippers} x "
        f"{args.candidates} candidates, estimators GDRNPP and ZS6D (real slice, "
        f"{DATA / 'ycbv'}), stores in {folder}"
    )
    rows_of: dict[str, pd.DataFrame] = {}
    walls: dict[str, float] = {}
    for name in variants:
        if name in DERIVED:
            continue
        cfg = load_config(
            _config(folder, name, objects=args.objects, grippers=args.grippers, n=args.candidates)
        )
        t0 = time.perf_counter()
        summary = run_experiment(cfg, executor="process", workers=args.workers)
        walls[name] = time.perf_counter() - t0
        if summary.tasks_failed:
            print(f"  {name}: FAILED tasks {summary.tasks_failed}")
        rows_of[name] = ResultsStore.open(cfg.store, read_only=True).read(categorical=False)
        print(
            f"  {name:<15} {summary.trials:>7,} trials in {walls[name]:6.1f} s "
            f"({summary.missed_instances} missed instance(s)); outcomes {summary.outcomes}"
        )
    if "missing_skip" in variants:
        rows_of["missing_skip"] = _skip_missed(rows_of["default"])
    base = rows_of["default"]
    base_s_est = s_est_table(base)
    estimators = sorted(str(e) for e in pd.unique(base_s_est["estimator"]))
    print()
    print("S_gen: mean over (object, gripper) pairs, 95 % bootstrap interval resampling objects")
    print("S_est: mean over instances and grippers, 95 % interval resampling instances;")
    print("  d = paired difference to the default on the instances both have (95 % interval)")
    head = f"{'variant':<16}{'S_gen':<26}"
    for est in estimators:
        head += f"{'S_est ' + est:<26}{'d ' + est:<26}"
    print(head)
    for name in variants:
        rows = rows_of[name]
        sg = s_gen_table(rows)
        s_gen = bootstrap_mean_ci(sg["s_gen"].to_numpy(), sg["obj_id"].to_numpy())
        line = f"{name:<16}{_fmt(*s_gen):<26}"
        s_est = s_est_table(rows)
        ci = s_est_ci_table(s_est, by=("estimator",)).set_index("estimator")
        for est in estimators:
            if est in ci.index:
                c = ci.loc[est]
                line += f"{_fmt(c.mean_s_est, c.ci_low, c.ci_high):<26}"
            else:
                line += f"{'-':<26}"
            if name == "default" or est not in ci.index:
                line += f"{'':<26}"
                continue
            both = pd.concat(
                [s_est.assign(estimator=s_est["estimator"] + "@v"), base_s_est], ignore_index=True
            )
            d = paired_comparison(both, f"{est}@v", est, condition="gt->gt")
            cell = f"{d.difference:+.3f} [{d.ci_low:+.3f}, {d.ci_high:+.3f}]"
            line += f"{cell:<26}"
        print(line)
    print()
    print("variants:")
    for name in variants:
        derived = " (read from the default store)" if name in DERIVED else ""
        wall = f", {walls[name]:.0f} s" if name in walls else ""
        print(f"  {name:<16}{VARIANTS[name][1]}{derived}{wall}")
    missed = base.loc[~base["detected"].astype(bool), "task_id"].nunique()
    if "missing_skip" in variants and missed == 0:
        print("  note: no estimator missed an instance of these objects, so fail and skip agree")
    lib = base[base["stage"] == "library"]
    print(
        "  default library outcomes: "
        + ", ".join(f"{o} {n}" for o, n in lib["outcome"].value_counts().items())
    )
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
