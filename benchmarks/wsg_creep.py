"""How far a WSG 50 lets a perfect box creep while it squeezes it in zero gravity (a PyBullet
contact artefact, measured before anything is changed).

``--n`` top grasps (seed 0) on a box of 0.6 x the gripper's maximum width x 5 cm x 8 cm, each
shifted up to 1 cm sideways and 1 cm in depth and turned up to 10 deg about its approach axis,
run with the reference protocol (the full 2 s close, gravity off) and recorded. Printed: the
object's motion in the world (mm) over the whole close and over its second half (the jaws have
stalled by then, the driver's travel there is printed: what moves then is creep), and the
reference's outcome agreement with itself on the grasps shifted 1 um along their closing axis.

    .venv/bin/python benchmarks/wsg_creep.py --n 30 [--opening full]
    .venv/bin/python benchmarks/wsg_creep.py --variant soft_pads   # a contact_variants.py change
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parent))
from contact_variants import VARIANTS, applied

from graspbench_core.grippers import get_gripper
from graspbench_core.transforms import make_transform
from graspbench_core.trial import run_trial
from graspbench_core.trial_recording import TrialFrame
from graspbench_core.trial_settings import TrialSettings, reference_settings

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
R_DOWN = np.diag([1.0, -1.0, -1.0])
"""Approach from above (z_g = -z_w), closing along world x."""


def creep_mm(frames: list[TrialFrame], close_time_s: float) -> tuple[float, float, float]:
    """Object motion in the world (mm) over the close, over its second half, and the driver's
    travel over the second half (mm or mrad: whether the jaws still moved)."""
    t = np.array([f.t_s for f in frames])
    t0 = next(f.t_s for f in frames if f.phase == "close")

    def at(when: float) -> TrialFrame:
        return frames[int(np.argmin(np.abs(t - when)))]

    start, mid, end = at(t0), at(t0 + close_time_s / 2), at(t0 + close_time_s)
    whole = float(np.linalg.norm(end.T_w2o[:3, 3] - start.T_w2o[:3, 3]))
    late = float(np.linalg.norm(end.T_w2o[:3, 3] - mid.T_w2o[:3, 3]))
    jaw = abs(float(end.joint_q[0] - mid.joint_q[0]))
    return 1000 * whole, 1000 * late, 1000 * jaw


def main() -> None:
    """WSG 50 on a box, gravity off: creep during the close, and the reference's floor."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--gripper", default="wsg_50")
    ap.add_argument("--opening", choices=("grasp_width", "full"), default="grasp_width")
    ap.add_argument("--grippers-dir", type=Path, default=DATA / "grippers" / "burg_toolkit")
    ap.add_argument("--variant", choices=VARIANTS, help="a contact_variants.py change")
    ap.add_argument("--stiffness", type=float, default=3e4, help="soft_pads: N/m")
    ap.add_argument("--damping", type=float, default=300.0, help="soft_pads: N s/m")
    args = ap.parse_args()
    with applied(args.variant, stiffness=args.stiffness, damping=args.damping):
        measure(args)


def measure(args: argparse.Namespace) -> None:
    """The grasps on the box, their creep and the reference's floor, printed."""
    spec = get_gripper(args.gripper, grippers_dir=args.grippers_dir)
    width = 0.6 * spec.max_width_m
    box = trimesh.creation.box(extents=[width, 0.05, 0.08])
    rng = np.random.default_rng(0)
    settings = reference_settings(TrialSettings(opening=args.opening))
    whole, late, gripped, same = [], [], [], 0
    for _ in range(args.n):
        yaw = np.radians(rng.uniform(-10.0, 10.0))
        c, s = np.cos(yaw), np.sin(yaw)
        R = R_DOWN @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        T = make_transform(R, (0.0, rng.uniform(-0.01, 0.01), rng.uniform(-0.01, 0.01)))
        frames: list[TrialFrame] = []
        r = run_trial(spec, box, np.eye(4), T, width, settings=settings, on_frame=frames.append)
        shifted = T.copy()
        shifted[:3, 3] += 1e-6 * T[:3, 0]
        r2 = run_trial(spec, box, np.eye(4), shifted, width, settings=settings)
        same += r.outcome == r2.outcome
        a, b, c = creep_mm(frames, settings.close_time_s)
        whole.append(a)
        late.append(b)
        gripped.append(c)
        print(
            f"  {r.outcome:10s} close {a:7.2f} mm, second half {b:7.2f} mm, "
            f"driver travel in the second half {c:6.3f} mm",
            flush=True,
        )
    for label, v in (
        ("whole close", whole),
        ("second half", late),
    ):
        print(
            f"{args.gripper} ({args.variant or 'today'}), {args.n} grasps, object motion over "
            f"the {label}: median "
            f"{np.median(v):.2f} mm, p90 {np.percentile(v, 90):.2f} mm, max {np.max(v):.2f} mm"
        )
    print(f"reference vs itself (1 um shift): {same}/{args.n} same outcome")


if __name__ == "__main__":
    main()
