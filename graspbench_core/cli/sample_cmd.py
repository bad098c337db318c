"""``graspbench sample``: antipodal grasp candidates of one gripper on one mesh, to ``.npz``."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from .common import add_grippers_argument, check_output_file


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``sample`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "sample",
        help="sample antipodal grasp candidates on an object mesh",
        description=(
            "Sample antipodal grasp candidates T_o2g of one gripper on one object mesh at its "
            "canonical pose and write them to an .npz grasp set."
        ),
    )
    p.add_argument("--mesh", required=True, type=Path, help="object mesh (.ply/.obj/...)")
    p.add_argument(
        "--mesh-units",
        choices=("mm", "m"),
        default="mm",
        help="units of the mesh file (BOP models are mm; default mm)",
    )
    p.add_argument("--gripper", required=True, help="gripper name, e.g. franka")
    p.add_argument("-n", "--n-candidates", type=int, default=5000, help="candidates (5000)")
    p.add_argument("--seed", type=int, default=0, help="random seed (0)")
    p.add_argument("--mu", type=float, default=0.5, help="friction coefficient (0.5)")
    p.add_argument(
        "--rotations", type=int, default=8, help="approach directions per contact pair (8)"
    )
    p.add_argument(
        "--collision-free",
        action="store_true",
        help=(
            "drop candidates whose palm or fingers are inside the object (default: keep them, as "
            "the paper does; the trial ends them as collision)"
        ),
    )
    add_grippers_argument(p)
    p.add_argument(
        "--out",
        required=True,
        type=Path,
        help="output grasp set (.npz); an existing folder: <mesh>_<gripper>.npz inside it",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Sample, save and print the kept / rejected counts by reason."""
    from ..grasps import save_grasps
    from ..meshes import load_object_mesh
    from ..sampling import (
        PAIR_REJECT_REASONS,
        POSE_REJECT_REASONS,
        resolve_gripper,
        sample_antipodal_grasps,
    )

    if args.n_candidates < 1:
        raise ValueError(f"-n must be >= 1, got {args.n_candidates}")
    if args.out.is_dir():  # a folder: the set goes inside it, named after mesh and gripper
        args.out = args.out / f"{args.mesh.stem}_{args.gripper}.npz"
    check_output_file(args.out, option="--out", inputs={"--mesh": args.mesh})
    mesh = load_object_mesh(args.mesh, file_units=args.mesh_units)
    spec = resolve_gripper(args.gripper, grippers_dir=args.grippers)
    t0 = time.perf_counter()
    grasps = sample_antipodal_grasps(
        mesh,
        spec,
        n_candidates=args.n_candidates,
        seed=args.seed,
        mu=args.mu,
        n_rotations=args.rotations,
        mesh_source=str(args.mesh),
        collision_free=args.collision_free,
    )
    dt = time.perf_counter() - t0
    out = save_grasps(grasps, args.out)
    c = grasps.counts
    print(
        f"{args.mesh} / {grasps.gripper}: kept {c['kept']} of {args.n_candidates} requested "
        f"candidates in {dt:.2f} s (seed {args.seed}, mu {args.mu}, model {spec.model_source}, "
        f"{'collision-free' if args.collision_free else 'not collision-filtered'})"
    )
    print(f"  surface points sampled: {c['surface_points']}")
    print(f"    rejected {PAIR_REJECT_REASONS[0]}: {c[PAIR_REJECT_REASONS[0]]}")
    print(f"  contact pairs: {c['pairs']}")
    for reason in PAIR_REJECT_REASONS[1:]:
        print(f"    rejected {reason}: {c[reason]}")
    print(f"  poses (valid pairs x {grasps.params['n_rotations']} rotations): {c['poses']}")
    for reason in POSE_REJECT_REASONS:
        if reason == "three_finger_support" and grasps.params.get("n_fingers") != 3:
            continue
        print(f"    rejected {reason}: {c[reason]}")
    print(f"    kept: {c['kept']}")
    if c["surplus"]:
        print(f"    not needed (target reached): {c['surplus']}")
    print(f"wrote {out}")
    return 0
