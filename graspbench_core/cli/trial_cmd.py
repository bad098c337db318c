"""``graspbench trial``: run one grasp of a grasp set on an object, optionally with a pose error."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from ..transforms import euler_xyz_deg_to_matrix, make_transform
from .common import add_grippers_argument, check_output_file


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``trial`` subcommand to ``subparsers``."""
    p = subparsers.add_parser(
        "trial",
        help="simulate one grasp on an object (optionally with a pose error)",
        description=(
            "Simulate grasp K of a grasp set on the object at its canonical pose (object frame = "
            "world, gravity -z). With --pose-error the grasp is executed at the estimated pose "
            "T_w2o_est = T_w2o_gt @ E (E from the error, in the object frame) while the physical "
            "object stays at its true pose."
        ),
    )
    p.add_argument("--mesh", required=True, type=Path, help="object mesh (.ply/.obj/...)")
    p.add_argument(
        "--mesh-units", choices=("mm", "m"), default="mm", help="mesh file units (default mm)"
    )
    p.add_argument("--gripper", required=True, help="gripper name, e.g. franka")
    add_grippers_argument(p)
    p.add_argument("--grasps", required=True, type=Path, help="grasp set (.npz)")
    p.add_argument("--grasp-id", required=True, type=int, metavar="K", help="grasp index")
    p.add_argument(
        "--pose-error",
        default=None,
        metavar='"tx ty tz rx ry rz"',
        help="pose error of the estimate in the object frame: mm and degrees (xyz Euler)",
    )
    p.add_argument(
        "--protocol",
        choices=("fast", "reference"),
        default="fast",
        help="fast (default) or the full-length reference protocol",
    )
    p.add_argument("--record", type=Path, default=None, help="write the recording (.json)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def parse_pose_error(text: str) -> np.ndarray:
    """``"tx ty tz rx ry rz"`` (mm, degrees) -> (4, 4) error transform in metres."""
    parts = text.replace(",", " ").split()
    try:
        vals = [float(v) for v in parts]
    except ValueError:
        vals = []
    if len(vals) != 6 or not np.all(np.isfinite(vals)):
        raise ValueError(
            f"--pose-error: expected six numbers 'tx ty tz rx ry rz' (mm, degrees), got {text!r}"
        )
    return make_transform(euler_xyz_deg_to_matrix(*vals[3:]), np.array(vals[:3]) / 1000.0)


def run(args: argparse.Namespace) -> int:
    """Run the trial and print its outcome, phase, steps and time."""
    # heavy imports (pybullet, trimesh) here, so `graspbench --help` starts fast
    from ..grasps import load_grasps
    from ..grippers import get_gripper
    from ..meshes import load_object_mesh
    from ..trial import TrialSettings, run_trial

    if args.record is not None:  # before the trial: a bad destination must not waste it
        check_output_file(args.record, option="--record")
    mesh = load_object_mesh(args.mesh, file_units=args.mesh_units)
    spec = get_gripper(args.gripper, grippers_dir=args.grippers)
    grasps = load_grasps(args.grasps)
    if grasps.gripper != spec.name:
        raise ValueError(
            f"{args.grasps}: grasps were planned for {grasps.gripper!r}, not {spec.name!r}"
        )
    if not 0 <= args.grasp_id < len(grasps):
        raise ValueError(
            f"--grasp-id: {args.grasp_id} is out of range (the set has {len(grasps)} grasps)"
        )
    E = np.eye(4) if args.pose_error is None else parse_pose_error(args.pose_error)
    T_w2o_gt = np.eye(4)
    T_w2o_est = T_w2o_gt @ E
    T_w2g = T_w2o_est @ grasps.T_o2g[args.grasp_id]
    settings = TrialSettings(protocol=args.protocol)
    result = run_trial(
        spec,
        mesh,
        T_w2o_gt,
        T_w2g,
        float(grasps.width_m[args.grasp_id]),
        settings=settings,
        record=args.record is not None,
    )
    if args.record is not None and result.recording is not None:
        result.recording.save_json(args.record)
    if args.json:
        d = result.to_json_dict()
        d.update(
            grasp_id=args.grasp_id,
            gripper=spec.name,
            gripper_model_source=spec.model_source,
            mesh=str(args.mesh),
            pose_error=args.pose_error,
            record=str(args.record) if args.record else None,
        )
        print(json.dumps(d))
    else:
        print(
            f"{args.mesh.name} / {spec.name} ({spec.model_source}) grasp {args.grasp_id}: "
            f"{result.outcome} (phase {result.phase}) after {result.n_steps} steps, "
            f"{result.sim_time_s:.2f} s simulated in {result.wall_time_s:.3f} s"
        )
        print(f"  {result.reason}")
        if args.record is not None:
            print(f"  recording ({len(result.recording or ())} samples): {args.record}")
    return 0
