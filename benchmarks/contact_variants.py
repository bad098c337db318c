"""Contact and control changes against the physics' own noise floor.

Each variant changes the contact model or the closing control of today's trial, applied in
this process only (the library is not changed; a variant that wins is then built into it):

``object_anchor``
    friction anchors on the object too (today only the gripper's links have them);
``soft_pads``
    an explicit contact stiffness and damping on the finger links (``--stiffness``,
    ``--damping``; today PyBullet's rigid, ERP-corrected contacts);
``position_close``
    the close as a force-limited position target (the fully closed driver position at the
    closing speed) instead of a force-limited velocity;
``rest_hold``
    once the jaws have stalled on the object, the driver position-controlled where it stands
    (the closing force only as its limit) instead of still driving at the closing speed: a rest
    without motor chatter, but also without the squeeze (the jaws no longer push closed).

For each real object (YCB-V obj 2, 6, 14) and gripper, ``--n`` antipodal grasps (seed 0, as
``trial_throughput.py``) run with the reference protocol (full-length phases, fresh world per
trial): today's trial and each variant, each on the grasp and on the grasp shifted 1 um along
its closing axis. Today's successes also run with the knife-edge check's perturbations
(``protocol.perturbed_poses``, 0.5 mm / 0.5 deg); those that stay successes are the *robust*
grasps. Printed per gripper and overall: the reference's self-agreement today and with the
variant (higher: less chaos), their difference, the variant's agreement with today's trial,
and the share of robust grasps whose outcome the variant keeps. A variant is worth adopting
when it raises the self-agreement and keeps every robust grasp's outcome.

    .venv/bin/python benchmarks/contact_variants.py --jobs 2
    .venv/bin/python benchmarks/contact_variants.py --variants soft_pads --stiffness 1e5 --n 10
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import multiprocessing
import sys
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as pb

import graspbench_core.physics_world as world_module
import graspbench_core.trial as trial_module

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling ycbv_slice
from ycbv_slice import DATA, sample_pair

from graspbench_core.grippers.pybullet_model import GripperModel
from graspbench_core.physics_world import PhysicsWorld
from graspbench_core.protocol import perturbed_poses
from graspbench_core.trial import run_trial
from graspbench_core.trial_settings import TrialSettings, reference_settings

VARIANTS = ("object_anchor", "soft_pads", "position_close", "rest_hold")
SHIFT_M = 1e-6
"""The noise floor's shift along the closing axis (as ``trial_throughput.py --perturb-m``)."""


@contextlib.contextmanager
def applied(variant: str | None, *, stiffness: float, damping: float) -> Iterator[None]:
    """Today's trial changed by ``variant`` while the block runs (``None``: unchanged)."""
    if variant is None:
        yield
        return
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; expected one of {VARIANTS}")
    saved_world = trial_module.PhysicsWorld
    saved_close = GripperModel.drive_close
    saved_slave = GripperModel.slave_followers

    class VariantWorld(PhysicsWorld):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            c = self.client
            if variant == "object_anchor":
                pb.changeDynamics(self.object, -1, frictionAnchor=True, physicsClientId=c)
            elif variant == "soft_pads":
                for link in self.gripper.link_to_finger:
                    pb.changeDynamics(
                        self.gripper.body,
                        link,
                        contactStiffness=stiffness,
                        contactDamping=damping,
                        physicsClientId=c,
                    )

    def position_close(self: GripperModel) -> None:
        pb.setJointMotorControl2(
            self.body,
            self.driver_index,
            pb.POSITION_CONTROL,
            targetPosition=self.spec.driver_closed_q,
            force=self.spec.closing_force_n,
            maxVelocity=self.spec.closing_speed,
            physicsClientId=self.client,
        )

    base = TrialSettings()
    window = base.steps(base.stall_window_s)  # 12 steps: two consecutive 0.05 s windows compared
    stall_dq = base.stall_speed_fraction * window * base.time_step_s

    def slave_and_rest(self: GripperModel) -> None:
        """Before every step: once the driver has stalled in the close (armed by
        :func:`close_and_arm`), hold it where it stands; before the close, as today."""
        saved_slave(self)
        state = getattr(self, "_rest", None)
        if state is None or state["held"]:
            return
        hist = state["q"]
        hist.append(self.driver_q())
        if len(hist) > 2 * window:
            moved = abs(sum(hist[-window:]) - sum(hist[-2 * window : -window])) / window
            if moved < stall_dq * self.spec.closing_speed:
                self.hold_driver(hist[-1])
                state["held"] = True

    def close_and_arm(self: GripperModel) -> None:
        saved_close(self)
        self._rest = {"q": [], "held": False}  # a fresh gripper per reference trial

    # the trial builds reference worlds itself and fast ones through the world cache
    trial_module.PhysicsWorld = world_module.PhysicsWorld = VariantWorld
    if variant == "position_close":
        GripperModel.drive_close = position_close
    if variant == "rest_hold":
        GripperModel.drive_close = close_and_arm
        GripperModel.slave_followers = slave_and_rest
    try:
        yield
    finally:
        trial_module.PhysicsWorld = world_module.PhysicsWorld = saved_world
        GripperModel.drive_close = saved_close
        GripperModel.slave_followers = saved_slave


def run_pair(
    oid: int, name: str, n: int, variants: list[str], grippers_dir: Path, opts: dict[str, float]
) -> dict[str, Any]:
    """Today's reference trial and every variant on one (object, gripper) pair."""
    pair = sample_pair(oid, name, n, grippers_dir)
    if isinstance(pair, str):
        return {"obj": oid, "gripper": name, "skipped": pair}
    mesh, spec, grasps = pair
    settings = reference_settings(TrialSettings())
    eye = np.eye(4)

    def outcomes(variant: str | None, poses: list[np.ndarray], ids: list[int]) -> list[str]:
        with applied(variant, **opts):
            return [
                run_trial(spec, mesh, eye, T, grasps.width_m[i], settings=settings).outcome
                for T, i in zip(poses, ids, strict=True)
            ]

    ids = list(range(len(grasps)))
    shifted = []
    for i in ids:
        T = grasps.T_o2g[i].copy()
        T[:3, 3] += SHIFT_M * T[:3, 0]
        shifted.append(T)
    out: dict[str, Any] = {"obj": oid, "gripper": name, "n": len(ids), "cpu": {}}
    for label in (None, *variants):
        t = time.process_time()
        out[label or "today"] = {
            "outcomes": outcomes(label, list(grasps.T_o2g), ids),
            "shifted": outcomes(label, shifted, ids),
        }
        out["cpu"][label or "today"] = time.process_time() - t
    tol = TrialSettings()
    succ = [i for i in ids if out["today"]["outcomes"][i] == "success"]
    robust = []
    for i in succ:
        poses = perturbed_poses(
            grasps.T_o2g[i], shift_m=tol.robust_shift_m, turn_deg=tol.robust_turn_deg
        )
        if all(o == "success" for o in outcomes(None, poses, [i] * len(poses))):
            robust.append(i)
    out["robust"] = robust
    return out


def _same(a: list[str], b: list[str]) -> int:
    return sum(x == y for x, y in zip(a, b, strict=True))


def summary(results: list[dict[str, Any]], variants: list[str]) -> list[dict[str, Any]]:
    """Per (gripper or ``all``, variant): self-agreement today and with the variant, their
    difference, agreement with today, robust grasps kept."""
    c: dict[tuple[str, str], collections.Counter] = collections.defaultdict(collections.Counter)
    for r in results:
        if "skipped" in r:
            continue
        today = r["today"]
        for v in variants:
            var = r[v]
            for g in (r["gripper"], "all"):
                k = c[(g, v)]
                k["n"] += r["n"]
                k["floor_today"] += _same(today["outcomes"], today["shifted"])
                k["floor_variant"] += _same(var["outcomes"], var["shifted"])
                k["agree"] += _same(var["outcomes"], today["outcomes"])
                k["robust"] += len(r["robust"])
                k["robust_kept"] += sum(var["outcomes"][i] == "success" for i in r["robust"])
                k["cpu_today"] += r["cpu"]["today"]
                k["cpu_variant"] += r["cpu"][v]
    rows = []
    for (g, v), k in sorted(c.items(), key=lambda kv: (kv[0][0] == "all", kv[0])):
        rows.append(
            {
                "group": g,
                "variant": v,
                "n": k["n"],
                "floor_today": k["floor_today"] / k["n"],
                "floor_variant": k["floor_variant"] / k["n"],
                "floor_gain": (k["floor_variant"] - k["floor_today"]) / k["n"],
                "agree_with_today": k["agree"] / k["n"],
                "robust": k["robust"],
                "robust_kept": k["robust_kept"] / k["robust"] if k["robust"] else float("nan"),
                "cpu_ratio": k["cpu_today"] / max(k["cpu_variant"], 1e-9),
            }
        )
    return rows


def main() -> None:
    """Run the variants and print the self-agreement table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS))
    ap.add_argument("--objects", type=int, nargs="+", default=[2, 6, 14])
    ap.add_argument(
        "--grippers", nargs="+", default=["wsg_50", "wsg_32", "robotiq_2f_140", "franka"]
    )
    ap.add_argument("--n", type=int, default=30, help="grasps per (object, gripper)")
    ap.add_argument("--stiffness", type=float, default=3e4, help="soft_pads: N/m")
    ap.add_argument("--damping", type=float, default=300.0, help="soft_pads: N s/m")
    ap.add_argument("--grippers-dir", type=Path, default=DATA / "grippers" / "burg_toolkit")
    ap.add_argument("--jobs", type=int, default=1)
    args = ap.parse_args()
    opts = {"stiffness": args.stiffness, "damping": args.damping}
    pairs = [(o, g) for o in args.objects for g in args.grippers]
    print(
        f"{len(pairs)} (object, gripper) pairs x {args.n} grasps, reference protocol, variants "
        f"{', '.join(args.variants)} (soft_pads: {args.stiffness:g} N/m, {args.damping:g} N s/m)"
        f", on {args.jobs} process(es)",
        flush=True,
    )
    ctx = multiprocessing.get_context("spawn")
    results = []
    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=ctx) as pool:
        futs = [
            pool.submit(run_pair, o, g, args.n, args.variants, args.grippers_dir, opts)
            for o, g in pairs
        ]
        for f in futs:
            r = f.result()
            results.append(r)
            if "skipped" in r:
                print(f"obj {r['obj']:2d} {r['gripper']:15s} skipped", flush=True)
                continue
            line = ", ".join(
                f"{v} {_same(r[v]['outcomes'], r[v]['shifted']) / r['n']:.0%}"
                for v in ("today", *args.variants)
            )
            print(
                f"obj {r['obj']:2d} {r['gripper']:15s} n={r['n']:3d} robust {len(r['robust']):3d}"
                f"  self-agreement: {line}",
                flush=True,
            )
    print(
        "\nself-agreement under a 1 um shift (reference protocol), today vs the variant; "
        "agreement with today; robust grasps (0.5 mm / 0.5 deg) whose success the variant keeps:"
    )
    print(
        f"  {'gripper':<16}{'variant':<16}{'n':>5}{'today':>8}{'variant':>9}{'gain':>9}"
        f"{'agree':>8}{'robust':>8}{'kept':>8}{'speed':>7}"
    )
    for row in summary(results, args.variants):
        print(
            f"  {row['group']:<16}{row['variant']:<16}{row['n']:>5}{row['floor_today']:>8.1%}"
            f"{row['floor_variant']:>9.1%}{100 * row['floor_gain']:>+7.1f}pt"
            f"{row['agree_with_today']:>8.1%}{row['robust']:>8}{row['robust_kept']:>8.1%}"
            f"{row['cpu_ratio']:>6.2f}x"
        )


if __name__ == "__main__":
    main()
