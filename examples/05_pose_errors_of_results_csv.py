"""BOP pose errors of a real results CSV against the GT annotations, per object.

Reads a BOP results CSV (``scene_id,im_id,obj_id,score,R,t,time``, mm), matches its estimates to
the GT instances of the dataset split (duplicates resolved as BOP does, then nearest
translation), and computes the six BOP toolkit errors of each matched instance: ``te``, ``re``,
``add``, ``adi`` (ADD-S), ``mssd`` (with the object's symmetries) and ``mspd`` (pixels, with the
camera's K). Printed per object: instances, matched, and the median of each error.

    .venv/bin/python examples/05_pose_errors_of_results_csv.py
    .venv/bin/python examples/05_pose_errors_of_results_csv.py \\
        --results ../shared/data/pose_results/zs6d_ycbv-test.csv

The data folder is ``--data``, else ``$GRASPBENCH_DATA``, else ``../shared/data`` beside the
repository. ``graspbench pose-errors`` writes the same errors as a table, one row per instance.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from graspbench_core import (
    BopDataset,
    ModelErrorContext,
    compute_pose_errors,
    match_estimates,
    read_results,
)

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
ERRORS = ("te", "re", "add", "adi", "mssd", "mspd")  # PoseErrors.as_dict() keys


def main() -> None:
    """Match a results CSV to the GT and print the median BOP errors of each object."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--data", type=Path, default=os.environ.get("GRASPBENCH_DATA", DEFAULT_DATA)
    )
    parser.add_argument(
        "--results", type=Path, default=None, help="BOP results CSV (default: GDRNPP's)"
    )
    args = parser.parse_args()
    results = args.results or args.data / "pose_results" / "gdrnppso_ycbv-test.csv"

    dataset = BopDataset(args.data / "ycbv", split="test")
    instances = dataset.instances()  # every GT instance of the split, poses T_c2o_gt in metres
    estimates = read_results(results)  # refuses a bad line, naming it; t converted mm -> m
    matches = match_estimates(instances, estimates)  # one per GT instance; missed: estimate None
    print(f"{results.name}: {len(estimates)} estimates, {len(instances)} GT instances")

    # Per object: its model points (metres), a KD-tree and its symmetries, reused by instances.
    contexts: dict[int, ModelErrorContext] = {}
    per_object: dict[int, list[dict[str, float]]] = {}
    missed: dict[int, int] = {}
    for m in matches:
        obj_id = m.instance.obj_id
        per_object.setdefault(obj_id, [])
        if m.estimate is None:
            missed[obj_id] = missed.get(obj_id, 0) + 1
            continue
        if obj_id not in contexts:
            contexts[obj_id] = ModelErrorContext(dataset.model_points(obj_id), dataset.info(obj_id))
        errors = compute_pose_errors(
            m.estimate.T_c2o, m.instance.T_c2o_gt, m.instance.K, contexts[obj_id]
        )
        per_object[obj_id].append(errors.as_dict())

    print("median errors per object (te, add, adi, mssd in mm; re in deg; mspd in px):")
    print(f"{'obj':>4}{'instances':>10}{'matched':>9}" + "".join(f"{e:>9}" for e in ERRORS))
    for obj_id in sorted(per_object):
        found = per_object[obj_id]
        n = len(found) + missed.get(obj_id, 0)
        medians = [np.median([f[e] for f in found]) if found else np.nan for e in ERRORS]
        print(f"{obj_id:>4}{n:>10}{len(found):>9}" + "".join(f"{v:>9.2f}" for v in medians))


if __name__ == "__main__":
    main()
