"""Benchmark: knife-edge grasps in the library stage and how far they move S_est.

Runs the real slice (YCB-V objects 2 cracker box, 6 tuna fish can, 14 mug by default, the real
GDRNPP and ZS6D estimates, gt->gt) through the batch runner with the default knife-edge check
(each library success run again shifted ``robust_shift_m`` along its closing axis and turned
``robust_turn_deg`` about its approach axis), then prints

- the share of non-robust library grasps per gripper and object, and per gripper;
- S_est on all library grasps (the paper's definition) and on the robust ones, per estimator,
  with 95 % bootstrap intervals over instances, and their paired difference on the same
  (instance, gripper) points (robust minus all).

Run: ``.venv/bin/python benchmarks/robust_grasps.py [--candidates 40] [--objects 2 6 14]
[--grippers franka robotiq_2f_85] [--workers 2]``.
"""

from __future__ import annotations

import argparse
import logging
import tempfile
import time
from pathlib import Path

import numpy as np
from ycbv_slice import REAL_ESTIMATORS, write_slice_config

from graspbench_core.config import load_config
from graspbench_core.metrics import robust_share_table, s_est_readings
from graspbench_core.runner import run_experiment
from graspbench_core.statistics import bootstrap_mean_ci
from graspbench_core.store import ResultsStore
from graspbench_core.trial_settings import TrialSettings

ESTIMATORS = REAL_ESTIMATORS


def _config(folder: Path, objects: list[int], grippers: list[str], n: int) -> Path:
    return write_slice_config(
        folder / "robust.toml",
        objects=objects,
        grippers=grippers,
        n_candidates=n,
        store=folder / "store",
        estimators=ESTIMATORS,
    )


def main() -> None:
    """Run the slice with the knife-edge check; print the non-robust shares and both S_est."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--candidates", type=int, default=40)
    ap.add_argument("--objects", type=int, nargs="+", default=[2, 6, 14])
    ap.add_argument("--grippers", nargs="+", default=["franka", "robotiq_2f_85"])
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    logging.disable(logging.WARNING)
    s = TrialSettings()
    with tempfile.TemporaryDirectory(prefix="gb-robust-") as tmp:
        cfg = load_config(_config(Path(tmp), args.objects, args.grippers, args.candidates))
        t0 = time.perf_counter()
        summary = run_experiment(cfg, executor="process", workers=args.workers)
        rows = ResultsStore.open(cfg.store, read_only=True).read(categorical=False)
    print(
        f"objects {args.objects} x grippers {args.grippers} x {args.candidates} candidates, "
        f"gt->gt with {', '.join(e for e, _ in ESTIMATORS)}; perturbations: shift "
        f"{s.robust_shift_m * 1e3:g} mm along the closing axis, turn {s.robust_turn_deg:g} deg "
        f"about the approach axis; {summary.trials} trials in {time.perf_counter() - t0:.0f} s"
    )
    share = robust_share_table(rows)
    print("\nnon-robust library grasps (successes whose outcome changed under a perturbation):")
    print(f"  {'gripper':<16}{'object':>8}{'library':>9}{'fragile':>9}{'share':>8}")
    for r in share.itertuples(index=False):
        share_s = "-" if not np.isfinite(r.fragile_share) else f"{r.fragile_share:.1%}"
        print(f"  {r.gripper:<16}{r.obj_id!s:>8}{r.n_library:>9}{r.n_fragile:>9}{share_s:>8}")
    totals = share[share.obj_id == "all"]
    n_lib, n_frag = int(totals.n_library.sum()), int(totals.n_fragile.sum())
    print(f"  {'all':<16}{'all':>8}{n_lib:>9}{n_frag:>9}{n_frag / max(n_lib, 1):>8.1%}")

    both = s_est_readings(rows)
    print("\nS_est per estimator (mean over (instance, gripper) points; 95 % bootstrap over")
    print("instances), on all library grasps and on the robust ones, and robust - all paired:")
    for est, grp in both.groupby("estimator", sort=True):
        ok = grp[np.isfinite(grp.s_est) & np.isfinite(grp.s_est_robust)]
        labels = ok.scene_id.astype(str) + "/" + ok.im_id.astype(str) + "/" + ok.inst.astype(str)
        a = bootstrap_mean_ci(ok.s_est.to_numpy(float), labels.to_numpy())
        b = bootstrap_mean_ci(ok.s_est_robust.to_numpy(float), labels.to_numpy())
        d = bootstrap_mean_ci(ok.d_s_est.to_numpy(float), labels.to_numpy())
        moved = int((ok.d_s_est.abs() > 1e-12).sum())
        print(
            f"  {est:<10} all {a[0]:.3f} [{a[1]:.3f}, {a[2]:.3f}]  robust {b[0]:.3f} "
            f"[{b[1]:.3f}, {b[2]:.3f}]  robust - all {d[0]:+.3f} [{d[1]:+.3f}, {d[2]:+.3f}]  "
            f"({len(ok)} points, {moved} moved; largest |d| {ok.d_s_est.abs().max():.3f})"
        )


if __name__ == "__main__":
    main()
