"""Antipodal sampling speed: 5,000 candidates per (object, gripper) on one core; target < 2 s.

Run: ``.venv/bin/python benchmarks/sampling.py [--repeats 3] [-n 5000] [--embedded]``. Meshes are
the real YCB-V models in ``../shared/data/ycbv/models`` (mm, converted to m on load); grippers the
real burg-toolkit models when ``../shared/data/grippers/burg_toolkit`` exists (``--embedded``: the
packaged / approximate defaults instead, whose palm geometry is the same). The process is pinned to
one CPU. Times are medians of ``--repeats`` runs of ``sample_antipodal_grasps`` on a loaded mesh
(including building the ray-casting structure, excluding reading the file), both wall-clock and
process CPU time: on a shared machine the wall time includes waiting for the CPU, the CPU time is
what the sampler itself costs on one core.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "TBB_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from graspbench_core.grippers import get_gripper  # noqa: E402
from graspbench_core.meshes import load_object_mesh  # noqa: E402
from graspbench_core.sampling import sample_antipodal_grasps  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"
TARGET_S = 2.0
# YCB-V object ids -> names. The issue names "obj 6 mustard bottle"; in YCB-V obj 6 is the tuna
# fish can and the mustard bottle is obj 5, so both are measured.
OBJECTS = {2: "cracker box", 5: "mustard bottle", 6: "tuna fish can", 14: "mug"}
GRIPPERS = ("franka", "robotiq_2f_140")


def _gripper(name: str, *, embedded: bool):
    gdir = SHARED / "grippers" / "burg_toolkit"
    use_dir = gdir.is_dir() and not embedded
    return get_gripper(name, grippers_dir=gdir if use_dir else None)


def main() -> int:
    """Time the sampler on three-plus real objects and two grippers."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-n", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument(
        "--embedded",
        action="store_true",
        help="time the embedded default models (packaged / approximate) instead of the real ones",
    )
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        print(f"pinned to CPU {cpu}")
    specs = {g: _gripper(g, embedded=args.embedded) for g in GRIPPERS}
    print("grippers: " + ", ".join(f"{g} ({s.model_source})" for g, s in specs.items()))
    print(f"target: {args.n} candidates per (object, gripper) in < {TARGET_S:.1f} s on one core")
    header = (
        f"{'object':<22} {'gripper':<15} {'kept':>5} {'wall s':>7} {'cpu s':>6} "
        f"{'kept/cpu-s':>10} {'wall/target':>11} {'cpu/target':>10} {'surface pts':>11}"
    )
    print(header)
    print("-" * len(header))
    worst_wall = worst_cpu = 0.0
    for obj_id, obj_name in OBJECTS.items():
        mesh = load_object_mesh(SHARED / "ycbv" / "models" / f"obj_{obj_id:06d}.ply")
        for g, spec in specs.items():
            walls, cpus = [], []
            for r in range(args.repeats):
                t0, c0 = time.perf_counter(), time.process_time()
                gs = sample_antipodal_grasps(
                    mesh, spec, n_candidates=args.n, seed=r, mesh_source=f"obj_{obj_id:06d}"
                )
                walls.append(time.perf_counter() - t0)
                cpus.append(time.process_time() - c0)
            wall, cpu = statistics.median(walls), statistics.median(cpus)
            worst_wall, worst_cpu = max(worst_wall, wall), max(worst_cpu, cpu)
            print(
                f"{f'obj {obj_id} {obj_name}':<22} {g:<15} {len(gs):>5} {wall:>7.3f} {cpu:>6.3f} "
                f"{len(gs) / cpu:>10.0f} {wall / TARGET_S:>11.3f} {cpu / TARGET_S:>10.3f} "
                f"{gs.counts['surface_points']:>11}"
            )
    for label, worst in (("wall", worst_wall), ("cpu", worst_cpu)):
        verdict = "meets" if worst < TARGET_S else "MISSES"
        print(
            f"worst median {label} time {worst:.3f} s = {worst / TARGET_S:.3f} x the "
            f"{TARGET_S:.0f} s target ({verdict} it)"
        )
    print(f"machine load average (1 min) during the run: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
