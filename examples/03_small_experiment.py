"""A small experiment from Python: write its TOML, load it, run it into a results store.

The same as ``graspbench run CONFIG``: one YCB-V object (every GT instance of it in the test
slice), one real gripper, a few candidates, one real pose estimator (GDRNPP's results CSV),
condition ``gt->gt`` (grasps planned on the GT mesh, poses estimated against it). The runner
builds the grasp library (every candidate at the canonical pose), runs the library at each
instance's true pose (G_gt), then G_gt at the estimated pose, the object still at its true pose.

    .venv/bin/python examples/03_small_experiment.py --out /tmp/small_experiment
    .venv/bin/python examples/03_small_experiment.py --obj 6 14 --gripper wsg_50 -n 20
    .venv/bin/python examples/04_s_est_per_object.py /tmp/small_experiment/results_store

The data folder is ``--data``, else ``$GRASPBENCH_DATA``, else ``../shared/data`` beside the
repository. Without ``--out`` everything goes to a new temporary folder. Run it again with the
same ``--out`` and it resumes: a complete store runs nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

from graspbench_core import ResultsStore, load_config, run_experiment

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"

# The layout is in graspbench_core/config.py's docstring; relative paths are relative to the
# TOML's folder, so this one names the data by absolute paths and keeps the store beside it.
CONFIG = """\
objects = {objects}
grippers = {grippers}
gripper_assets = "{data}/grippers/burg_toolkit"
conditions = ["gt->gt"]

[dataset]
root = "{data}/ycbv"
split = "test"

[mesh_sources]
gt = "{data}/ycbv/models"

[[estimators]]
name = "gdrnppso"
mesh = "gt"
results = "{data}/pose_results/gdrnppso_ycbv-test.csv"

[sampling]
n_candidates = {n}
seed = 0

[output]
store = "results_store"
"""


def main() -> None:
    """Run a one-object, one-gripper experiment and count the rows it stored."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--data", type=Path, default=os.environ.get("GRASPBENCH_DATA", DEFAULT_DATA)
    )
    parser.add_argument("--out", type=Path, default=None, help="folder for the TOML and store")
    parser.add_argument(
        "--obj", type=int, nargs="+", default=[6], help="BOP object id(s) (6: tuna fish can)"
    )
    parser.add_argument("--gripper", default="franka")
    parser.add_argument("-n", type=int, default=10, help="grasp candidates")
    parser.add_argument(
        "--executor",
        choices=["serial", "process", "ray"],
        default="serial",
        help="serial: trials in this process (quickest for a small run)",
    )
    args = parser.parse_args()

    out = args.out or Path(tempfile.mkdtemp(prefix="graspbench-example-"))
    out.mkdir(parents=True, exist_ok=True)
    toml = out / "experiment.toml"
    toml.write_text(
        CONFIG.format(
            data=args.data.resolve().as_posix(),
            objects=list(args.obj),
            grippers=json.dumps([args.gripper]),
            n=args.n,
        ),
        encoding="utf-8",
    )

    # load_config checks every key and file before any work and says file:line: what is wrong.
    cfg = load_config(toml)
    summary = run_experiment(cfg, executor=args.executor)
    print(f"config: {toml}")
    print(
        f"ran {sum(summary.tasks_run.values())} tasks ({summary.tasks_run}), "
        f"{summary.trials} trials in {summary.wall_s:.1f} s; failed: {summary.tasks_failed or 0}"
    )
    print(f"outcomes: {summary.outcomes}")

    # The store is append-only Parquet: read it back as a DataFrame of results rows.
    rows = ResultsStore.open(cfg.store, read_only=True).read(categorical=False)
    print(f"store: {cfg.store}")
    print(f"rows: {len(rows)}")
    print(rows.groupby("stage", observed=True)["outcome"].value_counts().to_string())


if __name__ == "__main__":
    main()
