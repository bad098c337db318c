"""The metric tables: every number a figure, the report, ``status`` or the inspector shows.

Each function takes a DataFrame of results rows (:mod:`graspbench_core.results_schema`, e.g.
``ResultsStore.read()``) or another table of this module, and returns a DataFrame;
:mod:`graspbench_core.figures` only draws them, and the report writes them as CSV.

Metrics (PROTOCOL.md):

- ``S_gen`` per (mesh source, gripper, object) = library successes / library candidates; an
  (object, gripper) whose sampler found no candidate has ``S_gen = 0`` (``no_candidates``).
  For a reconstruction also the second reading: its candidates executed on the GT object
  (``stage="library_on_gt"``).
- ``S_est`` per (instance, gripper, estimator, condition) = number of grasps that succeed at the
  estimated pose **among those that succeeded at the true pose** / number that succeeded at the
  true pose, linked per grasp by ``grasp_id``. Undefined (NaN) when no grasp succeeded at the
  true pose; 0 for an instance the estimator missed (its est rows say ``missed``).
- Means of ``S_est`` are over instances, with bootstrap intervals that resample instances
  (:mod:`graspbench_core.statistics`); correlations use one point per (instance, estimator).
- Outcome breakdown (:data:`OUTCOME_SHARE_DEFINITION`) = share of each outcome among the trials
  of a group, pooled over trials.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
import pandas as pd

from .grippers import GRIPPER_NAMES, gripper_facts
from .results_schema import POSE_ERROR_COLUMNS
from .statistics import INSTANCE_KEYS, bootstrap_mean_ci, paired_comparison
from .vocabulary import CONDITIONS, OUTCOMES

__all__ = [
    "INSTANCE_KEYS",
    "OUTCOME_SHARE_DEFINITION",
    "NoCandidates",
    "candidate_sets",
    "compounded_error_table",
    "estimator_comparison_table",
    "estimator_outcome_table",
    "grasp_transitions",
    "gripper_outcome_table",
    "mean_s_gen_table",
    "mesh_source_outcome_table",
    "mesh_source_s_gen_table",
    "order_grippers",
    "outcome_table",
    "robust_share_table",
    "s_est_readings",
    "s_est_table",
    "s_gen_table",
]

log = logging.getLogger(__name__)


OUTCOME_SHARE_DEFINITION = (
    "Outcome shares are pooled over trials: the share of an outcome is the number of trials of a "
    "group that ended in it divided by the group's trials (every candidate, or every grasp run "
    "at the true or estimated pose, weighs the same). S_est is a mean over instances instead."
)
"""The one definition of an outcome share, used by every breakdown and written in the report."""


_S_EST_KEYS: list[str] = [*INSTANCE_KEYS, "gripper", "estimator", "condition"]


_INSTANCE_INFO = ["mesh_source", "est_mesh", *POSE_ERROR_COLUMNS, "diameter_mm", "symmetric"]


def _rows(df: pd.DataFrame, stage: str) -> pd.DataFrame:
    return df[df["stage"] == stage]


def order_grippers(names: Sequence[str]) -> list[str]:
    known = [g for g in GRIPPER_NAMES if g in set(names)]
    return known + sorted(set(names) - set(GRIPPER_NAMES))


def _order_mesh_sources(names: Sequence[str]) -> list[str]:
    unique = set(names)
    return (["gt"] if "gt" in unique else []) + sorted(unique - {"gt"})


def _plain(df: pd.DataFrame) -> pd.DataFrame:
    """Categorical columns back to plain values (for CSV and for stable comparisons)."""
    out = df.copy()
    for c in out.columns:
        if isinstance(out[c].dtype, pd.CategoricalDtype):
            out[c] = out[c].astype(out[c].cat.categories.dtype)
    return out.reset_index(drop=True)


def _max_width_mm(gripper: str) -> float:
    try:
        return gripper_facts(gripper).max_width_m * 1000.0
    except ValueError:
        return float("nan")


def outcome_table(df: pd.DataFrame, *, by: Sequence[str]) -> pd.DataFrame:
    """Outcome counts and shares of the rows of ``df`` grouped by ``by``.

    Columns: ``by...``, ``n_trials``, ``n_<outcome>`` and ``share_<outcome>`` for every outcome
    (shares sum to 1 per group).
    """
    by = list(by)
    if df.empty:
        cols = [*by, "n_trials", *(f"n_{o}" for o in OUTCOMES), *(f"share_{o}" for o in OUTCOMES)]
        return pd.DataFrame(columns=cols)
    counts = df.groupby([*by, "outcome"], observed=True).size().unstack("outcome", fill_value=0)
    counts = counts.reindex(columns=list(OUTCOMES), fill_value=0)
    counts.columns = [f"n_{o}" for o in OUTCOMES]
    out = counts.reset_index()
    n = counts.to_numpy().sum(axis=1)
    out.insert(len(by), "n_trials", n)
    for o in OUTCOMES:
        out[f"share_{o}"] = out[f"n_{o}"].to_numpy() / n
    return _plain(out)


NoCandidates = Sequence[tuple[str, str, int]]
"""``(mesh_source, gripper, obj_id)`` pairs whose sampler found no candidate
(:meth:`graspbench_core.store.ResultsStore.libraries_without_candidates`)."""


def s_gen_table(
    df: pd.DataFrame, *, no_candidates: NoCandidates = (), executed_on: str = "same mesh"
) -> pd.DataFrame:
    """``S_gen`` per (mesh_source, gripper, obj_id) from the library rows.

    ``executed_on="gt object"`` reads the ``library_on_gt`` rows instead: a reconstruction's
    candidates executed on the GT object (the GT mesh's own rows stand for itself there, where
    both readings are the same trials). ``no_candidates`` pairs get a row with
    ``n_candidates = 0`` and ``s_gen = 0``. Columns: ``mesh_source, gripper, obj_id,
    n_candidates, n_success, s_gen``, the outcome counts ``n_<outcome>`` and ``executed_on``.
    """
    if executed_on == "same mesh":
        lib = _rows(df, "library")
    elif executed_on == "gt object":
        lib = pd.concat(
            [_rows(df, "library_on_gt"), _rows(df, "library")[lambda d: d["mesh_source"] == "gt"]]
        )
    else:
        raise ValueError(f"executed_on: expected 'same mesh' or 'gt object', got {executed_on!r}")
    out = outcome_table(lib, by=["mesh_source", "gripper", "obj_id"])
    out = out.rename(columns={"n_trials": "n_candidates"})
    keys = ["mesh_source", "gripper", "obj_id"]
    have = set(map(tuple, out[keys].astype(object).to_numpy().tolist()))
    empty = [k for k in dict.fromkeys(map(tuple, no_candidates)) if k not in have]
    if empty:
        zeros = pd.DataFrame(empty, columns=keys)
        for c in out.columns:
            if c not in keys:
                zeros[c] = 0
        out = pd.concat([out, zeros], ignore_index=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        s_gen = out["n_success"].to_numpy(float) / out["n_candidates"].to_numpy(float)
    out["s_gen"] = np.where(out["n_candidates"].to_numpy() > 0, s_gen, 0.0)
    out["executed_on"] = executed_on
    keep = ["mesh_source", "gripper", "obj_id", "n_candidates", "n_success", "s_gen"]
    keep += [f"n_{o}" for o in OUTCOMES if o != "success"]
    out = out.sort_values(keys, kind="stable").reset_index(drop=True)
    return out[[*keep, "executed_on"]]


def candidate_sets(df: pd.DataFrame) -> str:
    """Which candidates the library rows used, for figure titles: ``"paper's candidates (not
    collision-filtered)"``, ``"collision-free candidates"`` or ``"mixed candidate sets"``."""
    lib = _rows(df, "library")
    if lib.empty or "collision_free" not in lib.columns:
        return "candidates"
    kinds = set(lib["collision_free"].astype(bool))
    if kinds == {False}:
        return "paper's candidates (not collision-filtered)"
    if kinds == {True}:
        return "collision-free candidates"
    return "mixed candidate sets (collision-free and not)"


def mean_s_gen_table(
    df: pd.DataFrame, *, mesh_source: str = "gt", no_candidates: NoCandidates = ()
) -> pd.DataFrame:
    """Mean (and std) over objects of ``S_gen`` per gripper, on ``mesh_source``'s meshes.

    Columns: ``gripper, n_objects, n_no_candidates`` (objects on which the sampler found no
    candidate: ``S_gen = 0`` in the mean), ``mean_s_gen, std_s_gen``, ``ci_low, ci_high`` (the
    95 % bootstrap interval of the mean over objects), ``max_width_mm`` (the gripper's maximum
    jaw opening from :func:`~graspbench_core.grippers.gripper_facts`, NaN for unknown names).
    """
    sg = s_gen_table(df, no_candidates=no_candidates)
    sg = sg[sg["mesh_source"] == mesh_source].assign(empty=lambda d: d["n_candidates"] == 0)
    out = (
        sg.groupby("gripper")
        .agg(
            n_objects=("s_gen", "count"),
            n_no_candidates=("empty", "sum"),
            mean_s_gen=("s_gen", "mean"),
            std_s_gen=("s_gen", lambda s: s.std(ddof=0)),
        )
        .reset_index()
    )
    cis = [bootstrap_mean_ci(sg.loc[sg["gripper"] == g, "s_gen"]) for g in out["gripper"]]
    out["ci_low"] = [c[1] for c in cis]
    out["ci_high"] = [c[2] for c in cis]
    out["max_width_mm"] = [_max_width_mm(g) for g in out["gripper"]]
    order = order_grippers(list(out["gripper"]))
    return out.set_index("gripper").loc[order].reset_index()


def mesh_source_s_gen_table(df: pd.DataFrame, *, no_candidates: NoCandidates = ()) -> pd.DataFrame:
    """Mean ``S_gen`` over objects per (mesh_source, gripper), plus an all-gripper row per source,
    in both readings of PROTOCOL.md: ``executed_on == "same mesh"`` (the candidates simulated on
    the mesh they were planned on) and ``"gt object"`` (a reconstruction's candidates executed on
    the GT object; for the GT mesh both readings are the same trials).

    Columns: ``executed_on, mesh_source, gripper, n_objects, mean_s_gen, std_s_gen``;
    ``gripper == "all"`` averages every (gripper, object) pair of that mesh source.
    """
    agg = {"n_objects": "count", "mean_s_gen": "mean", "std_s_gen": lambda s: s.std(ddof=0)}
    parts = []
    readings = ["same mesh"] + (["gt object"] if (df["stage"] == "library_on_gt").any() else [])
    for reading in readings:
        sg = s_gen_table(df, no_candidates=no_candidates, executed_on=reading)
        per = sg.groupby(["mesh_source", "gripper"])["s_gen"].agg(**agg).reset_index()
        pooled = sg.groupby("mesh_source")["s_gen"].agg(**agg).reset_index()
        pooled.insert(1, "gripper", "all")
        part = pd.concat([per, pooled], ignore_index=True)
        part.insert(0, "executed_on", reading)
        parts.append(part)
    out = pd.concat(parts, ignore_index=True)
    if out.empty:
        return out
    rank_m = {m: i for i, m in enumerate(_order_mesh_sources(list(out["mesh_source"].unique())))}
    grippers = [g for g in out["gripper"].unique() if g != "all"]
    rank_g = {g: i for i, g in enumerate([*order_grippers(grippers), "all"])}
    rank_e = {"same mesh": 0, "gt object": 1}
    order = np.lexsort(
        [out["gripper"].map(rank_g), out["mesh_source"].map(rank_m), out["executed_on"].map(rank_e)]
    )
    return out.iloc[order].reset_index(drop=True)


def s_est_table(df: pd.DataFrame, *, robust_only: bool = False) -> pd.DataFrame:
    """``S_est`` per (instance, gripper, estimator, condition), with the instance's pose errors.

    ``robust_only``: the robust reading: ``G_gt`` and the est successes counted over
    the library grasps that passed the knife-edge check only (rows with ``robust`` set); an
    (instance, gripper) none of whose gt successes is robust has NaN there. The default is the
    paper's definition, over every library grasp.

    Columns: ``scene_id, im_id, obj_id, inst, gripper, estimator, condition, n_gt_success,
    n_est_success, s_est, mesh_source, est_mesh, te_mm, re_deg, add_mm, adi_mm, mssd_mm, mspd_px,
    diameter_mm, symmetric``. ``n_est_success`` counts grasps that succeed at the estimated pose
    *and* whose gt run (same instance, gripper, estimator, condition and ``grasp_id``) succeeded.
    """
    inst = df[df["stage"].isin(["gt", "est"])]
    cols = [*_S_EST_KEYS, "n_gt_success", "n_est_success", "s_est", *_INSTANCE_INFO]
    if inst.empty:
        return pd.DataFrame(columns=cols)
    keys = list(_S_EST_KEYS)
    is_gt = (inst["stage"] == "gt").to_numpy()
    ok = (inst["outcome"] == "success").to_numpy()
    if robust_only:
        ok = ok & inst["robust"].to_numpy(dtype=bool)
    gt_ok = inst.loc[is_gt & ok, [*keys, "grasp_id"]]
    est_ok = inst.loc[~is_gt & ok, [*keys, "grasp_id"]]
    linked = gt_ok.merge(est_ok.drop_duplicates(), on=[*keys, "grasp_id"], how="inner")
    info = inst.groupby(keys, observed=True, sort=True)[_INSTANCE_INFO].first()
    n_gt = gt_ok.groupby(keys, observed=True).size()
    n_est = linked.groupby(keys, observed=True).size()
    info.insert(0, "n_gt_success", n_gt.reindex(info.index, fill_value=0).to_numpy())
    info.insert(1, "n_est_success", n_est.reindex(info.index, fill_value=0).to_numpy())
    with np.errstate(invalid="ignore", divide="ignore"):
        s_est = info["n_est_success"].to_numpy() / info["n_gt_success"].to_numpy().astype(float)
    info.insert(2, "s_est", np.where(info["n_gt_success"].to_numpy() > 0, s_est, np.nan))
    out = _plain(info.reset_index())
    out["symmetric"] = out["symmetric"].astype(bool)
    return out[cols]


def s_est_readings(df: pd.DataFrame) -> pd.DataFrame:
    """Both readings of ``S_est`` side by side, per (instance, gripper, estimator, condition).

    Columns: the keys, ``n_gt_success, s_est`` (every library grasp: the paper's definition),
    ``n_gt_robust, s_est_robust`` (the knife-edge-checked library grasps only, see
    :func:`s_est_table`), ``d_s_est`` (robust minus all) and the instance's pose errors.
    """
    full = s_est_table(df)
    robust = s_est_table(df, robust_only=True)
    cols = [*_S_EST_KEYS, "n_gt_success", "s_est", "n_gt_robust", "s_est_robust", "d_s_est"]
    if full.empty:
        return pd.DataFrame(columns=[*cols, *_INSTANCE_INFO])
    robust = robust[[*_S_EST_KEYS, "n_gt_success", "s_est"]].rename(
        columns={"n_gt_success": "n_gt_robust", "s_est": "s_est_robust"}
    )
    out = full.merge(robust, on=_S_EST_KEYS, how="left")
    out["n_gt_robust"] = out["n_gt_robust"].fillna(0).astype(int)
    out["d_s_est"] = out["s_est_robust"] - out["s_est"]
    return out[[*cols, *_INSTANCE_INFO]]


def robust_share_table(df: pd.DataFrame) -> pd.DataFrame:
    """The library's knife-edge check per (mesh source, gripper, object) and per gripper.

    Columns: ``mesh_source, gripper, obj_id`` (``"all"`` for a gripper's total),
    ``n_library`` (library successes), ``n_fragile`` (of them not robust), ``fragile_share``
    (NaN for an empty library).
    """
    lib = df[(df["stage"] == "library") & (df["outcome"] == "success")]
    cols = ["mesh_source", "gripper", "obj_id", "n_library", "n_fragile", "fragile_share"]
    if lib.empty:
        return pd.DataFrame(columns=cols)
    lib = _plain(lib[["mesh_source", "gripper", "obj_id", "robust"]]).assign(
        fragile=lambda d: ~d["robust"].astype(bool)
    )
    per = lib.groupby(["mesh_source", "gripper", "obj_id"], sort=True)["fragile"].agg(
        n_library="size", n_fragile="sum"
    )
    total = lib.groupby(["mesh_source", "gripper"], sort=True)["fragile"].agg(
        n_library="size", n_fragile="sum"
    )
    total = total.reset_index().assign(obj_id="all")
    out = pd.concat([per.reset_index().assign(obj_id=lambda d: d["obj_id"].astype(object)), total])
    out["n_fragile"] = out["n_fragile"].astype(int)
    out["fragile_share"] = out["n_fragile"] / out["n_library"]
    return out[cols].reset_index(drop=True)


def grasp_transitions(df: pd.DataFrame) -> pd.DataFrame:
    """Per-grasp linkage of the gt run and the est run of every evaluated grasp.

    One row per gt row: ``scene_id, im_id, obj_id, inst, gripper, estimator, condition,
    grasp_id, outcome_gt, outcome_est`` (``outcome_est`` is ``""`` when the grasp was not run at
    the estimate, i.e. it failed at the true pose). The inspector filters on these, e.g.
    ``outcome_gt == "success"`` and ``outcome_est != "success"``.
    """
    keys = [*_S_EST_KEYS, "grasp_id"]
    gt = _plain(_rows(df, "gt")[[*keys, "outcome"]]).rename(columns={"outcome": "outcome_gt"})
    est = _plain(_rows(df, "est")[[*keys, "outcome"]]).rename(columns={"outcome": "outcome_est"})
    out = gt.merge(est.drop_duplicates(keys), on=keys, how="left")
    out["outcome_est"] = out["outcome_est"].fillna("").astype(str)
    return out


def compounded_error_table(s_est: pd.DataFrame) -> pd.DataFrame:
    """Mean ``S_est`` per reconstruction and estimator under ``gt->recon`` and ``recon->recon``.

    Takes :func:`s_est_table`'s output. The reconstruction is ``est_mesh`` (for ``recon->recon``
    also the mesh the grasps were planned on). Columns: ``reconstruction, estimator, condition,
    n, mean_s_est, sem_s_est`` (standard error of the mean), plus ``gt->gt`` rows per estimator
    with ``reconstruction == "gt"`` as the ideal reference.
    """
    cols = ["reconstruction", "estimator", "condition", "n", "mean_s_est", "sem_s_est"]
    valid = s_est[np.isfinite(s_est["s_est"].to_numpy(dtype=float))]
    if valid.empty:
        return pd.DataFrame(columns=cols)
    valid = valid.assign(reconstruction=valid["est_mesh"])
    out = (
        valid.groupby(["reconstruction", "estimator", "condition"])["s_est"]
        .agg(n="count", mean_s_est="mean", sem_s_est=lambda s: s.std(ddof=1) / np.sqrt(len(s)))
        .reset_index()
    )
    rank_c = {c: i for i, c in enumerate(CONDITIONS)}
    rank_m = {m: i for i, m in enumerate(_order_mesh_sources(list(out["reconstruction"])))}
    order = np.lexsort(
        [out["condition"].map(rank_c), out["estimator"], out["reconstruction"].map(rank_m)]
    )
    return out.iloc[order].reset_index(drop=True)[cols]


def gripper_outcome_table(df: pd.DataFrame) -> pd.DataFrame:
    lib = _rows(df, "library")
    lib = lib[lib["mesh_source"] == "gt"]
    table = outcome_table(lib, by=["gripper"])
    if table.empty:
        return table.assign(max_width_mm=[], mean_success_width_mm=[])
    ok = lib[lib["outcome"] == "success"]
    width = ok.groupby("gripper", observed=True)["width_m"].mean() * 1000.0
    width.index = width.index.astype(str)
    table["max_width_mm"] = [_max_width_mm(g) for g in table["gripper"]]
    table["mean_success_width_mm"] = table["gripper"].map(width).astype(float)
    order = order_grippers(list(table["gripper"]))
    return table.set_index("gripper").loc[order].reset_index()


def estimator_comparison_table(
    s_est: pd.DataFrame, *, level: float = 0.95, seed: int = 0
) -> pd.DataFrame:
    """Every pair of estimators that share a condition: ``S_est(a) - S_est(b)`` paired on the
    instances both were run on, with its paired bootstrap interval
    (:func:`~graspbench_core.statistics.paired_comparison`).

    Columns: ``condition, a, b, n_instances, mean_a, mean_b, difference, ci_low, ci_high``.
    """
    cols = ["condition", "a", "b", "n_instances", "mean_a", "mean_b", "difference"]
    cols += ["ci_low", "ci_high"]
    records = []
    for condition in [c for c in CONDITIONS if c in set(s_est["condition"])]:
        names = sorted(
            str(e) for e in pd.unique(s_est.loc[s_est["condition"] == condition, "estimator"])
        )
        for i, a in enumerate(names):
            for b in names[i + 1 :]:
                c = paired_comparison(s_est, a, b, condition=condition, level=level, seed=seed)
                records.append([condition, a, b, c.n_instances, c.mean_a, c.mean_b,
                                c.difference, c.ci_low, c.ci_high])  # fmt: skip
    return pd.DataFrame(records, columns=cols)


def estimator_outcome_table(df: pd.DataFrame) -> pd.DataFrame:
    table = outcome_table(_rows(df, "est"), by=["estimator", "condition", "obj_id"])
    if table.empty:
        return table
    rank_c = {c: i for i, c in enumerate(CONDITIONS)}
    order = np.lexsort([table["obj_id"], table["condition"].map(rank_c), table["estimator"]])
    return table.iloc[order].reset_index(drop=True)


def mesh_source_outcome_table(df: pd.DataFrame) -> pd.DataFrame:
    """Outcome counts and shares of the library trials per mesh source, in both readings:
    ``executed_on == "same mesh"`` (simulated on the mesh they were planned on) and, when a
    reconstruction has ``library_on_gt`` rows, ``"gt object"`` (its candidates executed on the
    GT object). Columns: ``executed_on, mesh_source`` and :func:`outcome_table`'s."""
    parts = []
    for reading, stage in (("same mesh", "library"), ("gt object", "library_on_gt")):
        table = outcome_table(_rows(df, stage), by=["mesh_source"])
        if table.empty:
            continue
        order = _order_mesh_sources(list(table["mesh_source"]))
        table = table.set_index("mesh_source").loc[order].reset_index()
        table.insert(0, "executed_on", reading)
        parts.append(table)
    if not parts:
        return outcome_table(_rows(df, "library"), by=["mesh_source"]).assign(executed_on=[])
    return pd.concat(parts, ignore_index=True)
