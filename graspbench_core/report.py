"""The HTML report: every figure on one self-contained page, and the numbers behind each as CSV.

``write_report(rows, out_html)`` writes ``out_html`` (plotly.js inlined once, no network needed to
view it) and, next to it, ``<stem>-<table>.csv`` for every table a figure shows
(:func:`graspbench_core.figures.all_figures`). All files are written atomically.
"""

from __future__ import annotations

import html
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
from plotly.offline import get_plotlyjs

from . import __version__
from .atomic import atomic_write_bytes
from .figures import FigureResult, all_figures
from .metrics import OUTCOME_SHARE_DEFINITION, candidate_sets
from .store import ResultsStore
from .vocabulary import OUTCOMES, STAGES

__all__ = ["ReportFiles", "report_store", "write_report"]

log = logging.getLogger(__name__)

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1200px; color: #222; }
h1 { margin-bottom: 0.2em; } h2 { margin-top: 2em; border-bottom: 1px solid #ddd; }
table.summary { border-collapse: collapse; margin: 0.5em 0; }
table.summary td, table.summary th { border: 1px solid #ccc; padding: 2px 8px; text-align: right; }
table.summary th:first-child, table.summary td:first-child { text-align: left; }
.meta { color: #666; font-size: 0.9em; } .csv { font-size: 0.9em; }
"""


@dataclass(frozen=True)
class ReportFiles:
    """What :func:`write_report` wrote."""

    html: Path
    csv: dict[str, Path]
    """Table name -> CSV file."""
    figures: tuple[str, ...]
    """Figure names, in page order (also the HTML anchors)."""


def _summary_table(rows: pd.DataFrame) -> str:
    head = "".join(f"<th>{o}</th>" for o in OUTCOMES)
    lines = [f"<table class='summary'><tr><th>stage</th><th>rows</th>{head}</tr>"]
    for stage in STAGES:
        sub = rows.loc[rows["stage"] == stage, "outcome"].astype(str)
        counts = sub.value_counts()
        cells = "".join(f"<td>{int(counts.get(o, 0)):,}</td>" for o in OUTCOMES)
        lines.append(f"<tr><td>{stage}</td><td>{len(sub):,}</td>{cells}</tr>")
    lines.append("</table>")
    return "\n".join(lines)


def _definitions(rows: pd.DataFrame, figures: list[FigureResult]) -> str:
    """What every number of the page means: the protocol's definitions, in words."""
    counts = next((t for f in figures for name, t in f.tables if name == "instance_counts"), None)
    items = [
        f"Candidates: {html.escape(candidate_sets(rows))}. S_gen = library successes / "
        "candidates per (mesh, gripper, object); an (object, gripper) without any candidate "
        "has S_gen 0.",
        "S_est = grasps that succeed at the estimated pose / grasps that succeed at the true "
        "pose (G_gt), per instance and gripper; an instance with an empty G_gt is left out, an "
        "instance the estimator missed counts as 0 under missing = fail.",
        "Means of S_est are over instances; intervals are 95 % percentile bootstraps that "
        "resample instances (all grippers of an instance together); comparisons of two "
        "estimators are paired on the instances both were run on; correlations with the pose "
        "errors use one point per (instance, estimator), S_est averaged over the grippers "
        "(per-gripper correlations are in the CSV tables).",
        html.escape(OUTCOME_SHARE_DEFINITION),
    ]
    out = ["<h2>Definitions</h2><ul>", *(f"<li>{i}</li>" for i in items), "</ul>"]
    if counts is not None and len(counts):
        cols = ["estimator", "condition", "gripper", "n_instances", "n_detected", "n_missed",
                "missing", "n_empty_G_gt", "n_in_s_est"]  # fmt: skip
        out.append("<table class='summary'><tr>")
        out.append("".join(f"<th>{c}</th>" for c in cols) + "</tr>")
        for r in counts[cols].itertuples(index=False):
            out.append("<tr>" + "".join(f"<td>{html.escape(str(v))}</td>" for v in r) + "</tr>")
        out.append("</table>")
    return "\n".join(out)


def write_report(
    rows: pd.DataFrame,
    out_html: str | Path,
    *,
    title: str = "graspbench report",
    source: str = "",
    figures: list[FigureResult] | None = None,
) -> ReportFiles:
    """Write the report page for ``rows`` (results rows, e.g. ``ResultsStore.read()``).

    ``source`` is shown under the title (e.g. the store path and its config hash). ``figures``
    may be passed when already built (defaults to ``all_figures(rows)``).
    """
    out_html = Path(out_html)
    if out_html.suffix.lower() not in (".html", ".htm"):
        raise ValueError(f"report output {out_html}: expected a .html file name")
    out_html.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    figures = all_figures(rows) if figures is None else figures
    csv_paths: dict[str, Path] = {}
    sections = []
    toc = []
    for fig in figures:
        links = []
        for table_name, table in fig.tables:
            if table_name in csv_paths:
                raise ValueError(f"report: two figures produce a table named {table_name!r}")
            path = out_html.with_name(f"{out_html.stem}-{table_name}.csv")
            atomic_write_bytes(path, table.to_csv(index=False).encode("utf-8"))
            csv_paths[table_name] = path
            links.append(f"<a href='{html.escape(path.name)}'>{html.escape(path.name)}</a>")
        div = fig.figure.to_html(
            full_html=False,
            include_plotlyjs=False,
            div_id=f"fig-{fig.name}",
            config={"responsive": True, "displaylogo": False},
        )
        name, ftitle = html.escape(fig.name), html.escape(fig.title)
        sections.append(
            f"<section id='{name}'><h2>{ftitle}</h2>\n{div}\n"
            f"<p class='csv'>Numbers behind this figure: {', '.join(links)}</p></section>"
        )
        toc.append(f"<li><a href='#{name}'>{ftitle}</a></li>")
    generated = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
    page = "\n".join(
        [
            "<!DOCTYPE html>",
            "<html lang='en'><head><meta charset='utf-8'>",
            f"<title>{html.escape(title)}</title>",
            f"<style>{_STYLE}</style>",
            f"<script type='text/javascript'>{get_plotlyjs()}</script>",
            "</head><body>",
            f"<h1>{html.escape(title)}</h1>",
            f"<p class='meta'>{html.escape(source)}<br>generated {generated} by graspbench "
            f"{__version__}; {len(rows):,} trial rows</p>",
            _summary_table(rows),
            _definitions(rows, figures),
            f"<ul>{''.join(toc)}</ul>",
            *sections,
            "</body></html>",
        ]
    )
    atomic_write_bytes(out_html, page.encode("utf-8"))
    log.info(
        "wrote report %s (%d figures) in %.1f s", out_html, len(figures), time.perf_counter() - t0
    )
    return ReportFiles(html=out_html, csv=csv_paths, figures=tuple(f.name for f in figures))


def report_store(
    store: str | Path | ResultsStore, out_html: str | Path, *, title: str | None = None
) -> ReportFiles:
    """Read a results store and write its report (see :func:`write_report`)."""
    st = store if isinstance(store, ResultsStore) else ResultsStore.open(store)
    rows = st.read()
    source = f"results store {st.root} (config hash {', '.join(st.config_hashes)})"
    figures = all_figures(
        rows,
        no_candidates=st.libraries_without_candidates(),
        planned_instances=st.planned_instances(),
    )
    return write_report(
        rows,
        out_html,
        title=title or f"graspbench report: {st.root.name}",
        source=source,
        figures=figures,
    )
