"""Throughput of the fast trial against the full-length reference protocol, on the same grasps.

For each real object (YCB-V obj 2 cracker box, 6 tuna fish can, 14 mug by default) and each of
the nine real grippers (``../shared/data/grippers/burg_toolkit``), ``--n`` antipodal grasps are
sampled (seed 0) and every grasp is run with the fast protocol (world built once per
(object, gripper), restoreState resets, kinematic collision check, early stops) and with the
reference protocol (fresh world per trial, every phase at its full fixed duration, as in the
paper's code). Both protocols of one (object, gripper) pair run in the same worker process, one
after the other; ``--jobs`` spreads the pairs over processes (one core each).

Prints trials per second per core for both, their ratio and the outcome agreement, per gripper
and overall, plus the raw ``stepSimulation`` cost (time inside the physics steps) so the overhead
over pure physics is visible. Targets: ratio >= 5x, agreement >= 97%.

``--published`` also runs the published code's trial (``[trial] protocol = "published_code"``
with its settings: spawned at the grasp pose, every phase at its full length, a fresh world per
trial as it resets its simulation per grasp) on the same grasps and prints the fast trial's speed
against it, per (object, gripper) pair, per gripper and overall (targets: >= 7x overall, every pair
>= 4x); ``--collision-free`` samples the grasps with the sampler's collision checks (the grasps a
timing comparison should use: a collision ends both protocols at once).

``--perturb-m D`` also runs the reference a second time with every grasp shifted by ``D`` metres
along its closing axis (default 1 micrometre when given without a value) and prints how often the
reference agrees with itself: the noise floor of the physics. A grasp whose reference outcome
flips under a micrometre is on a knife edge; no protocol whose trajectory differs from the
reference's at all can be expected to match it there. The fast protocol's agreement on the
remaining (reproducible) grasps is printed too.

    .venv/bin/python benchmarks/trial_throughput.py --jobs 2           # 3 objects x 9 x 100
    .venv/bin/python benchmarks/trial_throughput.py --jobs 2 --perturb-m   # + noise floor
    .venv/bin/python benchmarks/trial_throughput.py --n 12             # a quicker look
"""

from __future__ import annotations

import argparse
import collections
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling ycbv_slice
from ycbv_slice import DATA, sample_pair, ycbv_mesh_path

from graspbench_core.grippers import GRIPPER_NAMES
from graspbench_core.meshes import load_object_mesh
from graspbench_core.physics_world import convex_decomposition
from graspbench_core.trial import run_trial
from graspbench_core.trial_settings import (
    TrialSettings,
    published_code_settings,
    reference_settings,
)

TARGET_RATIO = 5.0
TARGET_AGREEMENT = 0.97
TARGET_PUBLISHED_RATIO = 7.0
TARGET_PUBLISHED_PAIR_RATIO = 4.0
TARGET_FLOOR_GAP = 0.01
"""Fast-vs-reference agreement within 1 point of the reference's own
self-agreement under the shift, per gripper."""
DEFAULT_PERTURB_M = 1e-6
FLOOR_COLUMNS = ("group", "n", "fast_vs_ref", "ref_vs_shifted_ref", "difference", "within_1_point")
"""The columns of :func:`agreement_table`."""


def run_pair(
    oid: int,
    name: str,
    n: int,
    grippers_dir: Path,
    perturb_m: float,
    published: bool = False,
    collision_free: bool = False,
) -> dict[str, Any]:
    """Both protocols (and the perturbed reference, the published code's trial, if asked) on
    one (object, gripper) pair."""
    pair = sample_pair(oid, name, n, grippers_dir, collision_free=collision_free)
    if isinstance(pair, str):
        return {"obj": oid, "gripper": name, "skipped": pair}
    mesh, spec, grasps = pair
    runs: list[tuple[str, TrialSettings, float]] = [
        ("fast", TrialSettings(), 0.0),
        ("reference", reference_settings(), 0.0),
    ]
    if perturb_m > 0:
        runs.append(("perturbed", reference_settings(), perturb_m))
    if published:
        runs.append(("published", published_code_settings(), 0.0))
    out: dict[str, Any] = {"obj": oid, "gripper": name, "n": len(grasps)}
    for label, settings, shift_m in runs:
        poses = grasps.T_o2g.copy()
        poses[:, :3, 3] += shift_m * poses[:, :3, 0]  # along the closing axis x_g
        t0 = time.perf_counter()
        res = [
            run_trial(spec, mesh, np.eye(4), poses[i], grasps.width_m[i], settings=settings)
            for i in range(len(grasps))
        ]
        out[label] = {
            "wall": time.perf_counter() - t0,
            "step": sum(r.step_time_s for r in res),
            "steps": sum(r.n_steps for r in res),
            "outcomes": [r.outcome for r in res],
            "reasons": [r.reason for r in res],
        }
    return out


def main() -> None:
    """Fast trial vs full-length reference: trials/s per core, ratio, agreement."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", type=int, nargs="+", default=[2, 6, 14])
    ap.add_argument("--grippers", nargs="+", default=list(GRIPPER_NAMES))
    ap.add_argument("--n", type=int, default=100, help="grasps per (object, gripper)")
    ap.add_argument("--grippers-dir", type=Path, default=DATA / "grippers" / "burg_toolkit")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (one core each)")
    ap.add_argument(
        "--perturb-m",
        type=float,
        nargs="?",
        const=DEFAULT_PERTURB_M,
        default=0.0,
        help="also run the reference with every grasp shifted this far (metres; default "
        f"{DEFAULT_PERTURB_M:g} when given without a value): the physics' noise floor",
    )
    ap.add_argument("--published", action="store_true", help="also time the published code's trial")
    ap.add_argument(
        "--collision-free", action="store_true", help="sample collision-free grasps only"
    )
    args = ap.parse_args()

    for oid in args.objects:  # the decompositions are cached once, not part of a trial
        t = time.perf_counter()
        convex_decomposition(load_object_mesh(ycbv_mesh_path(oid)), name=f"obj_{oid:06d}")
        print(f"obj {oid}: convex decomposition ready in {time.perf_counter() - t:.2f} s")
    pairs = [(oid, name) for oid in args.objects for name in args.grippers]
    print(f"{len(pairs)} (object, gripper) pairs on {args.jobs} process(es)", flush=True)

    results: list[dict[str, Any]] = []
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=ctx) as pool:
        futures = [
            pool.submit(
                run_pair,
                oid,
                name,
                args.n,
                args.grippers_dir,
                args.perturb_m,
                args.published,
                args.collision_free,
            )
            for oid, name in pairs
        ]
        for fut in futures:
            r = fut.result()
            results.append(r)
            if "skipped" in r:
                print(f"obj {r['obj']:2d} {r['gripper']:15s} skipped: {r['skipped']}", flush=True)
                continue
            f, ref, n = r["fast"], r["reference"], r["n"]
            agree = sum(a == b for a, b in zip(f["outcomes"], ref["outcomes"], strict=True))
            fc = collections.Counter(f["outcomes"])
            line = (
                f"obj {r['obj']:2d} {r['gripper']:15s} n={n:3d}  fast {n / f['wall']:7.2f}/s  "
                f"ref {n / ref['wall']:6.2f}/s  ratio {ref['wall'] / f['wall']:5.2f}x  "
                f"agreement {agree / n:6.1%}"
            )
            if "perturbed" in r:
                same = sum(
                    a == b for a, b in zip(ref["outcomes"], r["perturbed"]["outcomes"], strict=True)
                )
                line += f"  ref vs perturbed ref {same / n:6.1%}"
            if "published" in r:
                line += f"  published {r['published']['wall'] / f['wall']:5.2f}x slower"
            print(f"{line}  fast outcomes {dict(fc)}", flush=True)
    report(results, args.perturb_m)
    if args.published:
        report_published(results)


def report_published(results: list[dict[str, Any]]) -> None:
    """The fast trial's speed against the published code's trial on the same grasps."""
    done = [r for r in results if "skipped" not in r and "published" in r]
    if not done:
        return
    print("\nfast trial vs the published code's trial (same grasps, wall time, one core each):")
    walls: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    for r in done:
        walls[r["gripper"]].update(
            fast=r["fast"]["wall"], published=r["published"]["wall"], n=r["n"]
        )
    for name, w in walls.items():
        print(
            f"  {name:15s} n={w['n']:4d}  published {w['n'] / w['published']:6.2f} trials/s  "
            f"ratio {w['published'] / w['fast']:5.2f}x"
        )
    fast = sum(r["fast"]["wall"] for r in done)
    pub = sum(r["published"]["wall"] for r in done)
    worst = min(done, key=lambda r: r["published"]["wall"] / r["fast"]["wall"])
    worst_ratio = worst["published"]["wall"] / worst["fast"]["wall"]
    print(
        f"  all: {pub / fast:.2f}x (target >= {TARGET_PUBLISHED_RATIO:.0f}x); slowest pair "
        f"obj {worst['obj']} {worst['gripper']}: {worst_ratio:.2f}x (target every pair >= "
        f"{TARGET_PUBLISHED_PAIR_RATIO:.0f}x)"
    )


def agreement_table(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Agreement against the noise floor, one row per gripper then ``all``.

    ``fast_vs_ref``: share of grasps where the fast protocol's outcome equals the reference's;
    ``ref_vs_shifted_ref``: share where the reference agrees with itself on the grasp shifted
    ``--perturb-m`` along its closing axis (NaN when it was not run); ``difference``: the first
    minus the second (negative: the fast protocol is less reproducible than the physics
    allows); ``within_1_point``: ``|difference| <= 1`` point (None without the floor).
    """
    counts: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    for r in results:
        if "skipped" in r:
            continue
        fast, ref = r["fast"]["outcomes"], r["reference"]["outcomes"]
        shifted = r["perturbed"]["outcomes"] if "perturbed" in r else None
        for group in (r["gripper"], "all"):
            c = counts[group]
            c["n"] += len(ref)
            c["agree"] += sum(a == b for a, b in zip(fast, ref, strict=True))
            if shifted is not None:
                c["floor_n"] += len(ref)
                c["floor"] += sum(a == b for a, b in zip(ref, shifted, strict=True))
    rows = []
    for group in [g for g in counts if g != "all"] + (["all"] if "all" in counts else []):
        c = counts[group]
        agree = c["agree"] / c["n"]
        floor = c["floor"] / c["floor_n"] if c["floor_n"] else float("nan")
        diff = agree - floor
        rows.append(
            {
                "group": group,
                "n": c["n"],
                "fast_vs_ref": agree,
                "ref_vs_shifted_ref": floor,
                "difference": diff,
                # counts over the same n: 3 of 300 is exactly 1 point, not a rounding error over
                "within_1_point": None
                if np.isnan(diff)
                else bool(abs(diff) <= TARGET_FLOOR_GAP + 1e-9),
            }
        )
    return rows


def print_agreement_table(rows: list[dict[str, Any]], perturb_m: float) -> None:
    """:func:`agreement_table` as text."""
    print(
        f"\nagreement against the noise floor (reference vs itself, grasps shifted "
        f"{perturb_m * 1e6:g} um; target: difference within {TARGET_FLOOR_GAP:.0%} per gripper):"
    )
    print(f"  {'gripper':<16}{'n':>6}{'fast vs ref':>13}{'ref vs shifted':>16}{'diff':>9}  ok")
    for r in rows:
        ok = {None: "-", True: "yes", False: "NO"}[r["within_1_point"]]
        floor = "-" if np.isnan(r["ref_vs_shifted_ref"]) else f"{r['ref_vs_shifted_ref']:.1%}"
        diff = "-" if np.isnan(r["difference"]) else f"{100 * r['difference']:+.1f} pt"
        print(f"  {r['group']:<16}{r['n']:>6}{r['fast_vs_ref']:>13.1%}{floor:>16}{diff:>9}  {ok}")


def report(results: list[dict[str, Any]], perturb_m: float) -> None:
    """Totals per gripper and overall, the raw physics cost and the disagreements."""
    done = [r for r in results if "skipped" not in r]
    per_gripper: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    totals: collections.Counter = collections.Counter()
    pairs: collections.Counter = collections.Counter()
    disagreements = []
    for r in done:
        f, ref = r["fast"], r["reference"]
        rec = collections.Counter(
            n=r["n"],
            fast_wall=f["wall"],
            ref_wall=ref["wall"],
            fast_step=f["step"],
            ref_step=ref["step"],
            fast_steps=f["steps"],
            ref_steps=ref["steps"],
        )
        for i, (a, b) in enumerate(zip(f["outcomes"], ref["outcomes"], strict=True)):
            stable = "perturbed" not in r or r["perturbed"]["outcomes"][i] == b
            rec["agree"] += a == b
            rec["stable"] += stable
            rec["stable_agree"] += stable and a == b
            if a != b:
                pairs[(a, b)] += 1
                disagreements.append(
                    (r["obj"], r["gripper"], i, a, b, f["reasons"][i], ref["reasons"][i])
                )
        totals.update(rec)
        per_gripper[r["gripper"]].update(rec)

    print("\nper gripper (all objects):")
    for name, g in per_gripper.items():
        floor = f"  ref vs perturbed ref {g['stable'] / g['n']:6.1%}" if perturb_m > 0 else ""
        print(
            f"  {name:15s} n={g['n']:4d}  fast {g['n'] / g['fast_wall']:7.2f} trials/s  "
            f"ref {g['n'] / g['ref_wall']:6.2f} trials/s  "
            f"ratio {g['ref_wall'] / g['fast_wall']:5.2f}x  "
            f"agreement {g['agree'] / g['n']:6.1%}{floor}"
        )
    n = totals["n"]
    if n == 0:
        print("\nno grasps were run (every pair was skipped)")
        return
    ratio = totals["ref_wall"] / totals["fast_wall"]
    agreement = totals["agree"] / n
    print(f"\nall: {n} grasps (one process = one core; walls summed over processes)")
    print(f"  fast      {n / totals['fast_wall']:8.2f} trials/s per core")
    print(f"  reference {n / totals['ref_wall']:8.2f} trials/s per core")
    print(f"  ratio     {ratio:8.2f}x   (target >= {TARGET_RATIO:.0f}x)")
    print(f"  agreement {agreement:8.1%}   (target >= {TARGET_AGREEMENT:.0%})")
    if perturb_m > 0:
        print_agreement_table(agreement_table(results), perturb_m)
        stable = totals["stable"]
        stable_agreement = totals["stable_agree"] / max(stable, 1)
        print(
            f"  noise floor: the reference agrees with itself (grasps shifted "
            f"{perturb_m * 1e6:g} um) on {stable / n:6.1%} of the grasps; on those "
            f"{stable} reproducible grasps the fast protocol agrees {stable_agreement:6.1%}"
        )
    for proto, key in (("fast", "fast"), ("reference", "ref")):
        wall, step, steps = totals[f"{key}_wall"], totals[f"{key}_step"], totals[f"{key}_steps"]
        print(
            f"  raw stepSimulation, {proto:9s}: {steps / n:6.0f} steps/trial, "
            f"{1e6 * step / max(steps, 1):6.1f} us/step, {step / n * 1000:7.1f} ms/trial of "
            f"{wall / n * 1000:7.1f} ms/trial wall ({wall / max(step, 1e-12):4.2f}x pure physics)"
        )
    if disagreements:
        print(f"\n{len(disagreements)} disagreements, by (fast, reference) outcome:")
        for (a, b), k in pairs.most_common():
            print(f"  {k:4d}  fast {a:10s} reference {b}")
        print("first 30 (obj, gripper, grasp, fast, reference):")
        for d in disagreements[:30]:
            print(f"  obj {d[0]} {d[1]} #{d[2]}: {d[3]} ({d[5]}) vs {d[4]} ({d[6]})")
    print(
        "\nverdict: ratio "
        + ("meets" if ratio >= TARGET_RATIO else "MISSES")
        + " the target, agreement "
        + ("meets" if agreement >= TARGET_AGREEMENT else "MISSES")
        + " the target (timings on a shared 2-core machine are noisy)"
    )


if __name__ == "__main__":
    main()
