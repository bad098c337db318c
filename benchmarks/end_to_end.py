"""End to end: trials per CPU-second of a real run, where the CPU goes, and the paper's hours.

1. **The run.** A real slice (YCB-V objects 2 cracker box, 6 tuna fish can, 14 mug by default,
   the nine real grippers, ``--candidates`` antipodal candidates per library, the real GDRNPP and
   ZS6D estimates, condition ``gt->gt``; ``ycbv_slice.write_slice_config``) is run by
   ``run_experiment(executor="process", workers=--workers)`` into a fresh store: both stages,
   sampling and store writes included (the convex decompositions and the gripper models are
   cached first, as once per mesh and gripper they would be; item 3 times them). The CPU time of
   the whole process tree (this process's ``time.process_time`` plus the workers'; the workers'
   CPU read from ``/proc`` at every progress event while they live, then from
   ``getrusage(RUSAGE_CHILDREN)``) is cut at the runner's stage boundaries (its last library
   event, its last evaluation event). Per stage it prints the tasks, the trials simulated (the
   knife-edge check's re-runs and the shared gt runs included), the rows stored (``stage``
   column of the store: library, library_on_gt, gt, est; a shared gt run is stored once per
   estimator), CPU seconds, simulated trials / CPU-s and stored rows / CPU-s; then the split of
   the CPU between this process (planning, results, store) and the workers, and the checks that
   the counts agree (store rows = the runner's stored trials + missed rows; simulated = the
   runner's count; stage CPU sums to the total).
2. **Pure trials.** The first ``--pure-n`` candidates of every library of the run, run again
   here with ``run_trial`` alone (world built beforehand, ``time.process_time`` around each
   trial): plain trials per CPU-second on the same mix (what ``trial_profile.py`` measures), and
   "end to end / pure trials" (the library stage's simulated trials / CPU-s over it).
3. **Where the CPU goes outside run_trial.** One library task and its evaluation tasks (the first
   object and gripper) run serially in this process (``executor="serial"``, a fresh store and a
   fresh ``GRASPBENCH_CACHE``, so V-HACD and the gripper models are made) with a CPU timer
   (``time.process_time``, exclusive of nested timed calls) on the library functions: the trial
   proper (``run_trial`` minus its world lookup), world-cache keys (mesh hashes), world builds,
   convex decompositions, gripper models, mesh loading, sampling, candidate files, rows,
   task glue, pose errors, store writes / reads / compaction, and the runner's rest. A table of
   CPU seconds, shares (they sum to 100 %) and ms per stored row.
4. **Projection.** Hours for the paper's 18,882,842 stored rows (one per protocol trial) on
   ``--cores`` cores (default 64) at the run's stored rows / CPU-s (perfect scaling: CPU-seconds
   / cores), also at the library and the evaluation stage's rates alone; and the rate 3 h on 64
   cores would need.

Run: ``.venv/bin/python benchmarks/end_to_end.py [--candidates 100] [--objects 2 6 14]
[--grippers ...] [--workers 2] [--cores 64] [--pure-n 20] [--keep DIR]``. ``--keep DIR`` keeps
the run's config and store in ``DIR`` (empty or new). The paper samples 5000 candidates per
library (``--candidates 5000``, hours here); sampling's share per row depends on that count.
With the defaults it takes about 15-25 min on 2 free cores (the run ~10-15 min, the pure trials
~1 min, the serial breakdown ~1-2 min); run nothing else meanwhile, or the CPU figures still hold
but the wall times do not.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import functools
import logging
import multiprocessing
import os
import resource
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling ycbv_slice
from ycbv_slice import write_slice_config

import graspbench_core.grippers as grippers_pkg
import graspbench_core.meshes as meshes_mod
import graspbench_core.physics_world as pw
import graspbench_core.runner as runner_mod
import graspbench_core.sampling as sampling_mod
import graspbench_core.stages as stages_mod
import graspbench_core.task_execution as te
import graspbench_core.tasks as tasks_mod
from graspbench_core.bop import BopDataset
from graspbench_core.cache import CACHE_ENV
from graspbench_core.config import ExperimentConfig, load_config
from graspbench_core.grasps import GraspSet
from graspbench_core.grippers import GRIPPER_NAMES, get_gripper
from graspbench_core.meshes import load_object_mesh
from graspbench_core.physics_world import clear_world_cache, convex_decomposition, get_world
from graspbench_core.runner import ProgressEvent, RunSummary, run_experiment
from graspbench_core.store import ResultsStore
from graspbench_core.tasks import LibraryTask, plan_library_tasks
from graspbench_core.trial import run_trial
from graspbench_core.trial_settings import trial_settings_from

PAPER_ROWS = 18_882_842
"""Stored rows of the paper's workload (one per protocol trial)."""
TARGET_HOURS, TARGET_CORES = 3.0, 64
"""The rate the projection is compared with: the paper's workload in 3 h on 64 cores."""
LIBRARY_STAGES = ("library", "library_on_gt")
EVAL_STAGES = ("gt", "est")
_CLK_TCK = os.sysconf("SC_CLK_TCK")


# ------------------------------------------------------------------------ process-tree CPU
def _proc_cpu_s(pid: int) -> float:
    """utime + stime of a live process (s), 0 if it is gone."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            fields = f.read().rpartition(")")[2].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / _CLK_TCK


@dataclass(frozen=True)
class CpuSnapshot:
    """CPU seconds of this process and of its children (finished and live) at one moment."""

    wall: float
    own: float
    children: float

    @classmethod
    def now(cls) -> CpuSnapshot:
        ru = resource.getrusage(resource.RUSAGE_CHILDREN)
        live = sum(_proc_cpu_s(p.pid) for p in multiprocessing.active_children())
        return cls(time.perf_counter(), time.process_time(), ru.ru_utime + ru.ru_stime + live)

    @property
    def total(self) -> float:
        return self.own + self.children


@dataclass
class StageClock:
    """The runner's progress callback: the last event of each stage, with the tree's CPU then."""

    last: dict[str, tuple[CpuSnapshot, int]] = field(default_factory=dict)
    workers: set[int] = field(default_factory=set)
    """The worker processes seen (pids)."""

    def __call__(self, ev: ProgressEvent) -> None:
        # at a stage's last event every part is back and counted: ev.trials = the run's total
        self.last[ev.stage] = (CpuSnapshot.now(), ev.trials)
        self.workers.update(p.pid for p in multiprocessing.active_children())


# ------------------------------------------------------------------------ 1. the run
@dataclass(frozen=True)
class Segment:
    name: str
    start: CpuSnapshot
    end: CpuSnapshot
    simulated: int
    stored: int
    tasks: int
    gt_simulated: int = 0
    """Of :attr:`simulated`, the shared gt runs (the evaluation stage)."""

    @property
    def cpu(self) -> float:
        return self.end.total - self.start.total

    @property
    def wall(self) -> float:
        return self.end.wall - self.start.wall


def _rate(n: float, s: float) -> float:
    return n / s if s > 0 else float("nan")


def run_slice(
    cfg: ExperimentConfig, workers: int
) -> tuple[RunSummary, list[Segment], CpuSnapshot, CpuSnapshot, dict[str, int], int]:
    """The timed run; (summary, stage segments, start, end, store rows per stage, missed rows)."""
    clock = StageClock()
    t0 = CpuSnapshot.now()
    summary = run_experiment(cfg, executor="process", workers=workers, progress=clock)
    t1 = CpuSnapshot.now()  # the pool is shut down and joined: its CPU is in RUSAGE_CHILDREN
    rows = ResultsStore.open(cfg.store, read_only=True).read(
        columns=["stage", "outcome"], categorical=False
    )
    per_stage = {s: int(n) for s, n in rows["stage"].value_counts().items()}
    missed = int((rows["outcome"] == "missed").sum())
    lib_end, lib_trials = clock.last.get("library", (t0, 0))
    gt_trials = clock.last.get("gt", (lib_end, lib_trials))[1]
    eval_end, eval_trials = clock.last.get("eval", clock.last.get("gt", (lib_end, lib_trials)))
    segments = [
        Segment(
            "library",
            t0,
            lib_end,
            lib_trials,
            sum(per_stage.get(s, 0) for s in LIBRARY_STAGES),
            summary.tasks_run.get("library", 0),
        ),
        Segment(
            "evaluation",
            lib_end,
            eval_end,
            eval_trials - lib_trials,
            sum(per_stage.get(s, 0) for s in EVAL_STAGES),
            summary.tasks_run.get("eval", 0),
            gt_trials - lib_trials,
        ),
        Segment("compaction, pool shutdown", eval_end, t1, summary.trials - eval_trials, 0, 0),
    ]
    return summary, segments, t0, t1, per_stage, missed


def report_run(
    summary: RunSummary,
    segments: list[Segment],
    t0: CpuSnapshot,
    t1: CpuSnapshot,
    per_stage: dict[str, int],
    missed: int,
) -> tuple[float, dict[str, float]]:
    """Print item 1; return (stored rows / CPU-s of the whole run, per stage)."""
    total_cpu, total_wall = t1.total - t0.total, t1.wall - t0.wall
    stored = sum(per_stage.values())
    print(f"\n1. the run ({summary.wall_s:.1f} s wall): per stage, CPU of the whole process tree")
    print(
        f"  {'stage':<27}{'tasks':>6}{'simulated':>10}{'stored':>8}{'CPU-s':>9}{'wall s':>8}"
        f"{'sim/CPU-s':>10}{'stored/CPU-s':>13}"
    )
    rates: dict[str, float] = {}
    for seg in segments:
        rates[seg.name] = _rate(seg.stored, seg.cpu)
        print(
            f"  {seg.name:<27}{seg.tasks:>6}{seg.simulated:>10}{seg.stored:>8}{seg.cpu:>9.1f}"
            f"{seg.wall:>8.1f}{_rate(seg.simulated, seg.cpu):>10.2f}"
            f"{_rate(seg.stored, seg.cpu) if seg.stored else float('nan'):>13.2f}"
        )
    print(
        f"  {'whole run':<27}{sum(s.tasks for s in segments):>6}{summary.trials:>10}{stored:>8}"
        f"{total_cpu:>9.1f}{total_wall:>8.1f}{_rate(summary.trials, total_cpu):>10.2f}"
        f"{_rate(stored, total_cpu):>13.2f}"
    )
    ev = segments[1]
    print(
        "  stored rows by stage column: "
        + ", ".join(f"{s} {per_stage.get(s, 0)}" for s in (*LIBRARY_STAGES, *EVAL_STAGES))
        + f" ({missed} of them missed: no trial); the evaluation's simulated trials: "
        f"{ev.gt_simulated} shared gt runs (stored once per estimator) + "
        f"{ev.simulated - ev.gt_simulated} at the estimates; the library's "
        f"{segments[0].simulated - segments[0].stored} beyond its rows are the knife-edge "
        "check's re-runs"
    )
    own, kids = t1.own - t0.own, t1.children - t0.children
    print(
        f"  CPU: this process {own:.1f} s ({own / total_cpu:.0%}: planning, pose errors, results, "
        f"store), workers {kids:.1f} s ({kids / total_cpu:.0%}: sampling, worlds, trials, rows); "
        f"the trials' own wall times sum to {summary.trial_wall_s:.1f} s (wall, world builds "
        "included: on a busy machine above their CPU)"
    )
    checks = {
        "store rows = stored trials + missed rows": stored == summary.trials_stored + missed,
        "simulated per stage sum to the runner's count": sum(s.simulated for s in segments)
        == summary.trials
        and all(s.simulated >= 0 for s in segments),
        "stage CPU sums to the total": abs(sum(s.cpu for s in segments) - total_cpu) < 1e-6,
        "no failed task": not summary.tasks_failed,
    }
    print(
        "  checks: "
        + "; ".join(f"{k}: {'yes' if ok else 'NO'}" for k, ok in checks.items())
        + (f" (failed: {summary.tasks_failed})" if summary.tasks_failed else "")
    )
    return _rate(stored, total_cpu), rates


# ------------------------------------------------------------------------ 2. pure trials
def pure_trials(lib_tasks: list[LibraryTask], n: int) -> tuple[int, float]:
    """The first ``n`` candidates of each library at the canonical pose with ``run_trial`` alone;
    (trials, CPU-s inside them)."""
    count, cpu = 0, 0.0
    for task in lib_tasks:
        grasps = GraspSet.load(task.grasps_path)
        if len(grasps) == 0:
            continue
        mesh = load_object_mesh(task.mesh_path)
        spec = get_gripper(task.gripper, grippers_dir=task.grippers_dir)
        settings = trial_settings_from(dict(task.trial_overrides))
        get_world(mesh, spec, settings.physics)  # built once, not part of a trial
        for k in range(min(n, len(grasps))):
            t = time.process_time()
            run_trial(spec, mesh, np.eye(4), grasps.T_o2g[k], grasps.width_m[k], settings=settings)
            cpu += time.process_time() - t
            count += 1
    clear_world_cache()
    return count, cpu


# ------------------------------------------------------------------------ 3. the breakdown
class CpuTimers:
    """Exclusive CPU time per bucket of wrapped functions (one thread: the serial run)."""

    def __init__(self) -> None:
        self.cpu: collections.Counter[str] = collections.Counter()
        self.calls: collections.Counter[str] = collections.Counter()
        self._stack: list[float] = []

    def wrap(self, bucket: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        clock, stack = time.process_time, self._stack

        @functools.wraps(fn)
        def timed(*args: Any, **kwargs: Any) -> Any:
            t = clock()
            stack.append(0.0)
            try:
                return fn(*args, **kwargs)
            finally:
                dt = clock() - t
                self.cpu[bucket] += dt - stack.pop()
                self.calls[bucket] += 1
                if stack:
                    stack[-1] += dt

        return timed


BUCKETS: tuple[tuple[str, str], ...] = (
    ("trial", "trial proper (run_trial minus world lookup)"),
    ("hash", "mesh hashes (world-cache keys, in run_trial)"),
    ("world", "world builds (PhysicsWorld)"),
    ("vhacd", "convex decompositions (V-HACD) *"),
    ("gripper", "gripper models (get_gripper) *"),
    ("mesh", "mesh loading *"),
    ("sampling", "sampling (sample_antipodal_grasps)"),
    ("candidates", "candidate files (cache check, save)"),
    ("rows", "rows (trial_row, missed_row)"),
    ("glue", "task glue (plans, row DataFrames)"),
    ("restamp", "shared gt row copies (restamp_rows)"),
    ("planning", "planning (instances, estimates, tasks)"),
    ("pose_errors", "pose errors (planning)"),
    ("store_write", "store: write_task"),
    ("store_read", "store: reads, plan, done tasks"),
    ("store_compact", "store: compact"),
    ("rest", "runner rest (dataset, planning, scheduling)"),
)
ONCE = ("vhacd", "gripper", "mesh")
"""Once per mesh / gripper (per worker for meshes and grippers): amortised in the paper's run."""


def _patch_targets() -> list[tuple[object, str, str]]:
    store_reads = ("read", "read_table", "done_tasks", "write_plan", "is_done", "record_failure")
    planning = ("match_instances", "instance_counts", "plan_library_tasks", "plan_eval_tasks")
    return [
        (stages_mod, "run_trial", "trial"),
        (pw, "mesh_content_hash", "hash"),
        (pw.PhysicsWorld, "__init__", "world"),
        (pw, "convex_decomposition", "vhacd"),
        (grippers_pkg, "get_gripper", "gripper"),
        (meshes_mod, "load_object_mesh", "mesh"),
        (sampling_mod, "sample_antipodal_grasps", "sampling"),
        (runner_mod, "sample_task_grasps", "candidates"),
        (stages_mod, "trial_row", "rows"),
        (stages_mod, "missed_row", "rows"),
        (te, "execute_task", "glue"),
        (runner_mod, "restamp_rows", "restamp"),
        (tasks_mod, "compute_pose_errors", "pose_errors"),
        *((runner_mod, name, "planning") for name in planning),
        (ResultsStore, "write_task", "store_write"),
        (ResultsStore, "compact", "store_compact"),
        *((ResultsStore, name, "store_read") for name in store_reads),
    ]


@contextlib.contextmanager
def _timed(timers: CpuTimers) -> Iterator[None]:
    """Every target of :func:`_patch_targets` wrapped with ``timers`` for the block."""
    saved: list[tuple[object, str, bool, Any]] = []
    try:
        for owner, name, bucket in _patch_targets():
            saved.append((owner, name, name in vars(owner), vars(owner).get(name)))
            setattr(owner, name, timers.wrap(bucket, getattr(owner, name)))
        yield
    finally:
        for owner, name, present, original in reversed(saved):
            if present:
                setattr(owner, name, original)
            else:  # a lazy export: let the package resolve it again
                delattr(owner, name)


def _clear_caches() -> None:
    """What a fresh worker has not read yet (worlds, meshes, grippers, candidate sets)."""
    clear_world_cache()
    for cached in (te._mesh, te._gripper, te._load_grasps):  # private LRU caches: a benchmark
        cached.cache_clear()


def breakdown(args: argparse.Namespace) -> None:
    """Item 3: the serial run of one (object, gripper) with CPU timers, and its table."""
    obj, gripper = args.objects[0], args.grippers[0]
    with tempfile.TemporaryDirectory(prefix="gb-e2e-breakdown-") as tmp:
        folder = Path(tmp)
        cfg = load_config(
            write_slice_config(
                folder / "bench.toml",
                objects=[obj],
                grippers=[gripper],
                n_candidates=args.candidates,
                store=folder / "store",
            )
        )
        saved_env = os.environ.get(CACHE_ENV)
        os.environ[CACHE_ENV] = str(folder / "cache")  # fresh: V-HACD and gripper models run
        timers = CpuTimers()
        _clear_caches()
        try:
            with _timed(timers):
                t = time.process_time()
                summary = run_experiment(cfg, executor="serial")
                total = time.process_time() - t
        finally:
            if saved_env is None:
                os.environ.pop(CACHE_ENV, None)
            else:
                os.environ[CACHE_ENV] = saved_env
            _clear_caches()  # no world of the temporary cache outlives it
        rows = len(ResultsStore.open(cfg.store, read_only=True).read(columns=["stage"]))
    cpu = dict(timers.cpu)
    cpu["rest"] = total - sum(cpu.values())
    print(
        f"\n3. where the CPU goes: obj {obj} x {gripper} run serially in this process "
        f"({summary.tasks_run.get('library', 0)} library + {summary.tasks_run.get('eval', 0)} "
        f"evaluation tasks, {summary.trials} trials simulated, {rows} rows stored; fresh store "
        "and cache), CPU exclusive of nested timed calls; * = once per mesh / gripper"
    )
    print(f"  {'part':<47}{'calls':>7}{'CPU-s':>9}{'share':>7}{'ms/row':>8}")
    for key, label in BUCKETS:
        s = cpu.get(key, 0.0)
        calls = str(timers.calls[key]) if key != "rest" else ""
        print(f"  {label:<47}{calls:>7}{s:>9.2f}{s / total:>7.1%}{1000 * s / max(rows, 1):>8.2f}")
    print(f"  {'total':<47}{'':>7}{total:>9.2f}{sum(cpu.values()) / total:>7.1%}")
    trial = cpu.get("trial", 0.0)
    outside = total - trial
    once = sum(cpu.get(k, 0.0) for k in ONCE)
    print(
        f"  outside the trial proper: {outside:.2f} CPU-s = {outside / total:.1%} "
        f"({(outside - once) / (total - once):.1%} without the * once-per-mesh/gripper costs; "
        f"{1000 * (outside - once) / max(rows, 1):.2f} ms per stored row); trials proper "
        f"{_rate(timers.calls['trial'], trial):.2f} trials/CPU-s"
    )


# ------------------------------------------------------------------------ 4. projection
def projection(rate: float, stage_rates: dict[str, float], cores: int) -> None:
    def hours(r: float, n: int) -> float:
        return PAPER_ROWS / r / n / 3600 if r > 0 else float("inf")

    need = PAPER_ROWS / (TARGET_HOURS * 3600 * TARGET_CORES)
    print(
        f"\n4. projection: the paper's {PAPER_ROWS:,} stored rows on {cores} cores "
        "(perfect scaling: CPU-seconds / cores)"
    )
    print(f"  at the whole run's {rate:.2f} stored rows/CPU-s: {hours(rate, cores):.1f} h")
    for name in ("library", "evaluation"):
        r = stage_rates.get(name, float("nan"))
        if r == r:  # not NaN
            print(f"  if every row cost as in the {name} stage ({r:.2f}/CPU-s): "
                  f"{hours(r, cores):.1f} h")  # fmt: skip
    print(
        f"  needed for {TARGET_HOURS:g} h on {TARGET_CORES} cores: {need:.2f} stored rows/CPU-s; "
        f"the run's rate is {rate / need:.2f}x of it"
        + (
            f" (for {TARGET_HOURS:g} h on {cores} cores: "
            f"{PAPER_ROWS / (TARGET_HOURS * 3600 * cores):.2f}/CPU-s)"
            if cores != TARGET_CORES
            else ""
        )
    )


# ------------------------------------------------------------------------ main
def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", type=int, nargs="+", default=[2, 6, 14])
    ap.add_argument("--grippers", nargs="+", default=list(GRIPPER_NAMES))
    ap.add_argument("--candidates", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cores", type=int, default=TARGET_CORES, help="cores of the projection")
    ap.add_argument("--pure-n", type=int, default=20, help="item 2: candidates per library")
    ap.add_argument("--no-breakdown", action="store_true", help="skip item 3")
    ap.add_argument("--keep", type=Path, default=None, help="keep the run's config and store")
    args = ap.parse_args()
    logging.disable(logging.WARNING)

    if args.keep is not None:
        if args.keep.exists() and any(args.keep.iterdir()):
            ap.error(f"--keep {args.keep}: not empty (a store there would be resumed)")
        args.keep.mkdir(parents=True, exist_ok=True)
        folder = args.keep
    else:
        folder = Path(tempfile.mkdtemp(prefix="gb-e2e-"))
    try:
        cfg = load_config(
            write_slice_config(
                folder / "bench.toml",
                objects=args.objects,
                grippers=args.grippers,
                n_candidates=args.candidates,
                store=folder / "store",
            )
        )
        lib_tasks = plan_library_tasks(cfg, BopDataset(cfg.dataset_root, split=cfg.split))
        for task in lib_tasks:  # once per mesh and gripper: cached before the timed run
            convex_decomposition(load_object_mesh(task.mesh_path), name=f"obj_{task.obj_id:06d}")
            get_gripper(task.gripper, grippers_dir=task.grippers_dir)
        print(
            f"slice: objects {args.objects} x {len(args.grippers)} grippers "
            f"({', '.join(args.grippers)}), {args.candidates} candidates, gt->gt with GDRNPP and "
            f"ZS6D, {args.workers} workers (process executor)"
        )
        summary, segments, t0, t1, per_stage, missed = run_slice(cfg, args.workers)
        rate, stage_rates = report_run(summary, segments, t0, t1, per_stage, missed)

        if args.pure_n > 0:
            n, cpu = pure_trials(lib_tasks, args.pure_n)
            pure = _rate(n, cpu)
            lib = segments[0]
            e2e_lib = _rate(lib.simulated, lib.cpu)
            e2e_all = _rate(summary.trials, t1.total - t0.total)
            print(
                f"\n2. pure trials: the first {args.pure_n} candidates of each of the "
                f"{len(lib_tasks)} libraries with run_trial alone: {n} trials, {cpu:.1f} CPU-s, "
                f"{pure:.2f} trials/CPU-s"
            )
            print(
                f"  end to end / pure trials: library stage {e2e_lib:.2f} / {pure:.2f} = "
                f"{e2e_lib / pure:.2f} (same mix); whole run {e2e_all:.2f} / {pure:.2f} = "
                f"{e2e_all / pure:.2f} (its mix also holds the evaluation trials)"
            )
    finally:
        if args.keep is None:
            shutil.rmtree(folder, ignore_errors=True)

    if not args.no_breakdown:
        breakdown(args)
    projection(rate, stage_rates, args.cores)


if __name__ == "__main__":
    main()
