"""Grasp candidates: sample them on a real mesh for a gripper, save them, load them back.

A :class:`GraspSet` holds ``T_o2g`` (N, 4, 4) TCP poses in the object frame (``+z`` approach,
``+x`` closing axis), the grasp widths and contact points, and where they came from (gripper
model, mesh content hash, seed, sampling parameters, rejection counts). ``GraspSet.save`` writes
a checksummed ``.npz`` atomically; ``GraspSet.load`` checks its format and checksum.

    .venv/bin/python examples/02_sample_and_save_candidates.py --out /tmp/grasps
    .venv/bin/python examples/02_sample_and_save_candidates.py --obj 2 --gripper wsg_50 -n 500

The data folder is ``--data``, else ``$GRASPBENCH_DATA``, else ``../shared/data`` beside the
repository. Without ``--out`` the file goes to a new temporary folder.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import numpy as np

from graspbench_core import GraspSet, get_gripper, load_object_mesh, sample_antipodal_grasps

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def main() -> None:
    """Sample antipodal candidates, write them to an .npz and read them back."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--data", type=Path, default=os.environ.get("GRASPBENCH_DATA", DEFAULT_DATA)
    )
    parser.add_argument("--obj", type=int, default=6, help="BOP object id (6: tuna fish can)")
    parser.add_argument("--gripper", default="robotiq_2f_85", help="one of the nine grippers")
    parser.add_argument("-n", type=int, default=200, help="candidates to sample")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="folder for the .npz")
    args = parser.parse_args()

    mesh_path = args.data / "ycbv" / "models" / f"obj_{args.obj:06d}.ply"
    mesh = load_object_mesh(mesh_path)  # BOP mm -> metres, model frame
    gripper = get_gripper(args.gripper, grippers_dir=args.data / "grippers" / "burg_toolkit")

    # The paper's candidates: friction cone (mu 0.5), width within the gripper's opening range,
    # 8 rotations about the grasp axis, *not* filtered for palm / finger collisions (pass
    # collision_free=True for that). mesh_source is kept in the file for provenance.
    grasps = sample_antipodal_grasps(
        mesh, gripper, n_candidates=args.n, seed=args.seed, mesh_source=str(mesh_path)
    )
    widths_mm = grasps.width_m * 1000
    print(
        f"sampled {len(grasps)} candidates of {grasps.gripper} "
        f"({grasps.gripper_model_source} model) on {mesh_path.name}"
    )
    print(f"widths {widths_mm.min():.1f} - {widths_mm.max():.1f} mm, seed {grasps.seed}")
    print(f"sampler counts: {grasps.counts}")

    out_dir = args.out or Path(tempfile.mkdtemp(prefix="graspbench-example-"))
    out_dir.mkdir(parents=True, exist_ok=True)
    path = grasps.save(out_dir / f"obj_{args.obj:06d}_{args.gripper}.npz")
    print(f"saved: {path}")

    # Loading checks the format version and the checksum, and refuses a damaged file.
    loaded = GraspSet.load(path)
    same = (
        np.array_equal(loaded.T_o2g, grasps.T_o2g)
        and np.array_equal(loaded.width_m, grasps.width_m)
        and loaded.mesh_hash == grasps.mesh_hash
    )
    print(f"loaded {len(loaded)} candidates back, identical: {same}")

    # The same seed gives the same candidates (every random function in graspbench is seeded).
    again = sample_antipodal_grasps(mesh, gripper, n_candidates=args.n, seed=args.seed)
    same_seed = np.array_equal(again.T_o2g, grasps.T_o2g)
    print(f"sampled again with seed {args.seed}, identical: {same_seed}")


if __name__ == "__main__":
    main()
