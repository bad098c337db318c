"""S_est per object from a results store, each with its 95 % bootstrap interval over instances.

``S_est`` of an (instance, gripper) is the share of ``G_gt`` (the library grasps that succeed at
the instance's true pose) that also succeed at the estimated pose. A mean over instances comes
with a percentile bootstrap interval that resamples *instances* (every gripper of a resampled
instance with it): trials of one instance share one pose error, so they are not independent.

    .venv/bin/python examples/03_small_experiment.py --out /tmp/small_experiment
    .venv/bin/python examples/04_s_est_per_object.py /tmp/small_experiment/results_store

Any store works, e.g. one written by ``graspbench run``; ``--robust`` reads S_est over the
library grasps that passed the knife-edge check only.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from graspbench_core import ResultsStore, s_est_ci_table, s_est_table


def main() -> None:
    """Print S_est per (estimator, condition, object) with its interval, then over all objects."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("store", type=Path, help="a results store folder")
    parser.add_argument("--robust", action="store_true", help="robust library grasps only")
    parser.add_argument("--level", type=float, default=0.95, help="interval level")
    args = parser.parse_args()

    # Read only the rows S_est needs: the trials at the true ("gt") and estimated ("est") pose.
    store = ResultsStore.open(args.store, read_only=True)
    rows = store.read(where={"stage": ["gt", "est"]}, categorical=False)
    if rows.empty:
        raise SystemExit(f"{args.store}: no gt / est rows yet (run the experiment first)")

    # One row per (instance, gripper, estimator, condition): n_gt_success, n_est_success, s_est
    # (NaN for an empty G_gt) and the instance's BOP pose errors.
    s_est = s_est_table(rows, robust_only=args.robust)
    empty = s_est[~np.isfinite(s_est["s_est"].to_numpy(dtype=float))]
    print(f"{len(s_est)} (instance, gripper) points, {len(empty)} with an empty G_gt (left out)")

    # Mean S_est per group, the interval resampling instances within the group.
    per_object = s_est_ci_table(s_est, by=("estimator", "condition", "obj_id"), level=args.level)
    overall = s_est_ci_table(s_est, by=("estimator", "condition"), level=args.level)
    reading = "robust library grasps" if args.robust else "all library grasps"
    print(f"S_est on {reading}, mean [{args.level:.0%} interval over instances]:")
    print(f"{'estimator':<12}{'condition':<10}{'object':>8}{'instances':>11}  S_est")
    for r in per_object.itertuples(index=False):
        print(
            f"{r.estimator:<12}{r.condition:<10}{r.obj_id:>8}{r.n_instances:>11}  "
            f"{r.mean_s_est:.3f} [{r.ci_low:.3f}, {r.ci_high:.3f}]"
        )
    for r in overall.itertuples(index=False):
        print(
            f"{r.estimator:<12}{r.condition:<10}{'all':>8}{r.n_instances:>11}  "
            f"{r.mean_s_est:.3f} [{r.ci_low:.3f}, {r.ci_high:.3f}]"
        )


if __name__ == "__main__":
    main()
