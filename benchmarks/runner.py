"""Benchmark: the experiment runner's throughput, its overhead, and figure building at scale.

1. Trials per second with 1 and 2 workers (process executor) on the same task set: real YCB-V
   objects, real grippers, the real GDRNPP estimates. Target: 2 workers >= 1.7x of 1.
2. The runner's overhead over the sum of the pure trial times (1 worker): everything that is not
   a trial (planning, sampling, world building, pickling, store writes). Target < 10 %.
   Also the machine's own ceiling: the library trials run in 1 process, then in 2 at once with
   no runner at all (on this 2-vCPU machine two busy processes slow each other by ~15-35 %).
3. Time to build every figure from 1 million synthetic rows (in memory; ``benchmarks/figures.py``
   also times the store read). Target < 10 s.
4. ``--share-gt``: the shared gt stage instead. The same experiment with four estimators
   (the real GDRNPP and ZS6D results, each also read a second time under another name: the gt
   stage's work does not depend on what the estimates are) is run with the sharing off and on,
   alternating (``--repeats`` pairs, 2 workers), from the same sampled candidates; prints the
   evaluation stage's trials stored per second of wall time in each and their ratio
   (target >= 2x), and checks that both stores hold the same rows (wall times apart).

Run: ``.venv/bin/python benchmarks/runner.py [--candidates 100] [--objects 2 14]``;
``.venv/bin/python benchmarks/runner.py --share-gt [--candidates 30] [--objects 2 6 14]``.
The machine has 2 cores: run nothing else meanwhile, or the 2-worker figure is meaningless.
"""

from __future__ import annotations

import argparse
import logging
import shutil
import tempfile
import time
from pathlib import Path

from ycbv_slice import DATA, write_slice_config

from graspbench_core.config import config_hash, load_config
from graspbench_core.figures import all_figures
from graspbench_core.grippers import GRIPPER_NAMES
from graspbench_core.runner import run_experiment
from graspbench_core.store import ResultsStore
from graspbench_core.synthetic_rows import synthetic_rows

SHARED_ESTIMATORS = (
    ("gdrnppso", "gdrnppso_ycbv-test.csv"),
    ("zs6d", "zs6d_ycbv-test.csv"),
    ("gdrnppso_b", "gdrnppso_ycbv-test.csv"),
    ("zs6d_b", "zs6d_ycbv-test.csv"),
)
"""Four estimators for ``--share-gt``: the two real result files, each under two names."""


def _config(
    folder: Path,
    objects: list[int],
    grippers: list[str],
    n: int,
    estimators: tuple[tuple[str, str], ...] = (("gdrnppso", "gdrnppso_ycbv-test.csv"),),
) -> Path:
    return write_slice_config(
        folder / "bench.toml",
        objects=objects,
        grippers=grippers,
        n_candidates=n,
        store=folder / "store",
        estimators=estimators,
    )


def _run(
    objects: list[int],
    grippers: list[str],
    n: int,
    workers: int,
    warm: Path | None,
    *,
    estimators: tuple[tuple[str, str], ...] = (("gdrnppso", "gdrnppso_ycbv-test.csv"),),
    share_gt: bool = True,
    keep: Path | None = None,
):
    """One run in a fresh store; ``keep``: copy its rows (without wall times) to this file."""
    folder = Path(tempfile.mkdtemp(prefix=f"gb-runner-{workers}-"))
    try:
        cfg = load_config(_config(folder, objects, grippers, n, estimators))
        if warm is not None:  # same candidate sets: copy the sampled grasps, not the results
            ResultsStore.open(
                cfg.store, config_hash=config_hash(cfg), settings=cfg.store_settings()
            )
            shutil.copytree(warm, cfg.store / "grasps")
        summary = run_experiment(cfg, executor="process", workers=workers, share_gt=share_gt)
        if keep is not None:
            rows = ResultsStore.open(cfg.store, read_only=True).read(categorical=False)
            rows = rows.drop(columns=["wall_time_s"]).sort_values(["task_id", "stage", "grasp_id"])
            rows.reset_index(drop=True).to_parquet(keep)
        grasps = folder / "grasps-copy"
        shutil.copytree(cfg.store / "grasps", grasps)
        return summary, grasps
    finally:
        shutil.rmtree(folder / "store", ignore_errors=True)


def _trial_loop(grasp_files: list[str]) -> float:
    """Run every candidate of ``grasp_files`` at the canonical pose; wall seconds (no runner)."""
    import numpy as np

    from graspbench_core.grasps import GraspSet
    from graspbench_core.grippers import get_gripper
    from graspbench_core.meshes import load_object_mesh
    from graspbench_core.trial import run_trial

    logging.disable(logging.WARNING)
    jobs = []
    for f in grasp_files:
        path = Path(f)
        gripper = get_gripper(path.parent.name, grippers_dir=DATA / "grippers" / "burg_toolkit")
        mesh = load_object_mesh(DATA / "ycbv" / "models" / f"obj_{path.stem[4:]}.ply")
        jobs.append((gripper, mesh, GraspSet.load(path)))
    t0 = time.perf_counter()
    for gripper, mesh, grasps in jobs:
        for k in range(len(grasps)):
            run_trial(gripper, mesh, np.eye(4), grasps.T_o2g[k], grasps.width_m[k])
    return time.perf_counter() - t0


def machine_scaling(grasps: Path) -> tuple[float, float, float]:
    """The machine's own ceiling: the same trial loop in 1 process, then in 2 at once.

    Returns (solo s, slower of the pair s, 2-process scaling = 2 * solo / pair).
    """
    import concurrent.futures as cf
    import multiprocessing

    files = sorted(str(p) for p in (grasps / "gt").glob("*/*.npz"))
    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(2, mp_context=ctx) as pool:
        list(pool.map(_trial_loop, [files[:1], files[:1]]))  # start and import both workers
        solo = pool.submit(_trial_loop, files).result()
        pair = max(pool.map(_trial_loop, [files, files]))
    return solo, pair, 2 * solo / pair


def share_gt_benchmark(objects: list[int], grippers: list[str], n: int, repeats: int) -> None:
    """The evaluation stage with the shared gt stage off and on (A/B)."""
    import pandas as pd

    run = dict(estimators=SHARED_ESTIMATORS)
    _, grasps = _run(objects, grippers, n, 2, None, **run)  # samples the candidates, V-HACD
    rates: dict[bool, list[float]] = {False: [], True: []}
    walls: dict[bool, list[float]] = {False: [], True: []}
    counts: dict[bool, tuple[int, int]] = {}
    trial_s: dict[bool, list[float]] = {False: [], True: []}
    with tempfile.TemporaryDirectory(prefix="gb-share-") as tmp:
        for k in range(repeats):
            for share in (False, True):
                keep = Path(tmp) / f"rows-{share}.parquet" if k == 0 else None
                s, _ = _run(objects, grippers, n, 2, grasps, share_gt=share, keep=keep, **run)
                assert not s.tasks_failed, s.tasks_failed
                stored, wall = s.stage_trials_stored.get("eval", 0), s.stage_wall_s["eval"]
                rates[share].append(stored / wall)
                walls[share].append(wall)
                counts[share] = (s.trials, s.trials_stored)
                trial_s[share].append(s.trial_wall_s)
                print(
                    f"  repeat {k + 1} sharing {'on ' if share else 'off'}: evaluation "
                    f"{stored} trials stored in {wall:6.1f} s = {stored / wall:6.2f} trials/s "
                    f"(whole run: {s.trials} trials simulated, {s.trials_stored} stored, "
                    f"{s.wall_s:.1f} s)",
                    flush=True,
                )
        same = pd.read_parquet(Path(tmp) / "rows-False.parquet").equals(
            pd.read_parquet(Path(tmp) / "rows-True.parquet")
        )
    off, on = sum(rates[False]) / repeats, sum(rates[True]) / repeats
    ratios = [b / a for a, b in zip(rates[False], rates[True], strict=True)]
    print(
        f"task set: objects {objects} x grippers {grippers}, {n} candidates, gt->gt with "
        f"{len(SHARED_ESTIMATORS)} estimators ({', '.join(e for e, _ in SHARED_ESTIMATORS)}), "
        "2 workers"
    )
    print(
        f"evaluation trials stored per second: sharing off {off:.2f}, on {on:.2f}; ratio "
        f"{on / off:.2f}x (per pair {', '.join(f'{r:.2f}x' for r in ratios)}; target >= 2x: "
        f"{'PASS' if on / off >= 2 else 'FAIL'})"
    )
    print(
        f"trials simulated (whole run): off {counts[False][0]}, on {counts[True][0]}; "
        f"stored: off {counts[False][1]}, on {counts[True][1]}; rows identical apart from "
        f"wall times: {'yes' if same else 'NO'}"
    )
    t_off, t_on = sum(trial_s[False]) / repeats, sum(trial_s[True]) / repeats
    print(
        f"the trials' own wall times summed (whole run, library included): off {t_off:.1f} s, "
        f"on {t_on:.1f} s ({t_off / t_on:.2f}x less physics; less sensitive to a busy machine)"
    )


def main() -> None:
    """Run the same task set with 1 and 2 workers, then time the figures on 1M rows."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--candidates", type=int, default=None)
    parser.add_argument("--objects", type=int, nargs="+", default=None)
    parser.add_argument("--grippers", nargs="+", default=["franka", "robotiq_2f_85"])
    parser.add_argument("--share-gt", action="store_true", help="item 4 of the docstring only")
    parser.add_argument("--repeats", type=int, default=1, help="--share-gt: off/on pairs")
    args = parser.parse_args()
    logging.disable(logging.WARNING)
    if args.share_gt:
        objects = args.objects or [2, 6, 14]
        share_gt_benchmark(objects, args.grippers, args.candidates or 30, args.repeats)
        return
    args.objects = args.objects or [2, 14]
    args.candidates = args.candidates or 100

    # Warm-up run: samples the candidate sets and builds the V-HACD cache, so both timed runs
    # do the same work (trials + runner machinery).
    _, grasps = _run(args.objects, args.grippers, args.candidates, 2, None)
    s1, _ = _run(args.objects, args.grippers, args.candidates, 1, grasps)
    s2, _ = _run(args.objects, args.grippers, args.candidates, 2, grasps)
    assert s1.trials == s2.trials, (s1.trials, s2.trials)
    r1, r2 = s1.trials / s1.wall_s, s2.trials / s2.wall_s
    print(
        f"task set: objects {args.objects} x grippers {args.grippers}, {args.candidates} "
        f"candidates, gt->gt with GDRNPP: {s1.trials} trials"
    )
    print(f"1 worker : {s1.wall_s:7.1f} s  {r1:6.2f} trials/s")
    print(f"2 workers: {s2.wall_s:7.1f} s  {r2:6.2f} trials/s")
    print(
        f"sum of the trials' own wall times: 1 worker {s1.trial_wall_s:.1f} s, 2 workers "
        f"{s2.trial_wall_s:.1f} s (x{s2.trial_wall_s / s1.trial_wall_s:.2f}: two busy cores "
        "slow each trial down; scaling cannot exceed "
        f"{2 * s1.trial_wall_s / s2.trial_wall_s:.2f}x)"
    )
    print(
        f"scaling 2 vs 1: {r2 / r1:.2f}x (target >= 1.7x: {'PASS' if r2 / r1 >= 1.7 else 'FAIL'})"
    )
    solo, pair, ceiling = machine_scaling(grasps)
    print(
        f"machine ceiling, no runner: the library trials in 1 process {solo:.1f} s, in each of "
        f"2 processes at once {pair:.1f} s -> {ceiling:.2f}x; the runner reaches "
        f"{r2 / r1 / ceiling * 100:.0f} % of what this machine's two cores give"
    )
    overhead = s1.wall_s / s1.trial_wall_s - 1.0
    print(
        f"runner overhead over the sum of trial times (1 worker): {overhead * 100:.1f} % "
        f"(trials {s1.trial_wall_s:.1f} s of {s1.wall_s:.1f} s; target < 10 %: "
        f"{'PASS' if overhead < 0.10 else 'FAIL'})"
    )

    rows = synthetic_rows(
        seed=0,
        obj_ids=tuple(range(1, 22)),
        grippers=GRIPPER_NAMES,
        recon_methods=("instant_ngp", "neuralangelo"),
        estimators=(("gdrnpp", "gt"), ("zs6d", "gt"), ("foundationpose", "instant_ngp")),
        n_candidates=540,
        instances_per_obj=2,
    )
    t0 = time.perf_counter()
    all_figures(rows)
    t_fig = time.perf_counter() - t0
    print(
        f"every figure from {len(rows):,} synthetic rows: {t_fig:.2f} s "
        f"(target < 10 s: ratio {t_fig / 10:.2f}, {'PASS' if t_fig < 10 else 'FAIL'})"
    )


if __name__ == "__main__":
    main()
