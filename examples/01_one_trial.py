"""One trial: a real YCB-V object at its ground-truth pose, grasped by a real gripper.

The smallest end-to-end use of graspbench: load a BOP object model, sample a few antipodal grasp
candidates for a gripper, and simulate one of them in PyBullet on the object at its true pose in
a real test image (the world frame derived from the scene: gravity is world ``-z``).

    .venv/bin/python examples/01_one_trial.py
    .venv/bin/python examples/01_one_trial.py --obj 14 --gripper robotiq_2f_85 --grasp-id 3

The data folder is ``--data``, else ``$GRASPBENCH_DATA``, else ``../shared/data`` beside the
repository (YCB-V meshes and annotations under ``ycbv/``, the grippers' URDFs under
``grippers/burg_toolkit/``).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from graspbench_core import (
    BopDataset,
    get_gripper,
    load_object_mesh,
    run_trial,
    sample_antipodal_grasps,
)

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def main() -> None:
    """Sample a few grasps on a real mesh and run one at the object's GT pose."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--data", type=Path, default=os.environ.get("GRASPBENCH_DATA", DEFAULT_DATA)
    )
    parser.add_argument("--obj", type=int, default=6, help="BOP object id (6: tuna fish can)")
    parser.add_argument("--gripper", default="franka", help="one of the nine gripper names")
    parser.add_argument("--n", type=int, default=10, help="grasp candidates to sample")
    parser.add_argument("--grasp-id", type=int, default=0, help="which candidate to simulate")
    args = parser.parse_args()

    # The BOP dataset view: GT instances of the test split, in metres (BOP files are mm).
    dataset = BopDataset(args.data / "ycbv", split="test")
    instance = dataset.instances(obj_ids=[args.obj])[0]

    # The object model in metres, in its own frame o; the diameter check catches unit mistakes.
    mesh = load_object_mesh(
        dataset.model_path(args.obj), expected_diameter_mm=dataset.info(args.obj).diameter_mm
    )
    # A real gripper model (burg-toolkit URDF): TCP offset, opening range, closing force, ...
    gripper = get_gripper(args.gripper, grippers_dir=args.data / "grippers" / "burg_toolkit")

    # Antipodal candidates T_o2g in the object frame (seeded: the same seed, the same set).
    grasps = sample_antipodal_grasps(mesh, gripper, n_candidates=args.n, seed=0)
    print(f"sampled {len(grasps)} candidates of {args.gripper} on obj {args.obj}")

    # The paper's chain: T_w2g = T_w2c @ T_c2o @ T_o2g, here with the GT pose T_c2o_gt.
    T_w2o_gt = instance.T_w2c @ instance.T_c2o_gt
    k = args.grasp_id
    T_w2g = T_w2o_gt @ grasps.T_o2g[k]
    result = run_trial(gripper, mesh, T_w2o_gt, T_w2g, grasps.width_m[k])

    print(
        f"instance scene {instance.scene_id} image {instance.im_id} (gt_id {instance.inst}), "
        f"grasp {k} (width {grasps.width_m[k] * 1000:.1f} mm)"
    )
    print(f"outcome: {result.outcome}")
    print(f"reason: {result.reason}")
    print(
        f"ended in phase {result.phase} after {result.sim_time_s:.2f} s simulated "
        f"({result.wall_time_s:.2f} s wall), {result.n_fingers_in_contact} fingers in contact"
    )


if __name__ == "__main__":
    main()
