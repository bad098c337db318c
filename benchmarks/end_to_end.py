"""End to end: trials per CPU-second of a real run, where the CPU goes, and the paper's hours.

1. **The run.** A real slice (YCB-V objects 2 cracker box, 6 tuna fish can, 14 mug by default,
   the nine real grippers, ``--candidates`` antipodal candidates per library, the real GDRNPP and
   ZS6D estimates, condition ``gt->gt``; ``ycbv_slice.write_slice_config``) is run by
   ``run_experiment(executor="process", workers=--workers)`` into a fresh store: both stages,
   sampling and store writes included (the convex decompositions and the gripper models are
   cached first, as once per mesh and gripper they would be; item 3 times them). The CPU time of
   the whole process tree (this process's ``time.process_time`` plus the workers': read from
   ``/proc`` at every progress event while they live, from ``getrusage(RUSAGE_CHILDREN)`` once
   the pool is joined) is cut at the runner's stage boundaries (its last library event, its last
   evaluation event). Per stage it prints the tasks, the trials simulated (the knife-edge check's
   re-runs and the shared gt runs included), the rows stored (the store's ``stage`` column:
   library, library_on_gt, gt, est; a shared gt run is stored once per estimator), CPU seconds,
   simulated trials / CPU-s and stored rows / CPU-s. Then the CPU of this process (dataset,
   planning, pose errors, results, store; the estimates are matched here while the workers build
   the libraries, so that CPU falls in the library stage) against the workers', the workers'
   start-up (one spawned worker measured apart) and the rates without it, and checks that the
   counts agree (store rows = the runner's stored trials + missed rows, per stage too; no trial
   after the last evaluation event, so the stages' trials are the runner's count; CPU readings
   that only rise).
2. **Pure trials.** The library stage of up to the first ``--pure-n`` candidates of every
   library of the run (their trials, then the knife-edge check's re-runs of the successes: the
   stage's mix), run again here with ``time.process_time`` around each ``run_trial`` only (world
   built beforehand): plain trials per CPU-second (what ``trial_profile.py`` measures), and
   "end to end / pure trials" (the library stage's simulated trials / CPU-s over it).
3. **Where the CPU goes outside run_trial.** One library task and its evaluation tasks
   (``--breakdown OBJ GRIPPER``; default the run's pair with the most stored rows) run serially in
   this process (``executor="serial"``, a fresh store and a fresh ``GRASPBENCH_CACHE``, so V-HACD
   runs) with CPU timers (``time.process_time``, exclusive of nested timed calls) on the library's
   functions: the trial proper (``run_trial`` minus its world lookup), mesh hashes (world-cache
   keys), world builds, convex decompositions, gripper models, mesh loading, sampling, candidate
   files, rows, task glue, shared gt row copies, planning, pose errors, store writes / reads /
   compaction, and the runner's rest (the remainder). A table of CPU seconds, shares (they sum to
   100 %) and ms per stored row; * marks what is paid once per mesh, gripper or run. The serial
   run has no process executor: its pickling of parts and rows is in item 1's "this process".
4. **Projection.** Hours for the paper's 18,882,842 stored rows (one per protocol trial) on
   ``--cores`` cores (default 64) at the run's stored rows / CPU-s (perfect scaling: CPU-seconds
   / cores), without the workers' start-up, and at the library and the evaluation stage's rates
   alone; and the rate that 3 h on 64 cores needs.

Run: ``.venv/bin/python benchmarks/end_to_end.py [--candidates 100] [--objects 2 6 14]
[--grippers ...] [--workers 2] [--cores 64] [--pure-n 20] [--breakdown 14 franka]
[--no-breakdown] [--keep DIR]``; ``--keep DIR`` keeps the run's config and store in ``DIR``
(empty or new). The paper samples 5000 candidates per library (``--candidates 5000``: hours
here); sampling's share per row depends on that count. With the defaults it takes about 5-10 min
on 2 free cores, most of it the run (the pure trials and the serial breakdown a minute or two);
run nothing else meanwhile: the CPU figures hold on a busy machine, the wall times do not.
"""

from __future__ import annotations

import argparse
import collections
import concurrent.futures as cf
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

import trimesh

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
from graspbench_core.grippers import GRIPPER_NAMES, GripperSpec, get_gripper
from graspbench_core.meshes import load_object_mesh
from graspbench_core.physics_world import clear_world_cache, convex_decomposition, get_world
from graspbench_core.protocol import TrialSpec
from graspbench_core.runner import ProgressEvent, RunSummary, run_experiment
from graspbench_core.stages import library_stage
from graspbench_core.store import ResultsStore
from graspbench_core.task_execution import warm_worker
from graspbench_core.tasks import LibraryTask, plan_library_tasks
from graspbench_core.trial import TrialResult, run_trial
from graspbench_core.trial_settings import TrialSettings, trial_settings_from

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
    """One stage of the run, between two CPU snapshots."""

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


@dataclass(frozen=True)
class RunFigures:
    """What item 1 measured."""

    summary: RunSummary
    segments: list[Segment]
    start: CpuSnapshot
    end: CpuSnapshot
    per_stage: dict[str, int]
    """Stored rows per ``stage`` column value (read from the store)."""
    missed: int
    workers: int
    """Worker processes seen during the run."""
    busiest: tuple[int, str]
    """The (object, gripper) with the most stored rows."""

    @property
    def cpu(self) -> float:
        return self.end.total - self.start.total

    @property
    def stored(self) -> int:
        return sum(self.per_stage.values())


def _rate(n: float, s: float) -> float:
    return n / s if s > 0 else float("nan")


def run_slice(cfg: ExperimentConfig, workers: int) -> RunFigures:
    """The timed run, cut at the runner's stage boundaries; the rows counted from the store."""
    clock = StageClock()
    t0 = CpuSnapshot.now()
    summary = run_experiment(cfg, executor="process", workers=workers, progress=clock)
    t1 = CpuSnapshot.now()  # the pool is shut down and joined: its CPU is in RUSAGE_CHILDREN
    rows = ResultsStore.open(cfg.store, read_only=True).read(
        columns=["stage", "outcome", "obj_id", "gripper"], categorical=False
    )
    per_stage = {str(s): int(n) for s, n in rows["stage"].value_counts().items()}
    lib_end, lib_trials = clock.last.get("library", (t0, 0))
    gt_trials = clock.last.get("gt", (lib_end, lib_trials))[1]
    eval_end, eval_trials = clock.last.get("eval", clock.last.get("gt", (lib_end, lib_trials)))
    sizes = rows.groupby(["obj_id", "gripper"]).size()
    obj, gripper = sizes.idxmax() if len(sizes) else (cfg.objects[-1], cfg.grippers[0])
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
    return RunFigures(
        summary=summary,
        segments=segments,
        start=t0,
        end=t1,
        per_stage=per_stage,
        missed=int((rows["outcome"] == "missed").sum()),
        workers=len(clock.workers),
        busiest=(int(obj), str(gripper)),
    )


def worker_startup_cpu(grippers: tuple[str, ...], grippers_dir: str | None) -> float:
    """CPU-s of one spawned worker until it is ready (interpreter, imports, the runner's
    warm-up: the grippers), as the process executor starts each of its workers."""
    ctx = multiprocessing.get_context("spawn")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    with cf.ProcessPoolExecutor(1, mp_context=ctx) as pool:
        pool.submit(warm_worker, tuple((g, grippers_dir) for g in grippers)).result()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)


def report_run(run: RunFigures, startup_s: float) -> dict[str, float]:
    """Print item 1; return stored rows / CPU-s: ``run`` (whole run), ``steady`` (without the
    workers' start-up), and per stage."""
    s, segs = run.summary, run.segments
    wall = run.end.wall - run.start.wall
    print(f"\n1. the run ({wall:.1f} s wall): per stage, CPU of the whole process tree")
    print(
        f"  {'stage':<27}{'tasks':>6}{'simulated':>10}{'stored':>8}{'CPU-s':>9}{'wall s':>8}"
        f"{'sim/CPU-s':>10}{'stored/CPU-s':>13}"
    )
    rates: dict[str, float] = {}
    for seg in segs:
        rates[seg.name] = _rate(seg.stored, seg.cpu) if seg.stored else float("nan")
        print(
            f"  {seg.name:<27}{seg.tasks:>6}{seg.simulated:>10}{seg.stored:>8}{seg.cpu:>9.1f}"
            f"{seg.wall:>8.1f}{_rate(seg.simulated, seg.cpu):>10.2f}{rates[seg.name]:>13.2f}"
        )
    print(
        f"  {'whole run':<27}{sum(x.tasks for x in segs):>6}{s.trials:>10}{run.stored:>8}"
        f"{run.cpu:>9.1f}{wall:>8.1f}{_rate(s.trials, run.cpu):>10.2f}"
        f"{_rate(run.stored, run.cpu):>13.2f}"
    )
    ev, lib = segs[1], segs[0]
    print(
        "  stored rows by stage column: "
        + ", ".join(f"{k} {run.per_stage.get(k, 0)}" for k in (*LIBRARY_STAGES, *EVAL_STAGES))
        + f" ({run.missed} of them missed: no trial). Simulated beyond the rows: the library's "
        f"{lib.simulated - lib.stored} knife-edge re-runs; the evaluation's {ev.gt_simulated} "
        f"shared gt runs (stored once per estimator) + {ev.simulated - ev.gt_simulated} at the "
        "estimates"
    )
    own, kids = run.end.own - run.start.own, run.end.children - run.start.children
    print(
        f"  CPU: this process {own:.1f} s ({own / run.cpu:.0%}: reading the dataset and the "
        f"estimates, planning, pose errors, results, store), workers {kids:.1f} s "
        f"({kids / run.cpu:.0%}: start-up, sampling, worlds, trials, rows); the trials' own wall "
        f"times sum to {s.trial_wall_s:.1f} s (wall, world builds included)"
    )
    fixed = run.workers * startup_s
    lib_cpu = lib.cpu - fixed
    print(
        f"  worker start-up (spawn, imports, grippers; measured apart): {startup_s:.2f} CPU-s x "
        f"{run.workers} workers = {fixed:.1f} CPU-s, in the library stage; without it the "
        f"library stage does {_rate(lib.simulated, lib_cpu):.2f} simulated / "
        f"{_rate(lib.stored, lib_cpu):.2f} stored per CPU-s, the whole run "
        f"{_rate(s.trials, run.cpu - fixed):.2f} / {_rate(run.stored, run.cpu - fixed):.2f}"
    )
    stored_by = s.stage_trials_stored
    lib_rows = sum(run.per_stage.get(k, 0) for k in LIBRARY_STAGES)
    eval_rows = sum(run.per_stage.get(k, 0) for k in EVAL_STAGES)
    checks = {
        "store rows = the runner's stored trials + missed rows": run.stored
        == s.trials_stored + run.missed,
        "per stage too": lib_rows == stored_by.get("library", 0)
        and eval_rows == stored_by.get("eval", 0) + run.missed,
        "no trial after the last evaluation event": segs[-1].simulated == 0
        and all(x.simulated >= 0 for x in segs),
        "CPU readings rise": all(x.cpu >= 0 for x in segs),
        "no failed task": not s.tasks_failed,
    }
    print(
        "  checks: "
        + "; ".join(f"{k}: {'yes' if ok else 'NO'}" for k, ok in checks.items())
        + (f" (failed: {s.tasks_failed})" if s.tasks_failed else "")
    )
    rates["run"] = _rate(run.stored, run.cpu)
    rates["steady"] = _rate(run.stored, run.cpu - fixed)
    rates["library"] = _rate(lib.stored, lib_cpu)
    return rates


# ------------------------------------------------------------------------ 2. pure trials
@dataclass
class BareTrials:
    """An ``Execute`` for :func:`library_stage`: each spec one bare ``run_trial`` in this process
    (as ``stages.run_trials``), with ``time.process_time`` around it."""

    spec: GripperSpec
    mesh: trimesh.Trimesh
    settings: TrialSettings
    trials: int = 0
    cpu_s: float = 0.0

    def __call__(self, plan: list[TrialSpec]) -> list[TrialResult]:
        out = []
        for t in plan:
            c = time.process_time()
            out.append(
                run_trial(self.spec, self.mesh, t.T_w2o, t.T_w2g, t.width_m, settings=self.settings)
            )
            self.cpu_s += time.process_time() - c
        self.trials += len(plan)
        return out


def pure_trials(lib_tasks: list[LibraryTask], n: int) -> tuple[int, float]:
    """The library stage (candidates, then the knife-edge check) of up to the first ``n``
    candidates of each library, CPU inside ``run_trial`` only; (trials, CPU-s)."""
    count, cpu = 0, 0.0
    for task in lib_tasks:
        grasps = GraspSet.load(task.grasps_path)
        if len(grasps) == 0:
            continue
        mesh = load_object_mesh(task.mesh_path)
        spec = get_gripper(task.gripper, grippers_dir=task.grippers_dir)
        settings = trial_settings_from(dict(task.trial_overrides))
        get_world(mesh, spec, settings.physics)  # built once, not part of a trial
        bare = BareTrials(spec, mesh, settings)
        library_stage(grasps, bare, settings, ids=range(min(n, len(grasps))))
        count, cpu = count + bare.trials, cpu + bare.cpu_s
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
    ("planning", "planning (instances, estimates, tasks) *"),
    ("pose_errors", "pose errors (planning)"),
    ("store_write", "store: write_task"),
    ("store_read", "store: reads, plan, done tasks"),
    ("store_compact", "store: compact"),
    ("rest", "runner rest (dataset, config, store open, scheduling)"),
)
ONCE = ("vhacd", "gripper", "mesh", "planning")
"""Once per mesh, gripper (per worker for meshes and grippers) or run (planning: it grows with
the dataset and the estimates, not with the candidates): amortised in the paper's run."""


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


def breakdown(obj: int, gripper: str, n_candidates: int) -> None:
    """Item 3: the serial run of one (object, gripper) with CPU timers, and its table."""
    with tempfile.TemporaryDirectory(prefix="gb-e2e-breakdown-") as tmp:
        folder = Path(tmp)
        cfg = load_config(
            write_slice_config(
                folder / "bench.toml",
                objects=[obj],
                grippers=[gripper],
                n_candidates=n_candidates,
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
        "and cache), CPU exclusive of nested timed calls; * = once per mesh, gripper or run"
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
        f"({(outside - once) / (total - once):.1%} without the * costs; "
        f"{1000 * (outside - once) / max(rows, 1):.2f} ms per stored row); trials proper "
        f"{_rate(timers.calls['trial'], trial):.2f} trials/CPU-s"
    )


# ------------------------------------------------------------------------ 4. projection
def projection(rates: dict[str, float], cores: int) -> None:
    """Item 4: the paper's hours on ``cores`` cores at the measured rates, and the needed rate."""

    def hours(r: float) -> str:
        return f"{PAPER_ROWS / r / cores / 3600:.1f} h" if r > 0 else "n/a"

    need = PAPER_ROWS / (TARGET_HOURS * 3600 * TARGET_CORES)
    run, steady = rates["run"], rates["steady"]
    print(
        f"\n4. projection: the paper's {PAPER_ROWS:,} stored rows on {cores} cores "
        "(perfect scaling: CPU-seconds / cores)"
    )
    print(f"  at the whole run's {run:.2f} stored rows/CPU-s: {hours(run)}")
    print(f"  without the workers' start-up ({steady:.2f}/CPU-s): {hours(steady)}")
    for name, label in (("library", "library (no start-up)"), ("evaluation", "evaluation")):
        r = rates.get(name, float("nan"))
        if r == r:  # not NaN
            print(f"  if every row cost as in the {label} stage ({r:.2f}/CPU-s): {hours(r)}")
    extra = (
        f" (for {TARGET_HOURS:g} h on {cores} cores: "
        f"{PAPER_ROWS / (TARGET_HOURS * 3600 * cores):.2f}/CPU-s)"
        if cores != TARGET_CORES
        else ""
    )
    print(
        f"  needed for {TARGET_HOURS:g} h on {TARGET_CORES} cores: {need:.2f} stored rows/CPU-s"
        f"{extra}; the whole run's rate is {run / need:.2f}x of it"
    )


# ------------------------------------------------------------------------ main
def main() -> None:
    """Items 1-4 of the docstring."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", type=int, nargs="+", default=[2, 6, 14])
    ap.add_argument("--grippers", nargs="+", default=list(GRIPPER_NAMES))
    ap.add_argument("--candidates", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cores", type=int, default=TARGET_CORES, help="cores of the projection")
    ap.add_argument("--pure-n", type=int, default=20, help="item 2: candidates per library")
    ap.add_argument(
        "--breakdown",
        nargs=2,
        metavar=("OBJ", "GRIPPER"),
        default=None,
        help="item 3's pair (default: the run's pair with the most stored rows)",
    )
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
        grippers_dir = str(cfg.gripper_assets) if cfg.gripper_assets else None
        startup = worker_startup_cpu(tuple(cfg.grippers), grippers_dir)
        print(
            f"slice: objects {args.objects} x {len(args.grippers)} grippers "
            f"({', '.join(args.grippers)}), {args.candidates} candidates, gt->gt with GDRNPP and "
            f"ZS6D, {args.workers} workers (process executor)"
        )
        run = run_slice(cfg, args.workers)
        rates = report_run(run, startup)

        if args.pure_n > 0:
            n, cpu = pure_trials(lib_tasks, args.pure_n)
            pure = _rate(n, cpu)
            lib = run.segments[0]
            e2e = _rate(lib.simulated, lib.cpu)
            e2e_steady = _rate(lib.simulated, lib.cpu - run.workers * startup)
            e2e_all = _rate(run.summary.trials, run.cpu)
            print(
                f"\n2. pure trials: the library stage (knife-edge check included) of up to the "
                f"first {args.pure_n} candidates of each of the {len(lib_tasks)} libraries, CPU "
                f"inside run_trial only (world built before): {n} trials, {cpu:.1f} CPU-s, "
                f"{pure:.2f} trials/CPU-s"
            )
            print(
                f"  end to end / pure trials: library stage {e2e:.2f} / {pure:.2f} = "
                f"{e2e / pure:.2f} (same mix; {e2e_steady / pure:.2f} without the workers' "
                f"start-up); whole run {e2e_all:.2f} / {pure:.2f} = {e2e_all / pure:.2f} (its mix "
                "also holds the evaluation trials)"
            )
    finally:
        if args.keep is None:
            shutil.rmtree(folder, ignore_errors=True)

    if not args.no_breakdown:
        obj, gripper = args.breakdown or run.busiest
        breakdown(int(obj), str(gripper), args.candidates)
    projection(rates, args.cores)


if __name__ == "__main__":
    main()
