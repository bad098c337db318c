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
        choices=("fast", "reference", "published_code"),
        default="fast",
        help="fast (default), the full-length reference protocol, or the published code's "
        "trial with its settings",
    )
    p.add_argument("--record", type=Path, default=None, help="write the recording (.json)")
    p.add_argument(
        "--video",
        type=Path,
        default=None,
        metavar="OUT.mp4",
        help="render the replay (GT green, estimate red outline, gripper, outcome and phase as "
        "captions) to an .mp4 or .gif, on the CPU",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)

    t = subparsers.add_parser(
        "tolerance",
        help="how far one grasp tolerates a pose error (a sweep of trials)",
        description=(
            "Run grasp K at the pose error scaled 0 ... --max-scale along its direction "
            "(--pose-error), or along one axis (--axis tx|ty|tz|rx|ry|rz up to --amplitude mm or "
            "deg), with the physical object at its true pose, and print each trial's outcome and "
            "up to where the grasp holds."
        ),
    )
    t.add_argument("--mesh", required=True, type=Path, help="object mesh (.ply/.obj/...)")
    t.add_argument(
        "--mesh-units", choices=("mm", "m"), default="mm", help="mesh file units (default mm)"
    )
    t.add_argument("--gripper", required=True, help="gripper name, e.g. franka")
    add_grippers_argument(t)
    t.add_argument("--grasps", required=True, type=Path, help="grasp set (.npz)")
    t.add_argument("--grasp-id", required=True, type=int, metavar="K", help="grasp index")
    t.add_argument(
        "--pose-error",
        default=None,
        metavar='"tx ty tz rx ry rz"',
        help="the error to scale (mm, degrees, object frame); or --axis",
    )
    t.add_argument("--axis", choices=("tx", "ty", "tz", "rx", "ry", "rz"), default=None)
    t.add_argument(
        "--amplitude", type=float, default=20.0, help="--axis: the largest error (mm or deg)"
    )
    t.add_argument("--steps", type=int, default=11, help="trials in the sweep (default 11)")
    t.add_argument(
        "--max-scale", type=float, default=2.0, help="--pose-error: largest multiple (default 2)"
    )
    t.add_argument("--json", action="store_true", help="print one JSON object")
    t.set_defaults(func=run_tolerance)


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


def _load(args: argparse.Namespace):
    """The mesh, gripper and grasp set of a ``trial`` / ``tolerance`` call, checked."""
    from ..grasps import load_grasps
    from ..grippers import get_gripper
    from ..meshes import load_object_mesh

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
    return mesh, spec, grasps


def run_tolerance(args: argparse.Namespace) -> int:
    """Run the sweep and print each trial and where the grasp stops holding."""
    from ..tolerance import axis_error, tolerance_sweep

    if (args.pose_error is None) == (args.axis is None):
        raise ValueError("tolerance: give --pose-error (the error to scale) or --axis")
    mesh, spec, grasps = _load(args)
    if args.axis is not None:
        error, along, max_scale = axis_error(args.axis, args.amplitude), args.axis, 1.0
    else:
        error, along = parse_pose_error(args.pose_error), "the estimate's error"
        max_scale = args.max_scale
    sweep = tolerance_sweep(
        spec,
        mesh,
        np.eye(4),
        grasps.T_o2g[args.grasp_id],
        float(grasps.width_m[args.grasp_id]),
        error,
        along=along,
        steps=args.steps,
        max_scale=max_scale,
    )
    if args.json:
        print(
            json.dumps(
                {
                    "grasp_id": args.grasp_id,
                    "gripper": spec.name,
                    "along": sweep.along,
                    "scales": sweep.scales,
                    "t_mm": sweep.t_mm,
                    "r_deg": sweep.r_deg,
                    "outcomes": sweep.outcomes,
                    "holds_up_to": sweep.holds_up_to,
                    "summary": sweep.summary(),
                }
            )
        )
        return 0
    for s, t_mm, r_deg, o in zip(
        sweep.scales, sweep.t_mm, sweep.r_deg, sweep.outcomes, strict=True
    ):
        print(f"  {s:5.2f}x  {t_mm:7.2f} mm  {r_deg:6.2f} deg  {o}")
    print(f"{args.mesh.name} / {spec.name} grasp {args.grasp_id}: {sweep.summary()}")
    return 0


def _write_video(args: argparse.Namespace, spec, mesh, result, T_w2o_est) -> None:
    """Render the trial's recording to ``args.video``."""
    from ..grippers.display import GripperDisplay
    from ..meshes import decimated
    from ..trial_story import story_reason, trial_story
    from ..video import VideoScene, replay_video

    frames = list(result.recording.frames()) if result.recording is not None else []
    if not frames:
        raise ValueError(f"--video {args.video}: the trial recorded no frames ({result.reason})")
    shown = decimated(mesh, 1500)
    display = GripperDisplay(spec, max_faces=1500)
    try:
        reason = story_reason(trial_story(frames, result), result.outcome) or result.reason
        replay_video(
            VideoScene(
                frames=frames,
                gt_mesh=shown,
                display=display,
                est_mesh=decimated(mesh, 400) if T_w2o_est is not None else None,
                T_w2o_est=T_w2o_est,
                outcome=result.outcome,
                reason=reason,
                title=f"{args.mesh.name} · {spec.display_name} · grasp {args.grasp_id}"
                + (f" · pose error {args.pose_error}" if args.pose_error else ""),
            ),
            args.video,
        )
    finally:
        display.close()


def run(args: argparse.Namespace) -> int:
    """Run the trial and print its outcome, phase, steps and time."""
    # heavy imports (pybullet, trimesh) here, so `graspbench --help` starts fast
    from ..trial import run_trial
    from ..trial_settings import trial_settings_from

    inputs = {"--mesh": args.mesh, "--grasps": args.grasps}
    if args.record is not None:  # before the trial: a bad destination must not waste it
        check_output_file(args.record, option="--record", inputs=inputs)
    if args.video is not None:
        inputs["--record"] = args.record
        check_output_file(args.video, option="--video", inputs=inputs)
        if args.video.suffix.lower() not in (".mp4", ".gif"):
            raise ValueError(f"--video {args.video}: expected a .mp4 or .gif file name")
    mesh, spec, grasps = _load(args)
    E = np.eye(4) if args.pose_error is None else parse_pose_error(args.pose_error)
    T_w2o_gt = np.eye(4)
    T_w2o_est = T_w2o_gt @ E
    T_w2g = T_w2o_est @ grasps.T_o2g[args.grasp_id]
    settings = trial_settings_from({"protocol": args.protocol})
    result = run_trial(
        spec,
        mesh,
        T_w2o_gt,
        T_w2g,
        float(grasps.width_m[args.grasp_id]),
        settings=settings,
        record=args.record is not None or args.video is not None,
    )
    if args.record is not None and result.recording is not None:
        result.recording.save_json(args.record)
    if args.video is not None:
        _write_video(args, spec, mesh, result, T_w2o_est if args.pose_error else None)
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
        if args.video is not None:
            print(f"  video: {args.video}")
    return 0
