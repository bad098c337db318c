"""Benchmark: the paper's reconstruction finding (its Fig. 4) on real reconstructions.

Runs a library-only experiment (``conditions = []``) on the 14 YCB-V objects that have a real
Poisson reconstruction in ``../shared/data/ycbv/recon/berkeley_poisson`` (the YCB set's own
Berkeley RGB-D reconstructions, registered into the BOP frame), with the nine real grippers:
for each (mesh, gripper, object) ``--candidates`` antipodal candidates sampled on that mesh and
simulated at the canonical pose; for the reconstruction also the same candidates executed on the
GT object (PROTOCOL.md, "Grasp library"). Then prints, from the store's rows:

(a) per gripper: S_gen on the GT mesh, on the reconstruction ("simulated on the mesh planned
    on") and of the reconstruction's candidates executed on the GT object, each a mean over the
    objects with a 95 % bootstrap interval resampling objects; the outcome breakdown of each
    reading; and the transfer: the share of the reconstruction's library successes that also
    succeed on the GT object (the paper's "grasps that work on the reconstruction work on the
    real object"), with how the others end;
(b) per object: the three S_gen (mean over the grippers) beside the reconstruction's errors from
    ``registration.json`` (recon-to-GT and GT-to-recon mean / p95 in mm, its watertight flag),
    and both meshes' watertightness and volume ratio as the pipeline loads them;
(c) Spearman's rank correlation over objects of the S_gen drop (GT mesh minus reconstruction,
    GT mesh minus executed-on-GT) with the reconstruction errors, with a 95 % bootstrap interval
    resampling objects.

The knife-edge check of the library successes (it only sets the stored ``robust`` flag, never
an outcome or S_gen) is skipped unless ``--knife-edge``.

Run: ``nice .venv/bin/python benchmarks/reconstructions.py [--candidates 20] [--objects 1 6 14]
[--grippers franka wsg_50] [--workers 2] [--store DIR]`` (a ``--store`` is reused: finished
tasks are skipped, so the same command resumes; without one the store is a temporary folder).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shlex
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats
from ycbv_slice import DATA

from graspbench_core.config import load_config
from graspbench_core.executors import ExecutorName
from graspbench_core.grasps import GraspSet
from graspbench_core.grippers import GRIPPER_NAMES
from graspbench_core.meshes import check_mesh, load_object_mesh
from graspbench_core.metrics import (
    NoCandidates,
    mesh_source_s_gen_table,
    outcome_table,
    s_gen_table,
)
from graspbench_core.runner import RunSummary, run_experiment
from graspbench_core.statistics import DEFAULT_BOOTSTRAP, bootstrap_mean_ci
from graspbench_core.store import ResultsStore
from graspbench_core.vocabulary import TRIAL_OUTCOMES

RECON = "berkeley_poisson"
"""The mesh source name of the real reconstructions."""
RECON_DIR = DATA / "ycbv" / "recon" / RECON
REGISTRATION = RECON_DIR / "registration.json"
ERROR_MEASURES: tuple[str, ...] = (
    "recon_to_gt_mean_mm",
    "recon_to_gt_p95_mm",
    "gt_to_recon_mean_mm",
    "gt_to_recon_p95_mm",
)
"""The reconstruction errors of ``registration.json`` (mm), per object."""
READINGS: tuple[tuple[str, str], ...] = (
    ("gt", "GT mesh"),
    ("recon", "recon (sim on recon)"),
    ("recon_on_gt", "recon -> GT object"),
)
"""(column, label) of the three S_gen readings: the GT mesh's library, the reconstruction's
library simulated on the reconstruction, the same candidates executed on the GT object."""
SHARES: tuple[str, ...] = ("success", "slipped", "no_contact", "collision")
PAIR_COLUMNS: tuple[str, ...] = (
    "gripper", "obj_id", "gt", "recon", "recon_on_gt", "n_gt", "n_recon", "drop_recon",
    "drop_on_gt",
)  # fmt: skip
DROPS: tuple[tuple[str, str], ...] = (
    ("drop_recon", "GT mesh - recon"),
    ("drop_on_gt", "GT mesh - recon -> GT object"),
)


def recon_objects() -> list[int]:
    """The object ids with a reconstruction (the keys of ``registration.json``), ascending."""
    return sorted(int(k) for k in read_registration())


def read_registration(path: Path = REGISTRATION) -> dict[str, dict]:
    """``registration.json``: per object id (a string) its name, errors and watertight flag."""
    return json.loads(path.read_text(encoding="utf-8"))


def write_config(
    path: Path,
    *,
    objects: Sequence[int],
    grippers: Sequence[str],
    n_candidates: int,
    store: Path,
    knife_edge: bool = False,
) -> Path:
    """The library-only experiment on the real slice: GT meshes and the Poisson reconstructions,
    the real gripper models, no estimator, no condition. Returns ``path``."""
    ycbv = DATA / "ycbv"
    trial = "" if knife_edge else "[trial]\nrobust_shift_m = 0.0\nrobust_turn_deg = 0.0\n"
    path.write_text(
        f"""
objects = {list(objects)}
grippers = {json.dumps(list(grippers))}
gripper_assets = "{DATA / "grippers" / "burg_toolkit"}"
conditions = []

[dataset]
root = "{ycbv}"
split = "test"

[mesh_sources]
gt = "{ycbv / "models"}"
{RECON} = "{RECON_DIR}"

[sampling]
n_candidates = {n_candidates}
seed = 0

{trial}
[output]
store = "{store}"
""",
        encoding="utf-8",
    )
    return path


def run(
    config: Path, *, executor: ExecutorName = "process", workers: int | None = 2
) -> tuple[pd.DataFrame, NoCandidates, RunSummary]:
    """Run (or resume) the experiment of ``config``; its store's rows, the libraries without
    candidates and what this run did."""
    cfg = load_config(config)
    summary = run_experiment(cfg, executor=executor, workers=workers)
    store = ResultsStore.open(cfg.store, read_only=True)
    return store.read(categorical=False), store.libraries_without_candidates(), summary


def contact_pairs(store: Path) -> dict[str, list[int]]:
    """Per mesh source, the number of distinct contact pairs of each stored candidate set (the
    sampler poses every pair at several approach rotations, so N candidates are far fewer
    pairs)."""
    out: dict[str, list[int]] = {}
    for path in sorted((store / "grasps").glob("*/*/obj_*.npz")):
        grasps = GraspSet.load(path)
        pairs = np.unique(np.round(grasps.contacts_m.reshape(len(grasps), 6), 9), axis=0)
        out.setdefault(path.parent.parent.name, []).append(len(pairs))
    return out


# ------------------------------------------------------------------------------- tables


def per_pair_s_gen(rows: pd.DataFrame, no_candidates: NoCandidates = ()) -> pd.DataFrame:
    """The three S_gen readings per (gripper, obj_id), with the candidate counts.

    Columns: :data:`PAIR_COLUMNS` (an (object, gripper) without candidates has S_gen 0 and
    ``n = 0``; the drops are the GT mesh's S_gen minus the reading's). Pairs that have the GT
    library but not the reconstruction's (or the other way) are left out.
    """
    same = s_gen_table(rows, no_candidates=no_candidates)
    on_gt = s_gen_table(rows, no_candidates=no_candidates, executed_on="gt object")
    keys = ["gripper", "obj_id"]

    def pick(table: pd.DataFrame, source: str, name: str) -> pd.DataFrame:
        t = table[table["mesh_source"] == source]
        return t[[*keys, "s_gen", "n_candidates"]].rename(
            columns={"s_gen": name, "n_candidates": f"n_{name}"}
        )

    out = pick(same, "gt", "gt").merge(pick(same, RECON, "recon"), on=keys)
    out = out.merge(pick(on_gt, RECON, "recon_on_gt").drop(columns="n_recon_on_gt"), on=keys)
    out["obj_id"] = out["obj_id"].astype(int)
    out["drop_recon"] = out["gt"] - out["recon"]
    out["drop_on_gt"] = out["gt"] - out["recon_on_gt"]
    return _by_gripper(out)[list(PAIR_COLUMNS)]


def _by_gripper(df: pd.DataFrame) -> pd.DataFrame:
    rank = {g: i for i, g in enumerate(GRIPPER_NAMES)}
    order = np.lexsort([df["obj_id"].to_numpy(), df["gripper"].map(rank).fillna(99).to_numpy()])
    return df.iloc[order].reset_index(drop=True)


def gripper_s_gen_table(pairs: pd.DataFrame, *, seed: int = 0) -> pd.DataFrame:
    """Per gripper, and ``all`` (every (gripper, object) pair, objects resampled as clusters),
    each reading's mean S_gen over the objects and each paired drop (GT mesh minus the
    reading, per (gripper, object)), each with its 95 % bootstrap interval.

    Columns: ``gripper, n_objects``, then ``<c>, <c>_lo, <c>_hi`` for the readings of
    :data:`READINGS` and the drops of :data:`DROPS`.
    """
    records = []
    groups = [(str(g), sub) for g, sub in pairs.groupby("gripper", sort=False)]
    for gripper, sub in [*groups, ("all", pairs)]:
        rec: dict[str, object] = {"gripper": gripper, "n_objects": sub["obj_id"].nunique()}
        for col in [*(c for c, _ in READINGS), *(c for c, _ in DROPS)]:
            mean, lo, hi = bootstrap_mean_ci(sub[col].to_numpy(float), sub["obj_id"], seed=seed)
            rec |= {col: mean, f"{col}_lo": lo, f"{col}_hi": hi}
        records.append(rec)
    return pd.DataFrame(records)


def reading_rows(rows: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """The trial rows of each reading of :data:`READINGS`."""
    lib, on_gt = rows[rows["stage"] == "library"], rows[rows["stage"] == "library_on_gt"]
    return {
        "gt": lib[lib["mesh_source"] == "gt"],
        "recon": lib[lib["mesh_source"] == RECON],
        "recon_on_gt": on_gt[on_gt["mesh_source"] == RECON],
    }


def gripper_outcome_shares(rows: pd.DataFrame) -> pd.DataFrame:
    """Outcome shares (pooled over trials) per gripper and ``all``, for each reading.

    Columns: ``gripper, reading, n_trials, share_<outcome>`` for every trial outcome.
    """
    parts = []
    for col, _ in READINGS:
        trials = reading_rows(rows)[col]
        per = outcome_table(trials, by=["gripper"])
        pooled = outcome_table(trials.assign(gripper="all"), by=["gripper"])
        part = pd.concat([per, pooled], ignore_index=True)
        part.insert(1, "reading", col)
        parts.append(part)
    out = pd.concat(parts, ignore_index=True)
    rank_g = {g: i for i, g in enumerate([*GRIPPER_NAMES, "all"])}
    rank_r = {c: i for i, (c, _) in enumerate(READINGS)}
    order = np.lexsort([out["reading"].map(rank_r), out["gripper"].map(rank_g).fillna(99)])
    keep = ["gripper", "reading", "n_trials", *(f"share_{o}" for o in TRIAL_OUTCOMES)]
    return out.iloc[order].reset_index(drop=True)[keep]


def transfer_table(rows: pd.DataFrame, *, seed: int = 0) -> pd.DataFrame:
    """The paper's second statement: of the reconstruction's library successes (simulated on
    the reconstruction), the share whose same candidate (``grasp_id``) also succeeds when
    executed on the GT object, per gripper and ``all``, pooled over the grasps with a 95 %
    bootstrap interval resampling objects; and how the others end on the GT object.

    Columns: ``gripper, n_objects, n_recon_success, held, held_lo, held_hi, to_<outcome>``
    (shares of the reconstruction's successes by their outcome on the GT object).
    """
    r = reading_rows(rows)
    keys = ["gripper", "obj_id", "grasp_id"]
    ok = r["recon"][r["recon"]["outcome"] == "success"][keys]
    linked = ok.merge(r["recon_on_gt"][[*keys, "outcome"]], on=keys, how="left")
    if linked["outcome"].isna().any():
        raise ValueError(
            f"{int(linked['outcome'].isna().sum())} library successes on {RECON} have no "
            "library_on_gt row (the store is incomplete)"
        )
    records = []
    groups = [(str(g), sub) for g, sub in linked.groupby("gripper", sort=False)]
    for gripper, sub in [*groups, ("all", linked)]:
        held = (sub["outcome"] == "success").to_numpy(float)
        mean, lo, hi = bootstrap_mean_ci(held, sub["obj_id"], seed=seed)
        rec: dict[str, object] = {
            "gripper": gripper,
            "n_objects": sub["obj_id"].nunique(),
            "n_recon_success": len(sub),
            "held": mean,
            "held_lo": lo,
            "held_hi": hi,
        }
        for o in TRIAL_OUTCOMES:
            rec[f"to_{o}"] = float((sub["outcome"] == o).mean()) if len(sub) else float("nan")
        records.append(rec)
    out = pd.DataFrame(records)
    rank = {g: i for i, g in enumerate([*GRIPPER_NAMES, "all"])}
    return out.iloc[np.argsort(out["gripper"].map(rank).to_numpy(), kind="stable")].reset_index(
        drop=True
    )


def transition_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Every reconstruction candidate's outcome on the reconstruction (rows) against its outcome
    on the GT object (columns), counts pooled over grippers and objects (``total`` margins)."""
    r = reading_rows(rows)
    keys = ["gripper", "obj_id", "grasp_id"]
    both = r["recon"][[*keys, "outcome"]].merge(
        r["recon_on_gt"][[*keys, "outcome"]], on=keys, suffixes=("_recon", "_gt")
    )
    table = pd.crosstab(
        both["outcome_recon"], both["outcome_gt"], margins=True, margins_name="total"
    )
    order = [o for o in TRIAL_OUTCOMES if o in table.index] + ["total"]
    cols = [o for o in TRIAL_OUTCOMES if o in table.columns] + ["total"]
    return table.reindex(index=order, columns=cols, fill_value=0)


def mesh_facts(objects: Sequence[int]) -> pd.DataFrame:
    """The meshes as the pipeline loads them (:func:`load_object_mesh`, coincident vertices
    merged): whether the reconstruction and the GT mesh are watertight, and the reconstruction's
    volume over the GT mesh's (NaN unless both are watertight).

    Columns: ``obj_id, recon_watertight, gt_watertight, volume_ratio``.
    """
    records = []
    for obj_id in objects:
        recon = check_mesh(load_object_mesh(RECON_DIR / f"obj_{obj_id:06d}.ply"))
        gt = check_mesh(load_object_mesh(DATA / "ycbv" / "models" / f"obj_{obj_id:06d}.ply"))
        both = recon.watertight and gt.watertight and gt.volume_m3 > 0
        ratio = recon.volume_m3 / gt.volume_m3 if both else float("nan")
        records.append([int(obj_id), recon.watertight, gt.watertight, ratio])
    return pd.DataFrame(
        records, columns=["obj_id", "recon_watertight", "gt_watertight", "volume_ratio"]
    )


def object_table(
    pairs: pd.DataFrame, registration: dict[str, dict], facts: pd.DataFrame | None = None
) -> pd.DataFrame:
    """Per object: the three S_gen readings and both drops (means over the grippers; a gripper
    without candidates counts 0) beside the reconstruction's errors from ``registration`` and,
    when given, :func:`mesh_facts`.

    Columns: ``obj_id, name, n_grippers``, the readings, the drops, the
    :data:`ERROR_MEASURES`, ``watertight`` (``registration``'s flag) and ``facts``' columns.
    """
    cols = [c for c, _ in READINGS] + [c for c, _ in DROPS]
    out = pairs.groupby("obj_id", sort=True).agg(
        n_grippers=("gripper", "nunique"), **{c: (c, "mean") for c in cols}
    )
    out = out.reset_index()
    missing = [int(o) for o in out["obj_id"] if str(int(o)) not in registration]
    if missing:
        raise ValueError(f"{REGISTRATION}: no entry for object(s) {missing}")
    reg = [registration[str(int(o))] for o in out["obj_id"]]
    out.insert(1, "name", [r["ycb"] for r in reg])
    for m in ERROR_MEASURES:
        out[m] = [float(r[m]) for r in reg]
    out["watertight"] = [bool(r["watertight"]) for r in reg]
    if facts is not None:
        out = out.merge(facts, on="obj_id", how="left")
    return out


@dataclass(frozen=True)
class RankCorrelation:
    """Spearman's rho of one S_gen drop against one reconstruction error, over objects."""

    drop: str
    error: str
    n: int
    rho: float
    lo: float
    hi: float
    """The 95 % percentile bootstrap interval (objects resampled; resamples with a constant
    column, where rho is undefined, are left out)."""
    p_value: float


def spearman_ci(
    x: np.ndarray,
    y: np.ndarray,
    *,
    level: float = 0.95,
    n_boot: int = DEFAULT_BOOTSTRAP,
    seed: int = 0,
) -> tuple[float, float, float, float]:
    """``(rho, low, high, p)``: Spearman's rho of ``y`` against ``x`` with its percentile
    bootstrap interval resampling the points (NaN with fewer than 3 points or a constant
    column)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    keep = np.isfinite(x) & np.isfinite(y)
    x, y = x[keep], y[keep]
    nan = float("nan")
    if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return nan, nan, nan, nan
    res = stats.spearmanr(x, y)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(x), size=(n_boot, len(x)))
    xs, ys = x[idx], y[idx]
    ok = (np.ptp(xs, axis=1) > 0) & (np.ptp(ys, axis=1) > 0)
    rx = stats.rankdata(xs[ok], axis=1)
    ry = stats.rankdata(ys[ok], axis=1)
    boot = np.array([np.corrcoef(a, b)[0, 1] for a, b in zip(rx, ry, strict=True)])
    alpha = (1.0 - level) / 2.0
    lo, hi = np.quantile(boot, [alpha, 1.0 - alpha])
    return float(res.statistic), float(lo), float(hi), float(res.pvalue)


def correlation_table(objects: pd.DataFrame, *, seed: int = 0) -> list[RankCorrelation]:
    """Spearman's rho over objects of each drop of :data:`DROPS` against each error of
    :data:`ERROR_MEASURES`, with its bootstrap interval."""
    out = []
    for drop, _ in DROPS:
        for error in ERROR_MEASURES:
            x = objects[error].to_numpy(float)
            rho, lo, hi, p = spearman_ci(x, objects[drop].to_numpy(float), seed=seed)
            out.append(RankCorrelation(drop, error, len(objects), rho, lo, hi, p))
    return out


@dataclass(frozen=True)
class Tables:
    """Every table the benchmark prints."""

    pairs: pd.DataFrame
    grippers: pd.DataFrame
    outcomes: pd.DataFrame
    transfer: pd.DataFrame
    transitions: pd.DataFrame
    objects: pd.DataFrame
    correlations: list[RankCorrelation]


def build_tables(
    rows: pd.DataFrame,
    no_candidates: NoCandidates = (),
    registration: dict[str, dict] | None = None,
    *,
    seed: int = 0,
) -> Tables:
    """Every table of the benchmark from a store's rows (:meth:`ResultsStore.read`)."""
    registration = read_registration() if registration is None else registration
    pairs = per_pair_s_gen(rows, no_candidates)
    objects = object_table(pairs, registration, mesh_facts(sorted(pairs["obj_id"].unique())))
    grippers = gripper_s_gen_table(pairs, seed=seed)
    # the pooled means are the library's own per-mesh-source means
    means = mesh_source_s_gen_table(rows, no_candidates=no_candidates).set_index(
        ["executed_on", "mesh_source", "gripper"]
    )["mean_s_gen"]
    pooled = grippers.set_index("gripper").loc["all"]
    checks = [("gt", "same mesh", "gt"), ("recon", "same mesh", RECON)]
    checks.append(("recon_on_gt", "gt object", RECON))
    for col, reading, source in checks:
        assert np.isclose(pooled[col], means[(reading, source, "all")]), (col, pooled[col])
    return Tables(
        pairs=pairs,
        grippers=grippers,
        outcomes=gripper_outcome_shares(rows),
        transfer=transfer_table(rows, seed=seed),
        transitions=transition_table(rows),
        objects=objects,
        correlations=correlation_table(objects, seed=seed),
    )


# ------------------------------------------------------------------------------- printing


def _ci(mean: float, lo: float, hi: float) -> str:
    return "-" if not np.isfinite(mean) else f"{mean:.3f} [{lo:.3f}, {hi:.3f}]"


def _md(header: Sequence[str], lines: Sequence[Sequence[object]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in line) + " |" for line in lines]
    return "\n".join(out)


def format_tables(t: Tables) -> str:
    """The tables as markdown text (the README pastes it)."""
    label = dict(READINGS)
    parts = [
        "(a) S_gen per gripper: mean over the objects, and the paired drop (GT mesh minus the "
        "reading, per object); 95 % bootstrap intervals resampling objects (`all`: every "
        "(gripper, object) pair, objects resampled)",
        "",
        _md(
            [
                "gripper",
                "objects",
                *(label[c] for c, _ in READINGS),
                *(f"drop {d}" for _, d in DROPS),
            ],
            [
                [
                    r.gripper,
                    r.n_objects,
                    *(_ci(r[c], r[f"{c}_lo"], r[f"{c}_hi"]) for c, _ in [*READINGS, *DROPS]),
                ]
                for _, r in t.grippers.iterrows()
            ],
        ),
        "",
        "(a) outcome shares (%) per gripper and reading, pooled over trials: "
        "success / slipped / no_contact / collision (error, when any)",
        "",
    ]
    wide = t.outcomes.pivot(index="gripper", columns="reading")
    grippers = [g for g in [*GRIPPER_NAMES, "all"] if g in wide.index]

    def shares(g: str, col: str) -> str:
        if ("share_success", col) not in wide.columns or not np.isfinite(
            wide.loc[g, ("share_success", col)]
        ):
            return "-"
        s = " / ".join(f"{wide.loc[g, (f'share_{o}', col)] * 100:.0f}" for o in SHARES)
        err = wide.loc[g, ("share_error", col)]
        return s + (f" ({err * 100:.1f})" if err > 0 else "")

    def n(g: str, col: str) -> str:
        v = wide.loc[g, ("n_trials", col)] if ("n_trials", col) in wide.columns else np.nan
        return str(int(v)) if np.isfinite(v) else "0"

    parts.append(
        _md(
            ["gripper", "trials GT / recon", *(label[c] for c, _ in READINGS)],
            [
                [g, f"{n(g, 'gt')} / {n(g, 'recon')}", *(shares(g, c) for c, _ in READINGS)]
                for g in grippers
            ],
        )
    )
    parts += [
        "",
        "(a) transfer: of the candidates that succeed on the reconstruction, the share that also "
        "succeeds executed on the GT object (pooled over grasps, 95 % interval resampling "
        "objects), and what the others become on the GT object",
        "",
        _md(
            [
                "gripper",
                "recon successes",
                "held on GT",
                "-> slipped",
                "-> no_contact",
                "-> collision",
            ],
            [
                [
                    r.gripper,
                    r.n_recon_success,
                    _ci(r.held, r.held_lo, r.held_hi),
                    *(
                        f"{r[f'to_{o}'] * 100:.1f} %"
                        for o in ("slipped", "no_contact", "collision")
                    ),
                ]
                for _, r in t.transfer.iterrows()
            ],
        ),
        "",
        "(a) every reconstruction candidate: outcome on the reconstruction (rows) vs executed on "
        "the GT object (columns), all grippers and objects",
        "",
        _md(
            ["on recon \\ on GT", *t.transitions.columns],
            [[i, *(int(v) for v in row)] for i, row in t.transitions.iterrows()],
        ),
        "",
        "(b) per object: S_gen as the mean over the grippers (no candidates = 0); the "
        "reconstruction's errors (mm) and watertight flag from registration.json; watertight and "
        "volume recon / GT as the pipeline loads the meshes (coincident vertices merged; the "
        "ratio only when both are watertight)",
        "",
    ]
    has_facts = "recon_watertight" in t.objects.columns

    def facts(r: pd.Series) -> list[str]:
        if not has_facts:
            return []
        loaded = f"{'yes' if r.recon_watertight else 'no'} / {'yes' if r.gt_watertight else 'no'}"
        ratio = f"{r.volume_ratio:.2f}" if np.isfinite(r.volume_ratio) else "-"
        return [loaded, ratio]

    parts.append(
        _md(
            [
                "obj",
                "name",
                *(label[c] for c, _ in READINGS),
                "drop recon",
                "drop on GT",
                "recon->GT mean / p95",
                "GT->recon mean / p95",
                "watertight (json)",
                *(["watertight loaded recon / GT", "volume recon / GT"] if has_facts else []),
            ],
            [
                [
                    int(r.obj_id),
                    r["name"],
                    *(f"{r[c]:.3f}" for c, _ in READINGS),
                    f"{r.drop_recon:+.3f}",
                    f"{r.drop_on_gt:+.3f}",
                    f"{r.recon_to_gt_mean_mm:.2f} / {r.recon_to_gt_p95_mm:.2f}",
                    f"{r.gt_to_recon_mean_mm:.2f} / {r.gt_to_recon_p95_mm:.2f}",
                    "yes" if r.watertight else "no",
                    *facts(r),
                ]
                for _, r in t.objects.iterrows()
            ],
        )
    )
    parts += [
        "",
        "(c) Spearman's rho over objects of the S_gen drop against the reconstruction error "
        "(95 % bootstrap interval resampling objects; a positive rho: the larger the error, the "
        "larger the drop)",
        "",
        _md(
            ["drop", "error", "objects", "rho [95 % CI]", "p"],
            [
                [dict(DROPS)[c.drop], c.error, c.n, _ci(c.rho, c.lo, c.hi), f"{c.p_value:.3f}"]
                for c in t.correlations
            ],
        ),
    ]
    return "\n".join(parts)


def _command_line() -> str:
    """This process's command line, with ``nice`` when it runs at a lower priority."""
    niceness = os.nice(0)
    prefix = [] if niceness == 0 else ["nice"] if niceness == 10 else ["nice", "-n", str(niceness)]
    return shlex.join([*prefix, os.path.relpath(sys.executable), *sys.argv])


def main() -> None:
    """Run the reconstruction experiment and print its tables."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--candidates", type=int, default=20, help="per (mesh, gripper, object)")
    ap.add_argument("--objects", type=int, nargs="+", default=None, help="default: all 14")
    ap.add_argument("--grippers", nargs="+", default=list(GRIPPER_NAMES), choices=GRIPPER_NAMES)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--store", type=Path, default=None, help="reuse / keep the store here")
    ap.add_argument("--knife-edge", action="store_true", help="run the knife-edge check too")
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR, format="%(levelname)s %(name)s: %(message)s")
    have = recon_objects()
    objects = args.objects or have
    bad = sorted(set(objects) - set(have))
    if bad:
        ap.error(f"--objects: no {RECON} reconstruction of {bad}; there are {have}")
    tmp = tempfile.TemporaryDirectory(prefix="gb-recon-") if args.store is None else None
    folder = Path(tmp.name) if tmp is not None else args.store.parent
    store = folder / "store" if tmp is not None else args.store
    folder.mkdir(parents=True, exist_ok=True)
    config = write_config(
        (folder / "store.toml") if tmp is not None else args.store.with_suffix(".toml"),
        objects=objects,
        grippers=args.grippers,
        n_candidates=args.candidates,
        store=store,
        knife_edge=args.knife_edge,
    )
    print(f"command: {_command_line()}")
    print(
        f"objects {objects} x grippers {args.grippers} x N = {args.candidates} candidates per "
        f"(mesh, gripper, object); meshes gt and {RECON} ({RECON_DIR}); process executor, "
        f"{args.workers} workers; knife-edge check {'on' if args.knife_edge else 'off'}; "
        f"store {store}",
        flush=True,
    )
    t0 = time.perf_counter()
    rows, empty, summary = run(config, workers=args.workers)
    wall = time.perf_counter() - t0
    if summary.tasks_failed:
        print(f"FAILED tasks: {summary.tasks_failed}")
    counts = rows["stage"].value_counts()
    print(
        f"this run: {summary.trials:,} trials simulated in {wall:.1f} s wall "
        f"({summary.trials / wall if wall > 0 else 0:.1f} trials/s; tasks run "
        f"{summary.tasks_run}, skipped {summary.tasks_skipped}); store rows: "
        + ", ".join(f"{s} {int(counts.get(s, 0)):,}" for s in ("library", "library_on_gt"))
    )
    for source, n in contact_pairs(store).items():
        print(
            f"{source}: {len(n)} candidate sets, {np.mean(n):.1f} distinct contact pairs per set "
            f"(min {min(n)}, max {max(n)})"
        )
    if empty:
        print(
            "(mesh, gripper, object) without any candidate (S_gen = 0): "
            + ", ".join(f"{m}/{g}/{o}" for m, g, o in empty)
        )
    print()
    print(format_tables(build_tables(rows, empty)))
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
