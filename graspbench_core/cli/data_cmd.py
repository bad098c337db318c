"""``graspbench data``: the demo dataset (``make-demo``) and real-data fetchers (``fetch``)."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from .fetch_cmd import register_fetch


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "data", help="make the synthetic demo dataset, or fetch real data (models, grippers)"
    )
    sub = parser.add_subparsers(dest="data_command", metavar="DATA_COMMAND")
    register_fetch(sub)
    demo = sub.add_parser(
        "make-demo",
        help="write the synthetic demo dataset (BOP layout) and its experiment config",
        description="Write the complete, deterministic, synthetic demo dataset in BOP layout: "
        "21 procedural YCB-V proxies, settled table scenes, eight synthetic reconstructions "
        "and synthetic pose estimates, plus an experiment config. A folder that already holds "
        "the demo of the same version and seed is reused.",
    )
    demo.add_argument(
        "--out",
        type=Path,
        default=None,
        help="dataset folder (default: the per-user cache folder)",
    )
    demo.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    demo.add_argument("--force", action="store_true", help="regenerate even if present")
    demo.set_defaults(func=_make_demo)
    check = sub.add_parser(
        "check",
        help="check every file of a BOP dataset split (and results CSVs) and list the problems",
        description="Read and cross-check models_info.json, the model meshes (units against the "
        "diameter), scene_camera.json, scene_gt.json and scene_gt_info.json of every scene, and "
        "the given results CSVs. Exit status 1 when anything is wrong.",
    )
    check.add_argument("dataset", type=Path, help="BOP dataset folder (has models/)")
    check.add_argument("--split", default="test", help="split folder (default: test)")
    check.add_argument("--results", type=Path, nargs="*", default=[], help="results CSVs")
    check.add_argument("--no-meshes", action="store_true", help="skip loading the model meshes")
    check.set_defaults(func=_check)
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])


def _check(args: argparse.Namespace) -> int:
    from ..bop import check_dataset

    report = check_dataset(
        args.dataset, split=args.split, meshes=not args.no_meshes, results=args.results
    )
    print(
        f"{report.root}/{report.split}: {report.n_objects} objects, {report.n_scenes} scenes, "
        f"{report.n_images} images, {report.n_instances} GT instances"
        + (f", {report.n_estimates} estimates" if args.results else "")
    )
    for problem in report.problems:
        print(f"problem: {problem}")
    print("OK" if report.ok else f"{len(report.problems)} problem(s)")
    return 0 if report.ok else 1


def _make_demo(args: argparse.Namespace) -> int:
    from ..demo.make import make_demo

    what = "regenerating" if args.force else "generating or reusing"
    print(f"graspbench data make-demo: {what} the demo dataset ...", flush=True)
    logging.getLogger("graspbench_core.demo").setLevel(logging.INFO)
    result = make_demo(args.out, seed=args.seed, force=args.force)
    verb = "reused" if result.reused else f"generated in {result.elapsed_s:.1f} s"
    print(f"demo dataset {verb}: {result.root}")
    print(f"experiment config: {result.config_path}")
    print("everything in it is synthetic (see graspbench_demo.json)")
    return 0
