"""Statistics over object instances: bootstrap intervals, paired comparisons, correlations.

PROTOCOL.md ("Metrics"): the unit of a statistic is the object instance, not the trial. Trials of
one instance share its pose error, so they are not independent draws:

- A confidence interval of a mean ``S_est`` resamples **instances** (with every gripper's point
  of a resampled instance), the percentile bootstrap of Efron & Tibshirani (1993).
- A comparison of two estimators is **paired** on the instances both were run on: the mean of the
  per-instance differences, with a paired bootstrap interval.
- Correlations with the pose errors use one point per (instance, estimator): ``S_est`` averaged
  over the grippers (the grippers of one instance share one pose error).

Every function takes :func:`graspbench_core.metrics.s_est_table`'s output (one row per
instance, gripper, estimator and condition, with ``s_est`` NaN for an empty ``G_gt``).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from .results_schema import POSE_ERROR_COLUMNS

__all__ = [
    "DEFAULT_BOOTSTRAP",
    "INSTANCE_KEYS",
    "PairedComparison",
    "bootstrap_mean_ci",
    "instance_correlation_table",
    "instance_count_table",
    "instance_s_est",
    "paired_comparison",
    "s_est_ci_table",
]

log = logging.getLogger(__name__)

INSTANCE_KEYS: tuple[str, ...] = ("scene_id", "im_id", "obj_id", "inst")
"""Columns that identify one object instance in one image."""
DEFAULT_BOOTSTRAP = 2000
"""Bootstrap resamples of every interval."""


def bootstrap_mean_ci(
    values: Sequence[float] | np.ndarray,
    clusters: Sequence[object] | np.ndarray | pd.Series | None = None,
    *,
    level: float = 0.95,
    n_boot: int = DEFAULT_BOOTSTRAP,
    seed: int = 0,
) -> tuple[float, float, float]:
    """``(mean, low, high)``: the mean of ``values`` and its percentile bootstrap interval.

    ``clusters`` (same length, e.g. an instance key per value) makes it a cluster bootstrap:
    whole clusters are resampled, so values that share a cluster move together. NaN values are
    left out; no value gives ``(nan, nan, nan)``, one cluster a zero-width interval.
    """
    v = np.asarray(values, dtype=float)
    keep = np.isfinite(v)
    if clusters is None:
        codes = np.arange(len(v))
    else:
        codes = pd.factorize(pd.Series(list(clusters)))[0]
        if len(codes) != len(v):
            raise ValueError(f"clusters: expected {len(v)} labels, got {len(codes)}")
    v, codes = v[keep], codes[keep]
    if len(v) == 0:
        return float("nan"), float("nan"), float("nan")
    if not 0 < level < 1:
        raise ValueError(f"level: expected a number in (0, 1), got {level}")
    _, codes = np.unique(codes, return_inverse=True)
    k = int(codes.max()) + 1
    sums = np.bincount(codes, weights=v, minlength=k)
    counts = np.bincount(codes, minlength=k).astype(float)
    mean = float(sums.sum() / counts.sum())
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, k, size=(n_boot, k))
    boot = sums[idx].sum(axis=1) / counts[idx].sum(axis=1)
    alpha = (1.0 - level) / 2.0
    lo, hi = np.quantile(boot, [alpha, 1.0 - alpha])
    return mean, float(lo), float(hi)


def _instance_label(df: pd.DataFrame) -> pd.Series:
    return df[list(INSTANCE_KEYS)].astype(int).astype(str).agg("/".join, axis=1)


def s_est_ci_table(
    s_est: pd.DataFrame,
    *,
    by: Sequence[str] = ("estimator", "condition"),
    level: float = 0.95,
    n_boot: int = DEFAULT_BOOTSTRAP,
    seed: int = 0,
) -> pd.DataFrame:
    """Mean ``S_est`` per group with its instance-resampling bootstrap interval.

    Columns: ``by...``, ``n_instances`` (instances with a defined ``S_est``), ``n_points``
    ((instance, gripper) points), ``mean_s_est``, ``ci_low``, ``ci_high``. Instances with an
    empty ``G_gt`` are left out (:func:`instance_count_table` counts them).
    """
    by = list(by)
    cols = [*by, "n_instances", "n_points", "mean_s_est", "ci_low", "ci_high"]
    valid = s_est[np.isfinite(s_est["s_est"].to_numpy(dtype=float))]
    if valid.empty:
        return pd.DataFrame(columns=cols)
    records = []
    for key, grp in valid.groupby(by, sort=True, observed=True):
        labels = _instance_label(grp)
        mean, lo, hi = bootstrap_mean_ci(
            grp["s_est"].to_numpy(dtype=float), labels, level=level, n_boot=n_boot, seed=seed
        )
        key = key if isinstance(key, tuple) else (key,)
        records.append([*key, labels.nunique(), len(grp), mean, lo, hi])
    return pd.DataFrame(records, columns=cols)


def instance_s_est(s_est: pd.DataFrame) -> pd.DataFrame:
    """``S_est`` averaged over the grippers: one row per (instance, estimator, condition).

    Columns: the instance keys, ``estimator, condition, n_grippers, s_est``, the pose errors and
    ``symmetric`` (shared by the grippers of an instance). Empty-``G_gt`` points are left out of
    the mean; an instance with none left is dropped.
    """
    keys = [*INSTANCE_KEYS, "estimator", "condition"]
    valid = s_est[np.isfinite(s_est["s_est"].to_numpy(dtype=float))]
    cols = [*keys, "n_grippers", "s_est", *POSE_ERROR_COLUMNS, "symmetric"]
    if valid.empty:
        return pd.DataFrame(columns=cols)
    agg = {"n_grippers": ("s_est", "size"), "s_est": ("s_est", "mean")}
    agg |= {c: (c, "first") for c in [*POSE_ERROR_COLUMNS, "symmetric"]}
    out = valid.groupby(keys, observed=True, sort=True).agg(**agg).reset_index()
    return out[cols]


def instance_correlation_table(s_est: pd.DataFrame, *, per_gripper: bool = False) -> pd.DataFrame:
    """Spearman correlation of ``S_est`` with each pose error, one point per (instance,
    estimator) with ``S_est`` averaged over the grippers (``level="instance"``), or per gripper
    (``per_gripper=True``, ``level="instance, gripper"``: one point per instance and estimator
    for that gripper).

    Columns: ``condition, gripper`` (``"all"`` at the instance level), ``metric, group``
    (``all``, ``symmetric``, ``asymmetric``: the objects with / without a symmetry), ``level, n,
    rho, p_value`` (NaN with fewer than 3 points or a constant column). Missed instances (NaN
    pose errors) are left out of the correlations.
    """
    cols = ["condition", "gripper", "metric", "group", "level", "n", "rho", "p_value"]
    if per_gripper:
        valid = s_est[np.isfinite(s_est["s_est"].to_numpy(dtype=float))]
        groups = [
            (c, str(g), sub) for (c, g), sub in valid.groupby(["condition", "gripper"], sort=True)
        ]
        level = "instance, gripper"
    else:
        points = instance_s_est(s_est)
        groups = [(c, "all", sub) for c, sub in points.groupby("condition", sort=True)]
        level = "instance"
    records = []
    for condition, gripper, sub in groups:
        sym = sub["symmetric"].astype(bool).to_numpy()
        for metric in POSE_ERROR_COLUMNS:
            for group, mask in (
                ("all", np.ones_like(sym)),
                ("symmetric", sym),
                ("asymmetric", ~sym),
            ):
                x = sub[metric].to_numpy(dtype=float)[mask]
                y = sub["s_est"].to_numpy(dtype=float)[mask]
                keep = np.isfinite(x)
                x, y = x[keep], y[keep]
                rho = p = float("nan")
                if len(x) >= 3 and np.ptp(x) > 0 and np.ptp(y) > 0:
                    res = stats.spearmanr(x, y)
                    rho, p = float(res.statistic), float(res.pvalue)
                records.append([condition, gripper, metric, group, level, len(x), rho, p])
    return pd.DataFrame(records, columns=cols)


@dataclass(frozen=True)
class PairedComparison:
    """``S_est(a) - S_est(b)`` on the instances both estimators were run on."""

    a: str
    b: str
    condition: str
    n_instances: int
    """Instances with a defined ``S_est`` for both (grippers averaged per instance)."""
    mean_a: float
    mean_b: float
    difference: float
    ci_low: float
    ci_high: float
    level: float = 0.95

    def line(self) -> str:
        """``"A - B = +0.16 [0.09, 0.23] on 36 instances"``."""
        if self.n_instances == 0:
            return f"{self.a} - {self.b}: no instance that both were run on ({self.condition})"
        return (
            f"{self.a} - {self.b} = {self.difference:+.2f} [{self.ci_low:.2f}, {self.ci_high:.2f}]"
            f" on {self.n_instances} instances ({self.condition}; S_est {self.mean_a:.2f} vs "
            f"{self.mean_b:.2f}, {self.level:.0%} paired bootstrap interval)"
        )


def paired_comparison(
    s_est: pd.DataFrame,
    a: str,
    b: str,
    *,
    condition: str | None = None,
    level: float = 0.95,
    n_boot: int = DEFAULT_BOOTSTRAP,
    seed: int = 0,
) -> PairedComparison:
    """Compare estimators ``a`` and ``b`` on the instances both saw (paired bootstrap).

    Each instance contributes ``S_est`` averaged over the grippers that have a defined value for
    both estimators. ``condition`` defaults to the one both were run under (``gt->gt`` first).
    Raises ``ValueError`` naming the estimators the table has when ``a`` or ``b`` is not one.
    """
    have = sorted(str(e) for e in pd.unique(s_est["estimator"]))
    for name in (a, b):
        if name not in have:
            raise ValueError(f"estimator {name!r} is not in the results; they have: {have}")
    if condition is None:
        both: set[str] = set(s_est.loc[s_est["estimator"] == a, "condition"]) & set(
            s_est.loc[s_est["estimator"] == b, "condition"]
        )
        if not both:
            raise ValueError(f"estimators {a!r} and {b!r} share no condition")
        condition = sorted(both, key=("gt->gt", "gt->recon", "recon->recon").index)[0]
    keys = [*INSTANCE_KEYS, "gripper"]
    sub = s_est[(s_est["condition"] == condition) & np.isfinite(s_est["s_est"].astype(float))]
    pa = sub[sub["estimator"] == a].set_index(keys)["s_est"]
    pb = sub[sub["estimator"] == b].set_index(keys)["s_est"]
    joined = pd.concat([pa.rename("a"), pb.rename("b")], axis=1, join="inner").reset_index()
    per_inst = joined.groupby(list(INSTANCE_KEYS), sort=True)[["a", "b"]].mean()
    diff = (per_inst["a"] - per_inst["b"]).to_numpy()
    mean, lo, hi = bootstrap_mean_ci(diff, level=level, n_boot=n_boot, seed=seed)
    return PairedComparison(
        a=a,
        b=b,
        condition=condition,
        n_instances=len(per_inst),
        mean_a=float(per_inst["a"].mean()) if len(per_inst) else float("nan"),
        mean_b=float(per_inst["b"].mean()) if len(per_inst) else float("nan"),
        difference=mean,
        ci_low=lo,
        ci_high=hi,
        level=level,
    )


def instance_count_table(
    s_est: pd.DataFrame,
    planned: Sequence[Mapping[str, Any]] = (),
    *,
    grippers: Sequence[str] = (),
) -> pd.DataFrame:
    """What ``S_est`` is computed over, per (estimator, condition, gripper).

    ``planned`` are the runner's instance counts per (condition, estimator)
    (:meth:`graspbench_core.store.ResultsStore.planned_instances`); without them the counts come
    from the rows alone. Columns: ``estimator, condition, gripper, n_instances, n_detected,
    n_missed, missing`` (``fail``: missed instances count as S_est 0; ``skip``: left out),
    ``n_empty_G_gt`` (instances evaluated whose ``G_gt`` is empty: left out of S_est, including
    those without any library grasp), ``n_in_s_est`` (instances S_est averages over).
    """
    cols = [
        "estimator", "condition", "gripper", "n_instances", "n_detected", "n_missed",
        "missing", "n_empty_G_gt", "n_in_s_est",
    ]  # fmt: skip
    records = []
    by_eval = {(str(r["estimator"]), str(r["condition"])): r for r in planned}
    seen = s_est[["estimator", "condition"]].drop_duplicates().itertuples(index=False)
    pairs = sorted(set(by_eval) | {(str(e), str(c)) for e, c in seen})
    all_grippers = sorted({*map(str, pd.unique(s_est["gripper"])), *grippers})
    for est, cond in pairs:
        sub = s_est[(s_est["estimator"] == est) & (s_est["condition"] == cond)]
        plan = by_eval.get((est, cond))
        for gripper in all_grippers:
            g = sub[sub["gripper"] == gripper]
            finite = np.isfinite(g["s_est"].to_numpy(dtype=float))
            n_in = int(finite.sum())
            if plan is not None:
                n_inst, n_det, n_miss = (
                    int(plan[k]) for k in ("n_instances", "n_detected", "n_missed")
                )
                missing = str(plan.get("missing", "fail"))
            else:
                n_inst = n_det = len(g)
                n_miss, missing = 0, "fail"
            n_eval = n_det + (n_miss if missing == "fail" else 0)
            records.append(
                [est, cond, gripper, n_inst, n_det, n_miss, missing, n_eval - n_in, n_in]
            )
    return pd.DataFrame(records, columns=cols)
