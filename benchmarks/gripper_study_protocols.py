"""Benchmark: the paper's gripper study under graspbench's protocol and the published code's.

Runs the library stage (the paper's Fig. 2: S_gen per object and gripper on the GT meshes) on the
real YCB-V objects in ``../shared/data`` (all 21 by default) x the nine real grippers x N
candidates, once per protocol, each into its own store:

================  =============================================================================
protocol          ``[trial]``
================  =============================================================================
graspbench        (nothing: the paper's definitions, graspbench's default)
published_code    ``protocol = "published_code"`` (the published code's grasp-library trial)
published_sweep   ... and ``opening = "published_sweep"`` (the jaws at 0.8 of their range: what
                  its default headless sweep does, where the grasp width does not reach the trial)
================  =============================================================================

The knife-edge check (``robust`` column) is off in every run (``robust_shift_m = 0``,
``robust_turn_deg = 0``): it does not change a library trial's outcome, only adds trials.

Printed side by side per protocol: per gripper the mean S_gen over objects with its 95 %
bootstrap interval (resampling objects), its failure shares, and the objects it is best on
(alone / of those clearly, by a bootstrap over candidates / tied; the objects no gripper grasps as
"none"); then each object's best gripper under each protocol.

Run: ``.venv/bin/python benchmarks/gripper_study_protocols.py [--candidates 50] [--workers 2]``
(about 30 minutes on 2 cores with the defaults; ``--objects 2 5 6`` for a slice).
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
from graspbench_core.gripper_study import best_gripper_share, best_grippers, gripper_ranking
from graspbench_core.grippers import GRIPPER_NAMES
from graspbench_core.runner import run_experiment
from graspbench_core.statistics import bootstrap_mean_ci
from graspbench_core.store import ResultsStore

NO_KNIFE_EDGE = "robust_shift_m = 0.0\nrobust_turn_deg = 0.0\n"
PROTOCOLS: dict[str, str] = {
    "graspbench": "",
    "published_code": 'protocol = "published_code"\n',
    "published_sweep": 'protocol = "published_code"\nopening = "published_sweep"\n',
}
FAILURES = ("collision", "no_contact", "slipped")


def _run(folder: Path, name: str, args: argparse.Namespace) -> pd.DataFrame:
    cfg_path = write_slice_config(
        folder / f"{name}.toml",
        objects=args.objects,
        grippers=args.grippers,
        n_candidates=args.candidates,
        store=folder / name,
        estimators=(),
        conditions=(),
        extra="[trial]\n" + PROTOCOLS[name] + NO_KNIFE_EDGE,
    )
    cfg = load_config(cfg_path)
    t0 = time.perf_counter()
    summary = run_experiment(cfg, executor="process", workers=args.workers)
    wall = time.perf_counter() - t0
    failed = f"; FAILED tasks {summary.tasks_failed}" if summary.tasks_failed else ""
    print(f"  {name:<16} {summary.trials:>7,} trials in {wall:7.1f} s{failed}", flush=True)
    return ResultsStore.open(cfg.store, read_only=True).read(categorical=False)


def _per_gripper(rows: pd.DataFrame, grippers: list[str]) -> pd.DataFrame:
    """Per gripper: mean S_gen over objects with its interval, failure shares, best counts."""
    ranking = gripper_ranking(rows)
    share = best_gripper_share(best_grippers(rows), grippers).set_index("gripper")
    out = []
    for g in grippers:
        r = ranking[ranking["gripper"] == g]
        mean, lo, hi = bootstrap_mean_ci(r["s_gen"].to_numpy(float), r["obj_id"].to_numpy())
        n = max(int(r["n_candidates"].sum()), 1)
        rec = {"gripper": g, "s_gen": mean, "low": lo, "high": hi}
        for o in FAILURES:
            rec[o] = float(r[f"n_{o}"].sum()) / n if f"n_{o}" in r else 0.0
        b = share.loc[g]
        rec["best"] = f"{b.n_best_alone}/{b.n_clear}/{b.n_tied}"
        out.append(rec)
    none = share.loc["none"]
    out.append({"gripper": "none", "best": f"{none.n_best}"})
    return pd.DataFrame(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--candidates", type=int, default=50)
    ap.add_argument("--objects", type=int, nargs="+", default=list(range(1, 22)))
    ap.add_argument("--grippers", nargs="+", default=list(GRIPPER_NAMES))
    ap.add_argument("--protocols", nargs="+", default=list(PROTOCOLS), choices=list(PROTOCOLS))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--keep", type=Path, default=None, help="keep the stores in this folder")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    tmp = tempfile.TemporaryDirectory(prefix="gb-gripper-study-") if args.keep is None else None
    folder = Path(tmp.name) if tmp is not None else args.keep
    folder.mkdir(parents=True, exist_ok=True)
    print(
        f"gripper study: {len(args.objects)} objects x {len(args.grippers)} grippers x "
        f"{args.candidates} candidates on the GT meshes ({DATA / 'ycbv'}), stores in {folder}"
    )
    tables = {
        name: _per_gripper(_run(folder, name, args), args.grippers) for name in args.protocols
    }
    rows_of = {name: ResultsStore.open(folder / name, read_only=True).read() for name in tables}
    print()
    print("per gripper: mean S_gen over objects [95 % interval resampling objects]; failure")
    print("shares (collision / no_contact / slipped); best on alone/clearly/tied objects")
    head = f"{'gripper':<15}" + "".join(f"{name:<48}" for name in tables)
    print(head)
    for i, g in enumerate([*args.grippers, "none"]):
        line = f"{g:<15}"
        for t in tables.values():
            r = t.iloc[i]
            if g == "none":
                cell = f"no gripper grasps {r.best} object(s)"
            else:
                fails = "/".join(f"{r[o]:.2f}" for o in FAILURES)
                cell = f"{r.s_gen:.3f} [{r.low:.3f}, {r.high:.3f}] {fails} {r.best}"
            line += f"{cell:<48}"
        print(line)
    print()
    print("per object: the best gripper(s) under each protocol (* clearly ahead of the runner-up)")
    best = {name: best_grippers(rows).set_index("obj_id") for name, rows in rows_of.items()}
    width = 2 + max(
        len(f"{r.best}* ({r.best_s_gen:.2f})") for b in best.values() for r in b.itertuples()
    )
    print(f"{'object':<8}" + "".join(f"{name:<{width}}" for name in best))
    for obj in args.objects:
        line = f"{obj:<8}"
        for b in best.values():
            if obj in b.index:
                r = b.loc[obj]
                cell = f"{r.best}{'*' if r.clear else ''} ({r.best_s_gen:.2f})"
            else:
                cell = "-"
            line += f"{cell:<{width}}"
        print(line)
    same = [
        obj
        for obj in args.objects
        if len({str(b.loc[obj, "best"]) if obj in b.index else "-" for b in best.values()}) == 1
    ]
    print(
        f"\nobjects with the same best gripper(s) under every protocol: {len(same)} of "
        f"{len(args.objects)}"
    )
    means = {name: float(np.nanmean(t["s_gen"].to_numpy(float))) for name, t in tables.items()}
    print("mean S_gen over grippers: " + ", ".join(f"{k} {v:.3f}" for k, v in means.items()))
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
