"""Where a fast trial's time goes, per gripper, against the 20 trials/s/core target.

For each real object (YCB-V obj 2 cracker box, 6 tuna fish can, 14 mug by default) and each of
the nine real grippers, ``--n`` antipodal grasps (seed 0, as ``trial_throughput.py``) are run
with the fast protocol twice, alternating grasp by grasp in one process:

- **plain**: nothing measured but the trial's CPU time (``time.process_time``: trials/s/core
  on a shared machine), wall time and ``step_time_s``;
- **profiled**: every ``pybullet`` function wrapped with a timer (``getClosestPoints`` split by
  what it asks: the approach's penetration checks at 0 m, the touching checks at
  ``contact_distance_m``, the 'near' query at ``far_from_object_m``), and the contact points of
  the world counted after each step (that count's own time is left out). What is not inside a
  PyBullet call is the trial's Python (checks, bookkeeping).

Per gripper it prints trials/s/core, its ratio to the 20 trials/s/core target, ms per trial
inside stepSimulation / closest-point queries / other PyBullet calls / Python, steps per trial,
us per step and contact points per step, and, below the target, the measured reason (how many
trials/s stepSimulation alone would allow).

``--hulls`` also measures how far the object's refitted hulls stand outside / inside the mesh
surface (mm; samples on the union's boundary, :func:`graspbench_core.hull_fit
.hull_surface_distances`), for today's hulls and for hulls capped at ``--caps`` vertices.

    .venv/bin/python benchmarks/trial_profile.py --n 20
    .venv/bin/python benchmarks/trial_profile.py --hulls --n 0      # the hull distances only
"""

from __future__ import annotations

import argparse
import collections
import functools
import inspect
import multiprocessing
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as pb
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling ycbv_slice
from ycbv_slice import DATA, sample_pair, ycbv_mesh_path

from graspbench_core.grippers import GRIPPER_NAMES
from graspbench_core.hull_fit import (
    cap_hull,
    distance_outside_hulls,
    hull_surface_distances,
    read_hulls,
)
from graspbench_core.meshes import load_object_mesh
from graspbench_core.physics_world import convex_decomposition, get_world
from graspbench_core.trial import run_trial
from graspbench_core.trial_settings import TrialSettings

TARGET_TRIALS_PER_S = 20.0
"""The fast trial at >= 20 trials/s/core over the nine real grippers."""
BUCKETS = ("step", "closest_penetration", "closest_touching", "closest_near", "pybullet_other")


class _Profiler:
    """Wraps every ``pybullet`` function with a timer while active (one process)."""

    def __init__(self, settings: TrialSettings) -> None:
        self.s = settings
        self.t: collections.Counter[str] = collections.Counter()
        self.contacts = 0
        self._saved: dict[str, Callable[..., Any]] = {}

    def _bucket(self, name: str, args: tuple, kwargs: dict) -> str:
        if name == "stepSimulation":
            return "step"
        if name == "getClosestPoints":
            d = args[2] if len(args) > 2 else kwargs.get("distance", 0.0)
            if d <= 0.0:
                return "closest_penetration"
            if d <= self.s.contact_distance_m:
                return "closest_touching"
            return "closest_near"
        return "pybullet_other"

    def __enter__(self) -> _Profiler:
        self._saved = dict(inspect.getmembers(pb, inspect.isbuiltin))
        for name, fn in self._saved.items():
            setattr(pb, name, self._wrap(name, fn))
        return self

    def _wrap(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        count_contacts = self._saved["getContactPoints"]
        perf = time.perf_counter

        @functools.wraps(fn)
        def timed(*args: Any, **kwargs: Any) -> Any:
            t = perf()
            out = fn(*args, **kwargs)
            self.t[self._bucket(name, args, kwargs)] += perf() - t
            if name == "stepSimulation":
                t = perf()
                client = kwargs.get("physicsClientId", 0)
                self.contacts += len(count_contacts(physicsClientId=client))
                self.t["counting"] += perf() - t
            return out

        return timed

    def __exit__(self, *exc: object) -> None:
        for name, fn in self._saved.items():
            setattr(pb, name, fn)


def profile_pair(oid: int, name: str, n: int, grippers_dir: Path) -> dict[str, Any]:
    """Plain and profiled fast trials, alternating, on one (object, gripper) pair."""
    pair = sample_pair(oid, name, n, grippers_dir)
    if isinstance(pair, str):
        return {"obj": oid, "gripper": name, "skipped": pair}
    mesh, spec, grasps = pair
    settings = TrialSettings()
    get_world(mesh, spec, settings.physics)  # built once per worker, not part of a trial
    plain: collections.Counter[str] = collections.Counter()
    prof = _Profiler(settings)
    outcomes: list[tuple[str, str]] = []
    for i in range(len(grasps)):
        args = (spec, mesh, np.eye(4), grasps.T_o2g[i], grasps.width_m[i])
        t = time.process_time()
        r = run_trial(*args, settings=settings)
        plain["cpu"] += time.process_time() - t
        plain["wall"] += r.wall_time_s
        plain["step"] += r.step_time_s
        plain["steps"] += r.n_steps
        with prof:
            t = time.perf_counter()
            rp = run_trial(*args, settings=settings)
            prof.t["wall"] += time.perf_counter() - t
        outcomes.append((r.outcome, rp.outcome))
    return {
        "obj": oid,
        "gripper": name,
        "n": len(grasps),
        "plain": dict(plain),
        "profiled": dict(prof.t),
        "contacts": prof.contacts,
        "same_outcomes": sum(a == b for a, b in outcomes),
    }


def _breakdown(g: collections.Counter) -> dict[str, float]:
    """ms per trial per bucket of the profiled runs, Python = the rest of the wall time."""
    n = g["n"]
    wall = g["p_wall"] - g["p_counting"]
    ms = {b: 1000 * g[f"p_{b}"] / n for b in BUCKETS}
    ms["python"] = 1000 * wall / n - sum(ms.values())
    ms["wall"] = 1000 * wall / n
    return ms


def report(results: list[dict[str, Any]]) -> None:
    """The per-gripper table, the overall figure and the reasons below the target."""
    per: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    for r in results:
        if "skipped" in r:
            continue
        for group in (r["gripper"], "all"):
            g = per[group]
            g["n"] += r["n"]
            g["same"] += r["same_outcomes"]
            g["contacts"] += r["contacts"]
            for k, v in r["plain"].items():
                g[k] += v
            for k, v in r["profiled"].items():
                g[f"p_{k}"] += v
    if not per:
        print("no trials were run")
        return
    print(
        "\nfast trial, ms per trial (profiled runs; Python = wall minus every PyBullet call):\n"
        f"  {'gripper':<15}{'n':>5}{'trials/s':>9}{'/target':>8}{'step':>7}{'closest':>8}"
        f"{'(pen/touch/near)':>18}{'pb other':>9}{'python':>7}{'steps':>7}{'us/step':>8}"
        f"{'contacts':>9}"
    )
    reasons = []
    for group in [k for k in per if k != "all"] + ["all"]:
        g = per[group]
        n = g["n"]
        rate = n / g["cpu"]
        ms = _breakdown(g)
        closest = ms["closest_penetration"] + ms["closest_touching"] + ms["closest_near"]
        split = (
            f"{ms['closest_penetration']:.1f}/{ms['closest_touching']:.1f}/{ms['closest_near']:.1f}"
        )
        steps = g["steps"] / n
        us_step = 1e6 * g["step"] / max(g["steps"], 1)
        per_step = g["contacts"] / max(g["steps"], 1)
        print(
            f"  {group:<15}{n:>5}{rate:>9.2f}{rate / TARGET_TRIALS_PER_S:>7.2f}x"
            f"{ms['step']:>7.1f}{closest:>8.1f}{split:>18}{ms['pybullet_other']:>9.1f}"
            f"{ms['python']:>7.1f}{steps:>7.0f}{us_step:>8.0f}{per_step:>9.1f}"
        )
        if group != "all" and rate < TARGET_TRIALS_PER_S:
            physics_only = n / g["step"]
            share = g["step"] / g["wall"]
            why = (
                f"stepSimulation alone allows {physics_only:.1f} trials/s "
                f"({steps:.0f} steps x {us_step:.0f} us, "
                f"{per_step:.0f} contact points per step; "
                f"{share:.0%} of the wall time)"
            )
            if physics_only < TARGET_TRIALS_PER_S:
                why += ": the physics alone misses the target"
            reasons.append(f"  {group:<15}{why}")
        if g["same"] != n:
            reasons.append(f"  {group:<15}(profiled and plain outcomes differ on {n - g['same']})")
    a = per["all"]
    print(
        f"\nall: {a['n'] / a['cpu']:.2f} trials/s/core (target {TARGET_TRIALS_PER_S:g}: "
        + ("PASS" if a["n"] / a["cpu"] >= TARGET_TRIALS_PER_S else "MISS")
        + f"); stepSimulation {a['step'] / a['wall']:.0%} of the plain wall time"
    )
    if reasons:
        print("below the target, measured reason:")
        print("\n".join(reasons))


def hull_report(objects: list[int], caps: list[int], n_samples: int) -> None:
    """How far the refitted (and capped) hulls stand outside / inside the mesh surface, mm."""
    print(
        f"\nobject hulls vs the mesh surface (mm, {n_samples} samples each way): 'out' = hull "
        "boundary outside the mesh (object too big), 'in' = mesh surface outside every hull "
        "(object too small); 'cap dev' = the farthest vertex of today's hull outside its capped "
        "hull"
    )
    print(
        f"  {'obj':>4} {'hulls':<8}{'n':>4}{'verts':>7}{'out med':>9}{'out p95':>9}"
        f"{'>0.5mm':>8}{'in med':>8}{'in p95':>8}{'>0.5mm':>8}{'cap dev max':>13}"
    )
    for oid in objects:
        mesh = load_object_mesh(ycbv_mesh_path(oid))
        hulls = read_hulls(convex_decomposition(mesh, name=f"obj_{oid:06d}"))
        surface, _ = trimesh.sample.sample_surface(mesh, n_samples, seed=0)
        for cap in [0, *caps]:
            if cap:
                capped = [cap_hull(h, cap) for h in hulls]
                hs, dev = [c[0] for c in capped], max(c[1] for c in capped)
            else:
                hs, dev = hulls, 0.0
            d = 1000 * hull_surface_distances(
                mesh, hs, n_samples=n_samples, rng=np.random.default_rng(0)
            )
            out = np.maximum(d, 0.0)
            inn = 1000 * distance_outside_hulls(surface, hs)
            label = f"cap {cap}" if cap else "today"
            print(
                f"  {oid:>4} {label:<8}{len(hs):>4}{sum(len(h.vertices) for h in hs):>7}"
                f"{np.median(out):>9.2f}{np.percentile(out, 95):>9.2f}{np.mean(out > 0.5):>8.0%}"
                f"{np.median(inn):>8.2f}{np.percentile(inn, 95):>8.2f}{np.mean(inn > 0.5):>8.0%}"
                f"{1000 * dev:>13.2f}"
            )


def main() -> None:
    """Where a fast trial's time goes per gripper; the hulls' distance to the mesh."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", type=int, nargs="+", default=[2, 6, 14])
    ap.add_argument("--grippers", nargs="+", default=list(GRIPPER_NAMES))
    ap.add_argument("--n", type=int, default=20, help="grasps per (object, gripper)")
    ap.add_argument("--grippers-dir", type=Path, default=DATA / "grippers" / "burg_toolkit")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (one core each)")
    ap.add_argument("--hulls", action="store_true", help="also measure the hulls vs the mesh")
    ap.add_argument("--caps", type=int, nargs="+", default=[64, 32])
    ap.add_argument("--hull-samples", type=int, default=5000)
    args = ap.parse_args()

    for oid in args.objects:
        convex_decomposition(load_object_mesh(ycbv_mesh_path(oid)), name=f"obj_{oid:06d}")
    if args.hulls:
        hull_report(args.objects, args.caps, args.hull_samples)
    if args.n <= 0:
        return
    pairs = [(oid, name) for oid in args.objects for name in args.grippers]
    print(f"\n{len(pairs)} (object, gripper) pairs, {args.n} grasps each, {args.jobs} process(es)")
    results = []
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=ctx) as pool:
        futures = [
            pool.submit(profile_pair, oid, name, args.n, args.grippers_dir) for oid, name in pairs
        ]
        for fut in futures:
            r = fut.result()
            results.append(r)
            if "skipped" in r:
                print(f"  obj {r['obj']:2d} {r['gripper']:15s} skipped: {r['skipped']}")
            else:
                p = r["plain"]
                print(
                    f"  obj {r['obj']:2d} {r['gripper']:15s} n={r['n']:3d} "
                    f"{r['n'] / p['cpu']:6.2f} trials/s/core, "
                    f"{p['step'] / p['wall']:4.0%} stepping",
                    flush=True,
                )
    report(results)


if __name__ == "__main__":
    main()
