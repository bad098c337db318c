"""The gripper study (the paper's Fig. 2): which gripper grasps each object best, and how clearly.

From the library rows of one mesh source (default the GT meshes):

- :func:`gripper_ranking`: per object, every gripper ranked by ``S_gen`` (best first) with its
  failure counts; objects ordered by their mean ``S_gen`` over grippers (best grasped first).
- :func:`best_grippers`: per object, the gripper(s) with the highest ``S_gen`` (**ties kept as
  ties**, never split), the runner-up, and whether the best is distinguishable from the
  runner-up: a parametric bootstrap over candidates (each gripper's successes resampled as
  ``Binomial(n_candidates, S_gen)``, ``n_boot`` times) whose interval of ``best - runner-up``
  excludes 0. An object that no gripper grasps (every ``S_gen = 0``) has no best: ``"none"``.
- :func:`best_gripper_share`: per gripper, on how many objects it is best alone, tied for best,
  and clearly best; a ``"none"`` row counts the objects no gripper grasps.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from .metrics import NoCandidates, order_grippers, s_gen_table
from .vocabulary import OUTCOMES

__all__ = [
    "NONE",
    "best_gripper_share",
    "best_gripper_table",
    "best_grippers",
    "choose_best_grippers",
    "gripper_ranking",
]

NONE = "none"
"""The "gripper" of an object that no gripper grasps (every ``S_gen = 0``)."""


def _library(df: pd.DataFrame, mesh_source: str, no_candidates: NoCandidates = ()) -> pd.DataFrame:
    sg = s_gen_table(df, no_candidates=no_candidates)
    return sg[sg["mesh_source"] == mesh_source].reset_index(drop=True)


def gripper_ranking(
    df: pd.DataFrame, *, mesh_source: str = "gt", no_candidates: NoCandidates = ()
) -> pd.DataFrame:
    """One row per (object, gripper), grippers ranked by ``S_gen`` within each object (rank 1
    best; equal ``S_gen`` share a rank), objects ordered by mean ``S_gen`` over grippers.

    Columns: ``obj_id, object_mean_s_gen, rank, gripper, s_gen, n_candidates, n_success`` and
    ``n_<outcome>`` for every failure outcome.
    """
    sg = _library(df, mesh_source, no_candidates)
    cols = ["obj_id", "object_mean_s_gen", "rank", "gripper", "s_gen", "n_candidates"]
    cols += [f"n_{o}" for o in OUTCOMES if f"n_{o}" in sg.columns]
    if sg.empty:
        return pd.DataFrame(columns=cols)
    sg = sg.assign(
        object_mean_s_gen=sg.groupby("obj_id")["s_gen"].transform("mean"),
        rank=sg.groupby("obj_id")["s_gen"].rank(method="min", ascending=False).astype(int),
    )
    sg = sg.sort_values(
        ["object_mean_s_gen", "obj_id", "rank", "gripper"], ascending=[False, True, True, True]
    )
    return sg[cols].reset_index(drop=True)


def best_grippers(
    df: pd.DataFrame,
    *,
    mesh_source: str = "gt",
    no_candidates: NoCandidates = (),
    level: float = 0.95,
    n_boot: int = 2000,
    seed: int = 0,
) -> pd.DataFrame:
    """Per object (ordered as :func:`gripper_ranking`): ``best`` (the gripper(s) at the highest
    ``S_gen``, space separated; ``"none"`` when every ``S_gen`` is 0), ``n_tied`` (how many share
    it), ``best_s_gen``, ``runner_up`` / ``runner_up_s_gen`` (the next lower ``S_gen``; empty /
    NaN with a single gripper), ``difference_low`` / ``difference_high`` (the ``level`` bootstrap
    interval of best minus runner-up) and ``clear`` (a single best whose interval excludes 0)."""
    ranking = gripper_ranking(df, mesh_source=mesh_source, no_candidates=no_candidates)
    rng = np.random.default_rng(seed)
    alpha = (1.0 - level) / 2.0
    records = []
    for obj_id, grp in ranking.groupby("obj_id", sort=False):
        s = grp["s_gen"].to_numpy(dtype=float)
        n = grp["n_candidates"].to_numpy(dtype=int)
        names = list(grp["gripper"].astype(str))
        top = float(s.max())
        tied = [g for g, v in zip(names, s, strict=True) if v == top]
        lower = s < top
        rec: dict[str, object] = {
            "obj_id": int(obj_id),  # type: ignore[arg-type]
            "best": NONE if top == 0 else " ".join(tied),
            "n_tied": 0 if top == 0 else len(tied),
            "best_s_gen": top,
            "runner_up": "",
            "runner_up_s_gen": float("nan"),
            "difference_low": float("nan"),
            "difference_high": float("nan"),
            "clear": False,
        }
        if top > 0 and lower.any():
            second = float(s[lower].max())
            j = int(np.flatnonzero(s == second)[0])
            i = int(np.flatnonzero(s == top)[0])
            rec["runner_up"] = " ".join(g for g, v in zip(names, s, strict=True) if v == second)
            rec["runner_up_s_gen"] = second
            if len(tied) == 1:
                a = rng.binomial(n[i], s[i], n_boot) / max(n[i], 1)
                b = rng.binomial(n[j], s[j], n_boot) / max(n[j], 1)
                lo, hi = np.quantile(a - b, [alpha, 1.0 - alpha])
                rec["difference_low"], rec["difference_high"] = float(lo), float(hi)
                rec["clear"] = bool(lo > 0)
        records.append(rec)
    cols = ["obj_id", "best", "n_tied", "best_s_gen", "runner_up", "runner_up_s_gen"]
    cols += ["difference_low", "difference_high", "clear"]
    return pd.DataFrame.from_records(records, columns=cols)


def best_gripper_share(best: pd.DataFrame, grippers: list[str]) -> pd.DataFrame:
    """Per gripper of ``grippers`` (and a last ``"none"`` row): ``n_best_alone`` (objects it is
    the single best on), ``n_clear`` (of those, distinguishable from the runner-up),
    ``n_tied`` (objects it shares the best ``S_gen`` on), ``n_best`` (alone + tied: objects it is
    a best gripper of) and ``objects`` (their ids). The ``"none"`` row counts the objects no
    gripper grasps. Ties are counted for every gripper in them, never split."""
    rows = []
    for g in [*grippers, NONE]:
        alone, clear, tied, objects = 0, 0, 0, []
        for r in best.itertuples():
            names = str(r.best).split()
            if g not in names:
                continue
            objects.append(int(r.obj_id))  # type: ignore[arg-type]
            if len(names) == 1:
                alone += 1
                clear += bool(r.clear)
            else:
                tied += 1
        rows.append(
            {
                "gripper": g,
                "n_best_alone": alone,
                "n_clear": clear,
                "n_tied": tied,
                "n_best": alone + tied,
                "objects": " ".join(str(o) for o in sorted(objects)),
            }
        )
    return pd.DataFrame(rows)


def best_gripper_table(
    df: pd.DataFrame, *, mesh_source: str = "gt", no_candidates: NoCandidates = ()
) -> pd.DataFrame:
    """:func:`best_gripper_share` of :func:`best_grippers` over every gripper with library
    rows on ``mesh_source`` (in the usual gripper order), for the report's figure and CSV."""
    sg = _library(df, mesh_source, no_candidates)
    grippers = order_grippers(list(sg["gripper"].astype(str).unique()))
    best = best_grippers(df, mesh_source=mesh_source, no_candidates=no_candidates)
    return best_gripper_share(best, grippers)


def choose_best_grippers(
    df: pd.DataFrame,
    *,
    mesh_sources: list[str],
    objects: list[int],
    grippers: list[str],
    no_candidates: NoCandidates = (),
) -> list[dict[str, Any]]:
    """The gripper each object is evaluated with under ``[evaluation] gripper = "best"``: per
    (mesh source, object), the gripper of ``grippers`` with the highest ``S_gen`` on that
    library, a tie broken by the order of ``grippers`` (the first listed wins), an object no
    gripper grasps given the first gripper. One record per pair: ``mesh_source, obj_id,
    gripper, s_gen, tied_with`` (the other grippers at the same ``S_gen``, space separated) and
    ``why`` (``best``, ``tie broken by the grippers' order`` or ``no gripper grasps it``)."""
    out: list[dict[str, Any]] = []
    for source in mesh_sources:
        sg = _library(df, source, no_candidates).set_index(["obj_id", "gripper"])["s_gen"]
        for obj in objects:
            s = {g: float(sg.get((obj, g), 0.0)) for g in grippers}
            top = max(s.values())
            tied = [g for g in grippers if s[g] == top]
            why = (
                "no gripper grasps it"
                if top == 0
                else "best"
                if len(tied) == 1
                else "tie broken by the grippers' order"
            )
            out.append(
                {
                    "mesh_source": source,
                    "obj_id": int(obj),
                    "gripper": tied[0],
                    "s_gen": top,
                    "tied_with": " ".join(tied[1:]),
                    "why": why,
                }
            )
    return out
