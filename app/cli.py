"""``graspbench demo`` and ``graspbench serve``: the inspector web app's commands.

They are registered from the app's side (the ``graspbench.commands`` entry point in
``pyproject.toml``), so the core library never imports the app.
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

from graspbench_core.cli.common import add_grippers_argument


def _add_host_port(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--host",
        default="127.0.0.1",
        help="interface to listen on (default 127.0.0.1: this machine only; 0.0.0.0 for all)",
    )
    parser.add_argument(
        "--port", type=int, default=8080, help="port (default 8080; a busy port is incremented)"
    )
    parser.add_argument(
        "--allow-origin",
        action="append",
        default=[],
        metavar="ORIGIN",
        help="also accept WebSockets from pages of this origin (scheme://host[:port], e.g. a "
        "reverse proxy's public address; repeatable). Pages of any other site are refused",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=2,
        help="trial workers for evaluations and live trials, shared by all clients (default 2)",
    )
    parser.add_argument(
        "--interactive-workers",
        type=int,
        default=4,
        help="more workers that take only Run trial clicks, so a click never waits (default 4)",
    )
    parser.add_argument(
        "--worker-kind",
        choices=("process", "thread"),
        default="process",
        help="trial workers as processes (default: parallel, crash-safe) or threads (debugging)",
    )
    parser.add_argument(
        "--export-dir",
        type=Path,
        default=None,
        help="folder for exported replays (default: <per-user cache>/exports; each export is "
        "also sent to the browser as a zip)",
    )


def register(subparsers: argparse._SubParsersAction) -> None:
    demo = subparsers.add_parser(
        "demo",
        help="open the inspector on the built-in synthetic demo dataset",
        description="Start the inspector web app on the embedded demo dataset (generated into "
        "the per-user cache on first use, reused afterwards) and print its URL.",
    )
    _add_host_port(demo)
    demo.add_argument("--seed", type=int, default=0, help="demo dataset seed (default 0)")
    demo.set_defaults(func=_run_demo)

    serve = subparsers.add_parser(
        "serve",
        help="open the inspector on an experiment (CONFIG) or a BOP dataset",
        description="Start the inspector web app on an experiment file (the TOML that "
        "`graspbench run` takes: grasp k is the experiment's grasp k, evaluations give the rows "
        "the runner would store) with an optional results store; or, without CONFIG, on a BOP "
        "dataset folder with optional pose estimates, reconstructions, gripper models and a "
        "results store (sampling: --candidates, --seed).",
    )
    serve.add_argument(
        "config",
        type=Path,
        nargs="?",
        default=None,
        metavar="CONFIG",
        help="experiment TOML (as for `graspbench run`); replaces --dataset, --results, "
        "--recon, --grippers and --split",
    )
    serve.add_argument("--dataset", type=Path, default=None, help="BOP dataset folder")
    serve.add_argument(
        "--results",
        type=Path,
        nargs="+",
        default=[],
        metavar="CSV",
        help="BOP results CSVs ({method}_{dataset}-{split}.csv)",
    )
    serve.add_argument(
        "--recon", type=Path, default=None, help="reconstructions folder (<method>/obj_*.ply)"
    )
    add_grippers_argument(serve)
    serve.add_argument("--store", type=Path, default=None, help="results store (graspbench run)")
    serve.add_argument("--split", default="test", help="dataset split folder (default test)")
    serve.add_argument(
        "--candidates",
        type=int,
        default=None,
        help="without CONFIG: grasp candidates per (mesh, gripper, object) (default 120, or "
        "the store's)",
    )
    serve.add_argument(
        "--seed", type=int, default=0, help="without CONFIG: the sampling seed (default 0)"
    )
    _add_host_port(serve)
    serve.set_defaults(func=_run_serve)


def _serve(data_kwargs: dict, args: argparse.Namespace, *, title: str) -> int:
    from app.model.data import InspectorData
    from app.view.server import InspectorServer
    from app.view.session import SessionOptions

    t0 = time.perf_counter()
    logging.getLogger("app").setLevel(logging.INFO)
    if "experiment" in data_kwargs:
        data = InspectorData.from_config(data_kwargs["experiment"], store=data_kwargs["store"])
    else:
        data = InspectorData(**data_kwargs)
    for p in data.problems:
        print(f"problem: {p}")
    server = InspectorServer(
        data,
        host=args.host,
        port=args.port,
        workers=args.workers,
        worker_kind=args.worker_kind,
        interactive_workers=args.interactive_workers,
        options=SessionOptions(export_dir="" if args.export_dir is None else str(args.export_dir)),
        allow_origins=args.allow_origin,
    )
    background = None
    if data_kwargs.get("demo_results") and data.experiment is not None:
        from app.model.demo_results import DemoResults

        background = DemoResults(data.experiment, workers=2, on_rows=data.rows_changed)
        # registered before the first-view scout starts: it waits for these rows
        data.add_row_source(background.rows, ready=background.done)
        data.background_note = background.describe
    server.prewarm()
    if background is not None:
        background.start()
        print(f"demo results: {background.store_path} (gt->gt, computed once in the background)")
    print(f"graspbench {title}: {data.summary().replace('**', '')}")
    print(data.settings_summary().replace("**", "").replace("`", ""))
    print(f"inspector ready in {time.perf_counter() - t0:.1f} s at {server.url}", flush=True)
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(f"warning: listening on {args.host}: anyone who can reach it can use it")
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        print("stopping")
    finally:
        server.stop()
    return 0


def _run_serve(args: argparse.Namespace) -> int:
    if args.config is not None:
        from graspbench_core.config import load_config

        clash = [
            flag
            for flag, value in (
                ("--dataset", args.dataset),
                ("--results", args.results),
                ("--recon", args.recon),
                ("--candidates", args.candidates),
            )
            if value
        ]
        if clash:
            raise ValueError(
                f"serve {args.config}: {', '.join(clash)} cannot be combined with an experiment "
                "file (it says the dataset, estimators, reconstructions and sampling)"
            )
        cfg = load_config(args.config)  # refused exactly as `run` refuses it, before serving
        return _serve({"experiment": cfg, "store": args.store}, args, title="serve")
    if args.dataset is None:
        raise ValueError("serve: give an experiment file (CONFIG) or --dataset DIR")
    if not args.dataset.exists():
        raise FileNotFoundError(f"--dataset {args.dataset}: folder not found")
    kwargs = {
        "dataset": args.dataset,
        "results": args.results,
        "recon": args.recon,
        "grippers_dir": args.grippers,
        "store": args.store,
        "split": args.split,
        "seed": args.seed,
    }
    if args.candidates is not None:
        if args.candidates < 1:
            raise ValueError(f"--candidates {args.candidates}: expected a positive integer")
        kwargs["n_candidates"] = args.candidates
    return _serve(kwargs, args, title="serve")


def demo_experiment(root: Path):
    """The demo experiment (its TOML beside the generated dataset), the one `graspbench demo`
    opens: the inspector's candidates and settings are that experiment's."""
    from graspbench_core.config import load_config
    from graspbench_core.demo.make import CONFIG_FILE

    return load_config(root / CONFIG_FILE)


def demo_inspector_data(root: Path):
    """The :class:`~app.model.data.InspectorData` `graspbench demo` serves for a demo folder."""
    from app.model.data import InspectorData

    return InspectorData.from_config(demo_experiment(root))


def _run_demo(args: argparse.Namespace) -> int:
    from graspbench_core.demo.make import make_demo

    t0 = time.perf_counter()
    print("graspbench demo: preparing the synthetic demo dataset ...", flush=True)
    demo = make_demo(seed=args.seed)
    verb = "reused" if demo.reused else "generated"
    print(f"demo dataset {verb} in {time.perf_counter() - t0:.1f} s: {demo.root}")
    cfg = demo_experiment(demo.root)
    print(f"demo experiment: {cfg.path}")
    return _serve({"experiment": cfg, "store": None, "demo_results": True}, args, title="demo")
