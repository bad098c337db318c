"""Benchmark: BOP pose errors of the 55 real YCB-V slice instances, full symmetry handling.

Target: all 55 instances, MSSD with continuous symmetries, in under 2 s on one core.
Baseline: the BOP-toolkit way (every model point x every symmetry for MSSD and MSPD), on the same
instances in the same run. Mesh loading is timed separately (it is I/O, done once per object).

Run: .venv/bin/python benchmarks/pose_errors.py
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core

from graspbench_core.bop import BopDataset, match_estimates, read_results
from graspbench_core.pose_errors import ModelErrorContext, pose_error_table

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
TARGET_S = 2.0


def brute_force(ds: BopDataset, matches) -> float:
    """MSSD and MSPD on every point and every symmetry, BOP-toolkit style; returns seconds."""
    t0 = time.perf_counter()
    for m in matches:
        inst, est = m.instance, m.estimate
        ctx = ModelErrorContext(ds.model_points(inst.obj_id), ds.info(inst.obj_id))
        pts = ctx.pts_mm
        Re, tem = est.T_c2o[:3, :3], est.T_c2o[:3, 3] * 1000
        Rg, tgm = inst.T_c2o_gt[:3, :3], inst.T_c2o_gt[:3, 3] * 1000
        e = pts @ Re.T + tem
        uv_e = e @ inst.K.T
        uv_e = uv_e[:, :2] / uv_e[:, 2:]
        for S in ctx.syms_mm:
            g = (pts @ S[:3, :3].T + S[:3, 3]) @ Rg.T + tgm
            np.linalg.norm(e - g, axis=1).max()
            uv = g @ inst.K.T
            np.linalg.norm(uv[:, :2] / uv[:, 2:] - uv_e, axis=1).max()
    return time.perf_counter() - t0


def main() -> None:
    """Time the pose-error table on the real slice against the brute-force baseline."""
    logging.disable(logging.WARNING)
    with contextlib.suppress(AttributeError, OSError):  # pin to one core where possible
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    ds = BopDataset(DATA / "ycbv")
    t0 = time.perf_counter()
    for obj_id in ds.obj_ids():
        ds.model_points(obj_id)
    t_load = time.perf_counter() - t0
    instances = ds.instances()
    matches = match_estimates(
        instances, read_results(DATA / "pose_results" / "gdrnppso_ycbv-test.csv")
    )
    n_sym = sum(
        len(ModelErrorContext(ds.model_points(o), ds.info(o)).syms_mm) > 1
        for o in {m.instance.obj_id for m in matches}
    )
    runs = []
    for _ in range(3):
        t0 = time.perf_counter()
        table = pose_error_table(ds, matches)
        runs.append(time.perf_counter() - t0)
    t_fast = min(runs)
    t_brute = brute_force(ds, matches)
    print(
        f"instances: {len(table)} (matched {int(table['matched'].sum())}), "
        f"symmetric objects: {n_sym}"
    )
    print(f"mesh loading (once, 21 objects): {t_load:.2f} s")
    print(
        f"pose errors, all six with symmetries: {t_fast:.3f} s "
        f"(best of 3; runs {', '.join(f'{r:.3f}' for r in runs)})"
    )
    print(
        f"target {TARGET_S:.1f} s: ratio {t_fast / TARGET_S:.2f} of the target "
        f"({'PASS' if t_fast < TARGET_S else 'FAIL'})"
    )
    print(f"baseline, BOP-style all points x all symmetries (MSSD+MSPD only): {t_brute:.3f} s")
    print(f"speed-up over the baseline: {t_brute / t_fast:.1f}x")


if __name__ == "__main__":
    main()
