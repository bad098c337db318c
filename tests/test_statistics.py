"""Statistics over instances: bootstrap coverage, paired comparisons, instance-level correlation."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from graspbench_core.figures import s_est_table
from graspbench_core.statistics import (
    bootstrap_mean_ci,
    instance_correlation_table,
    instance_s_est,
    paired_comparison,
    s_est_ci_table,
)
from graspbench_core.synthetic_rows import synthetic_rows


def test_bootstrap_interval_covers_the_true_mean_at_least_90_in_100():
    rng = np.random.default_rng(0)
    a, b = 2.0, 3.0  # Beta(2, 3): an S_est-like value in [0, 1], true mean 0.4
    covered = 0
    for k in range(100):
        values = rng.beta(a, b, size=40)
        _, lo, hi = bootstrap_mean_ci(values, seed=k, n_boot=1000)
        covered += lo <= a / (a + b) <= hi
    assert covered >= 90, covered


def test_cluster_bootstrap_resamples_instances_not_points():
    """Nine grippers of one instance share its pose error: they are one draw, not nine."""
    rng = np.random.default_rng(1)
    per_instance = rng.uniform(0, 1, size=12)
    values = np.repeat(per_instance, 9) + rng.normal(0, 0.01, size=12 * 9)
    clusters = np.repeat(np.arange(12), 9)
    _, lo_pts, hi_pts = bootstrap_mean_ci(values)
    mean, lo, hi = bootstrap_mean_ci(values, clusters)
    assert mean == pytest.approx(values.mean())
    assert (hi - lo) > 2.5 * (hi_pts - lo_pts)  # ~sqrt(9) wider
    assert bootstrap_mean_ci([np.nan, np.nan]) == pytest.approx((np.nan,) * 3, nan_ok=True)


@pytest.fixture(scope="module")
def two_estimators() -> pd.DataFrame:
    """SYNTHETIC TEST INPUT (made-up outcomes): two estimators on the same GT mesh."""
    rows = synthetic_rows(seed=4, estimators=(("good", "gt"), ("bad", "gt")), instances_per_obj=4)
    return s_est_table(rows)


def test_paired_comparison_with_itself_contains_zero(two_estimators):
    same = paired_comparison(two_estimators, "good", "good")
    assert same.difference == 0.0 and same.ci_low <= 0.0 <= same.ci_high
    assert same.n_instances == len(instance_s_est(two_estimators).query("estimator == 'good'"))
    diff = paired_comparison(two_estimators, "good", "bad")
    assert diff.condition == "gt->gt" and diff.n_instances > 0
    assert diff.ci_low <= diff.difference <= diff.ci_high
    assert diff.line().startswith(f"good - bad = {diff.difference:+.2f} [")
    with pytest.raises(
        ValueError, match=r"'nope' is not in the results; they have: \['bad', 'good'\]"
    ):
        paired_comparison(two_estimators, "good", "nope")


def test_ci_table_counts_instances_and_points(two_estimators):
    table = s_est_ci_table(two_estimators, by=("estimator",))
    for r in table.itertuples():
        sub = two_estimators[
            (two_estimators.estimator == r.estimator) & two_estimators.s_est.notna()
        ]
        assert r.n_points == len(sub)
        assert r.n_instances == len(sub[["scene_id", "im_id", "obj_id", "inst"]].drop_duplicates())
        assert r.mean_s_est == pytest.approx(sub.s_est.mean())
        assert r.ci_low <= r.mean_s_est <= r.ci_high


def test_correlation_uses_one_point_per_instance_and_estimator(two_estimators):
    inst = instance_correlation_table(two_estimators)
    points = instance_s_est(two_estimators)
    te = inst[(inst.metric == "te_mm")].iloc[0]
    assert te.level == "instance" and te.gripper == "all"
    assert te.n == len(points[points.condition == te.condition])
    per = instance_correlation_table(two_estimators, per_gripper=True)
    assert set(per.gripper) == set(two_estimators.gripper)
    assert (per.level == "instance, gripper").all()


def test_compare_command_prints_one_line_and_names_known_estimators(tmp_path, capsys):
    from graspbench_core.cli import main as cli_main
    from graspbench_core.store import ResultsStore

    rows = synthetic_rows(seed=4, estimators=(("good", "gt"), ("bad", "gt")), instances_per_obj=4)
    store = ResultsStore.open(tmp_path / "store", config_hash="synthetic")
    for task_id, part in rows.groupby("task_id", observed=True):
        store.write_task(str(task_id), part)
    assert cli_main(["compare", str(store.root), "--a", "good", "--b", "bad"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    expected = paired_comparison(s_est_table(rows), "good", "bad").line()
    assert out == [expected]
    assert cli_main(["compare", str(store.root), "--a", "good", "--b", "zs6d"]) == 1
    err = capsys.readouterr().err
    assert "'zs6d' is not in the results; they have: ['bad', 'good']" in err
