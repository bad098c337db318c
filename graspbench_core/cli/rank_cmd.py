"""``graspbench rank STORE``: the per-object gripper ranking of a store's libraries."""

from __future__ import annotations

import argparse
from pathlib import Path

from .common import check_output_file


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "rank",
        help="rank the grippers per object by S_gen (best first), with failure counts",
        description="Per object (best grasped first), every gripper ranked by S_gen on the "
        "library rows of one mesh source, with its failure counts; then which gripper is best "
        "on how many objects (ties as ties, objects no gripper grasps as 'none', and whether "
        "the best is distinguishable from the runner-up by a bootstrap over candidates). "
        "Printed, and written as CSV and Markdown.",
    )
    p.add_argument("store", type=Path, metavar="STORE", help="results store folder")
    p.add_argument("--mesh-source", default="gt", help="the library's mesh source (default: gt)")
    p.add_argument(
        "--out",
        type=Path,
        default=Path("gripper_ranking"),
        metavar="PREFIX",
        help="write PREFIX.csv (one row per object and gripper) and PREFIX.md "
        "(default: gripper_ranking)",
    )
    p.set_defaults(func=run)


def _markdown(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    from ..atomic import atomic_write_text
    from ..gripper_study import best_gripper_share, best_grippers, gripper_ranking
    from ..metrics import order_grippers
    from ..store import ResultsStore
    from ..vocabulary import OUTCOMES

    csv_path = args.out.with_name(args.out.name + ".csv")
    md_path = args.out.with_name(args.out.name + ".md")
    for path in (csv_path, md_path):
        check_output_file(path, option="--out")
    store = ResultsStore.open(args.store, read_only=True)
    rows = store.read(where={"stage": "library"})
    no_candidates = store.libraries_without_candidates()
    ranking = gripper_ranking(rows, mesh_source=args.mesh_source, no_candidates=no_candidates)
    if ranking.empty:
        raise ValueError(
            f"results store {args.store}: no library rows on mesh source {args.mesh_source!r}"
        )
    best = best_grippers(rows, mesh_source=args.mesh_source, no_candidates=no_candidates)
    grippers = order_grippers(list(ranking["gripper"].astype(str).unique()))
    share = best_gripper_share(best, grippers)
    failures = [  # library trials are never "missed"; "error" only when some are
        o
        for o in OUTCOMES
        if o not in ("success", "missed")
        and f"n_{o}" in ranking.columns
        and (o != "error" or ranking["n_error"].any())
    ]

    header = ["object", "mean S_gen", "rank", "gripper", "S_gen", "candidates", *failures]
    table = [
        [
            str(int(r["obj_id"])),
            f"{r['object_mean_s_gen']:.3f}",
            str(int(r["rank"])),
            str(r["gripper"]),
            f"{r['s_gen']:.3f}",
            str(int(r["n_candidates"])),
            *(str(int(r[f"n_{o}"])) for o in failures),
        ]
        for _, r in ranking.iterrows()
    ]
    best_header = ["object", "best", "S_gen", "runner-up", "its S_gen", "difference (95 %)"]
    best_header.append("clearly best")
    best_rows = [
        [
            str(int(r.obj_id)),  # type: ignore[arg-type]
            str(r.best),
            f"{r.best_s_gen:.3f}",
            str(r.runner_up) or "-",
            "-" if r.runner_up == "" else f"{r.runner_up_s_gen:.3f}",
            "-"
            if r.difference_low != r.difference_low  # NaN: a tie or no runner-up
            else f"{r.difference_low:+.3f} .. {r.difference_high:+.3f}",
            "yes" if r.clear else "no",
        ]
        for r in best.itertuples()
    ]
    share_header = ["gripper", "best alone", "of which clearly", "tied", "objects"]
    share_rows = [
        [
            str(r.gripper),
            str(r.n_best_alone),
            str(r.n_clear),
            str(r.n_tied),
            str(r.objects) or "-",
        ]
        for r in share.itertuples()
    ]
    n_obj = len(best)
    text = (
        f"# Gripper ranking: {args.store} ({args.mesh_source} meshes, {n_obj} objects)\n\n"
        + _markdown(header, table)
        + "\n## Best gripper per object\n\n"
        + _markdown(best_header, best_rows)
        + "\n## Objects per best gripper (ties counted for every tied gripper)\n\n"
        + _markdown(share_header, share_rows)
    )
    atomic_write_text(csv_path, ranking.to_csv(index=False))
    atomic_write_text(md_path, text)
    print(text, end="")
    print(f"\nwrote {csv_path} and {md_path}")
    return 0
