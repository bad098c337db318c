"""A changed fast trial against today's, on the same grasps: speed ratio and outcome agreement
against the noise floor.

For each real object (YCB-V obj 2, 6, 14 by default) and each of the nine real grippers,
``--n`` antipodal grasps (seed 0, as ``trial_throughput.py``) run with the base fast settings
(``--base FIELD=VALUE ...``, default: the defaults) and with ``--set FIELD=VALUE ...`` applied,
alternating grasp by grasp in one process so the machine's load hits both alike. Printed per
gripper and overall: the CPU-time ratio base / variant, the share of grasps with the same
outcome, the share with the identical trial (outcome, phase, steps, motion), and
:func:`trial_throughput.agreement_table` with ``fast`` = the variant, ``reference`` = the base,
and the floor = the base against itself with every grasp shifted ``--perturb-m`` (default
1 um) along its closing axis (``--floor reference``: the reference protocol against itself, as
in ``trial_throughput.py --perturb-m``; slower). A change passes when its agreement with the
base is at most 1 point under the floor on every gripper.

A variant with other physics settings gets its own world (``get_world`` keys worlds by them);
engine parameters that PyBullet keeps per process (PYBULLET_PERFORMANCE.md) are not for this
script.

    .venv/bin/python benchmarks/trial_variants.py --base near_query=single --set near_query=staged
    .venv/bin/python benchmarks/trial_variants.py --set solver_iterations=50 --n 30
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from trial_throughput import (
    DEFAULT_PERTURB_M,
    TARGET_FLOOR_GAP,
    agreement_table,
    print_agreement_table,
)
from ycbv_slice import DATA, sample_pair, ycbv_mesh_path

from graspbench_core.grippers import GRIPPER_NAMES
from graspbench_core.meshes import load_object_mesh
from graspbench_core.physics_world import convex_decomposition, get_world
from graspbench_core.trial import run_trial
from graspbench_core.trial_settings import TrialSettings, reference_settings


def parse_set(items: list[str]) -> dict[str, Any]:
    """``FIELD=VALUE`` pairs as :class:`TrialSettings` overrides, typed like the field."""
    fields = {f.name: f for f in dataclasses.fields(TrialSettings)}
    out: dict[str, Any] = {}
    for item in items:
        name, _, raw = item.partition("=")
        if name not in fields or not raw:
            raise SystemExit(
                f"--set {item!r}: expected FIELD=VALUE with FIELD a TrialSettings field"
            )
        default = getattr(TrialSettings(), name)
        out[name] = raw if isinstance(default, str) else type(default)(float(raw))
    TrialSettings(**out)  # refuses bad values with the field's name
    return out


def _key(r: Any) -> tuple:
    d = r.displacement_m
    return r.outcome, r.phase, r.n_steps, round(d, 9) if np.isfinite(d) else None


def run_pair(
    oid: int,
    name: str,
    n: int,
    grippers_dir: Path,
    base_overrides: dict[str, Any],
    overrides: dict[str, Any],
    floor: str,
    perturb_m: float,
) -> dict[str, Any]:
    """Base and variant alternating, then the floor run, on one (object, gripper) pair."""
    pair = sample_pair(oid, name, n, grippers_dir)
    if isinstance(pair, str):
        return {"obj": oid, "gripper": name, "skipped": pair}
    mesh, spec, grasps = pair
    base = TrialSettings(**base_overrides)
    variant = dataclasses.replace(base, **overrides)
    for s in (base, variant):  # worlds are built once per worker, not part of a trial
        get_world(mesh, spec, s.physics)
    floor_settings = reference_settings(base) if floor == "reference" else base
    walls = collections.Counter()
    keys: dict[str, list[tuple]] = {"base": [], "variant": [], "floor": [], "floor_shifted": []}
    for i in range(len(grasps)):
        T, w = grasps.T_o2g[i], grasps.width_m[i]
        for label, s in (("base", base), ("variant", variant)):
            t = time.process_time()
            r = run_trial(spec, mesh, np.eye(4), T, w, settings=s)
            walls[label] += time.process_time() - t
            keys[label].append(_key(r))
    for label, shift in (("floor", 0.0), ("floor_shifted", perturb_m)):
        if label == "floor" and floor == "fast":
            keys["floor"] = keys["base"]
            continue
        poses = grasps.T_o2g.copy()
        poses[:, :3, 3] += shift * poses[:, :3, 0]
        for i in range(len(grasps)):
            r = run_trial(
                spec, mesh, np.eye(4), poses[i], grasps.width_m[i], settings=floor_settings
            )
            keys[label].append(_key(r))
    return {"obj": oid, "gripper": name, "n": len(grasps), "cpu": dict(walls), "keys": keys}


def report(results: list[dict[str, Any]], floor: str, perturb_m: float) -> None:
    """Speed ratio, same outcome / identical trial shares, and the floor table."""
    per: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    table_input = []
    for r in results:
        if "skipped" in r:
            continue
        k = r["keys"]
        for group in (r["gripper"], "all"):
            g = per[group]
            g["n"] += r["n"]
            g["base"] += r["cpu"]["base"]
            g["variant"] += r["cpu"]["variant"]
            g["same"] += sum(a[0] == b[0] for a, b in zip(k["base"], k["variant"], strict=True))
            g["identical"] += sum(a == b for a, b in zip(k["base"], k["variant"], strict=True))
        table_input.append(
            {
                "gripper": r["gripper"],
                "fast": {"outcomes": [x[0] for x in k["variant"]]},
                "reference": {"outcomes": [x[0] for x in k["base"]]},
                "perturbed": {"outcomes": [x[0] for x in k["floor_shifted"]]},
                "floor_base": [x[0] for x in k["floor"]],
            }
        )
    print("\nvariant vs base fast trial (CPU time, alternating per grasp):")
    print(f"  {'gripper':<16}{'n':>6}{'speed-up':>10}{'same outcome':>14}{'identical':>11}")
    for group in [g for g in per if g != "all"] + ["all"]:
        g = per[group]
        print(
            f"  {group:<16}{g['n']:>6}{g['base'] / g['variant']:>9.2f}x"
            f"{g['same'] / g['n']:>14.1%}{g['identical'] / g['n']:>11.1%}"
        )
    rows = agreement_table(table_input)
    if floor == "reference":  # the floor: the reference against the shifted reference
        floor_rows = agreement_table(
            [
                {**t, "fast": t["perturbed"], "reference": {"outcomes": t["floor_base"]}}
                for t in table_input
            ]
        )
        floors = {row["group"]: row["ref_vs_shifted_ref"] for row in floor_rows}
        for row in rows:
            row["ref_vs_shifted_ref"] = floors[row["group"]]
            row["difference"] = row["fast_vs_ref"] - row["ref_vs_shifted_ref"]
    for row in rows:  # a variant may agree better than the floor: only a shortfall fails
        row["within_1_point"] = bool(row["difference"] >= -TARGET_FLOOR_GAP)
    print(f"\n'fast vs ref' = variant vs base; 'ref vs shifted' = the {floor} protocol vs itself:")
    print_agreement_table(rows, perturb_m)
    verdict = all(row["within_1_point"] for row in rows)
    print(
        f"\nverdict: {'PASS' if verdict else 'FAIL'} (variant-vs-base agreement at most "
        f"{TARGET_FLOOR_GAP:.0%} under the floor, on every gripper)"
    )


def main() -> None:
    """A changed fast trial against today's: speed ratio, agreement against the floor."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", nargs="+", required=True, metavar="FIELD=VALUE")
    ap.add_argument(
        "--base", nargs="*", default=[], metavar="FIELD=VALUE", help="the base's overrides"
    )
    ap.add_argument("--objects", type=int, nargs="+", default=[2, 6, 14])
    ap.add_argument("--grippers", nargs="+", default=list(GRIPPER_NAMES))
    ap.add_argument("--n", type=int, default=30, help="grasps per (object, gripper)")
    ap.add_argument("--grippers-dir", type=Path, default=DATA / "grippers" / "burg_toolkit")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--floor", choices=("fast", "reference"), default="fast")
    ap.add_argument("--perturb-m", type=float, default=DEFAULT_PERTURB_M)
    args = ap.parse_args()
    overrides = parse_set(args.set)
    base_overrides = parse_set(args.base)
    for oid in args.objects:
        convex_decomposition(load_object_mesh(ycbv_mesh_path(oid)), name=f"obj_{oid:06d}")
    pairs = [(oid, name) for oid in args.objects for name in args.grippers]
    print(
        f"variant {overrides} against base {base_overrides or 'defaults'} on {len(pairs)} "
        f"pairs x {args.n} grasps, floor: {args.floor}"
    )
    ctx = multiprocessing.get_context("spawn")
    results = []
    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=ctx) as pool:
        futures = [
            pool.submit(
                run_pair,
                oid,
                name,
                args.n,
                args.grippers_dir,
                base_overrides,
                overrides,
                args.floor,
                args.perturb_m,
            )
            for oid, name in pairs
        ]
        for fut in futures:
            r = fut.result()
            results.append(r)
            if "skipped" not in r:
                c = r["cpu"]
                ratio = c["base"] / c["variant"]
                print(f"  obj {r['obj']:2d} {r['gripper']:15s} speed-up {ratio:5.2f}x", flush=True)
    report(results, args.floor, args.perturb_m)


if __name__ == "__main__":
    main()
