"""``graspbench run CONFIG``: run (or resume) an experiment into its results store."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..executors import DEFAULT_NODE_LOSS_TIMEOUT_S, EXECUTORS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run or resume an experiment (library building, then evaluation) into its store",
        description="Plan every task of the experiment config and run those the results store "
        "does not hold yet. Killed at any moment, the same command resumes.",
    )
    p.add_argument("config", type=Path, help="experiment config (TOML)")
    p.add_argument(
        "--executor",
        choices=EXECUTORS,
        default="ray",
        help="where tasks run: ray (default; a local Ray instance unless --address), process "
        "(local process pool) or serial (this process, for debugging)",
    )
    p.add_argument("--address", default=None, help="join the Ray cluster at this address")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: CPUs)")
    p.add_argument(
        "--force",
        action="store_true",
        help="add to a store made with different results-changing settings (mixes results)",
    )
    p.add_argument(
        "--no-share-gt",
        dest="share_gt",
        action="store_false",
        help="run the gt trials of an instance in every evaluation task instead of once per "
        "(instance, gripper, library) for all estimators and conditions (same rows, slower)",
    )
    p.add_argument(
        "--node-loss-timeout",
        type=float,
        default=DEFAULT_NODE_LOSS_TIMEOUT_S,
        metavar="SECONDS",
        help="on a Ray cluster, stop after this long without a node that can run tasks "
        f"(default {DEFAULT_NODE_LOSS_TIMEOUT_S:g}); finished tasks are kept and the same "
        "command resumes",
    )
    p.add_argument(
        "--ray-temp-dir",
        type=Path,
        default=None,
        help="where a local Ray instance keeps its session files and logs, kept after the run "
        "(default: a scratch folder in the system temp folder, removed when the run ends)",
    )
    p.set_defaults(func=run)


class _Progress:
    """A tqdm bar per stage: tasks, trials per second and ETA."""

    def __init__(self) -> None:
        self.bar = None
        self.stage = None

    def __call__(self, ev) -> None:
        from tqdm import tqdm

        if ev.stage != self.stage:
            self.close()
            self.stage = ev.stage
            self.bar = tqdm(
                total=ev.tasks_total, desc=f"{ev.stage:>7}", unit="task", file=sys.stdout
            )
        bar = self.bar
        assert bar is not None  # made when the stage began
        bar.update(ev.tasks_done - bar.n)
        rate = ev.trials / ev.elapsed_s if ev.elapsed_s > 0 else 0.0
        bar.set_postfix_str(f"{ev.trials} trials, {rate:.1f} trials/s")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def run(args: argparse.Namespace) -> int:
    from ..config import load_config
    from ..runner import run_experiment

    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers: expected a positive number, got {args.workers}")
    if not args.node_loss_timeout > 0:
        raise ValueError(
            "--node-loss-timeout: expected a positive number of seconds, got "
            f"{args.node_loss_timeout}"
        )
    cfg = load_config(args.config)  # every config problem surfaces here, before any work
    print(
        f"experiment {cfg.path}: {len(cfg.objects)} objects x {len(cfg.grippers)} grippers, "
        f"{len(cfg.mesh_sources)} mesh sources, {len(cfg.evaluations())} evaluations; "
        f"store {cfg.store}"
    )
    bar = _Progress()
    try:
        summary = run_experiment(
            cfg,
            executor=args.executor,
            workers=args.workers,
            address=args.address,
            allow_mixed=args.force,
            progress=bar,
            share_gt=args.share_gt,
            ray_temp_dir=args.ray_temp_dir,
            node_loss_timeout_s=args.node_loss_timeout,
        )
    finally:
        bar.close()
    print()
    print(f"{'stage':<10}{'run':>8}{'skipped':>10}{'failed':>8}")
    for stage in ("library", "eval"):
        failed = len(summary.tasks_failed.get(stage, []))
        print(
            f"{stage:<10}{summary.tasks_run.get(stage, 0):>8}"
            f"{summary.tasks_skipped.get(stage, 0):>10}{failed:>8}"
        )
    outcomes = ", ".join(f"{k} {v}" for k, v in sorted(summary.outcomes.items()))
    print(
        f"trials: {summary.trials} simulated in {summary.wall_s:.1f} s "
        f"({summary.trials_per_s:.1f} trials/s), {summary.trials_stored} stored "
        f"({summary.trials_stored_per_s:.1f} trials/s); outcomes: {outcomes or '-'}"
    )
    if summary.missed_instances:
        print(f"instances without an estimate (no trials): {summary.missed_instances}")
    if summary.blocked:
        print(f"evaluation tasks waiting for a failed library: {summary.blocked} (rerun to retry)")
    failed = [t for ts in summary.tasks_failed.values() for t in ts]
    if failed:
        print(f"{len(failed)} task(s) failed; see `graspbench status {cfg.store}`", file=sys.stderr)
        return 1
    return 0
