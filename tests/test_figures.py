"""Metric tables, figures and the HTML report, checked against independent recomputations.

Rows are SYNTHETIC TEST INPUT (``graspbench_core.synthetic_rows`` or built by hand here), not
simulated results. The independent recomputations below use plain Python (dicts, sets, Counter)
on the raw rows, on purpose unlike the pandas groupby / merge code under test.
"""

from __future__ import annotations

import math
import re
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pandas as pd
import plotly.graph_objects as go
import pytest
from scipy import stats

from graspbench_core.cli import main as cli_main
from graspbench_core.figures import (
    OUTCOME_COLORS,
    all_figures,
    best_gripper_table,
    compounded_error_table,
    grasp_transitions,
    gripper_outcome_figure,
    gripper_s_gen_figure,
    mean_s_gen_table,
    mesh_source_outcome_figure,
    mesh_source_outcome_table,
    s_est_scatter_figure,
    s_est_table,
    s_est_vs_pose_error_figure,
    s_gen_table,
)
from graspbench_core.report import write_report
from graspbench_core.results_schema import (
    COLUMNS,
    POSE_ERROR_COLUMNS,
    empty_rows,
    to_table,
)
from graspbench_core.statistics import instance_correlation_table
from graspbench_core.store import ResultsStore
from graspbench_core.synthetic_rows import synthetic_rows
from graspbench_core.vocabulary import OUTCOMES

INST = ("scene_id", "im_id", "obj_id", "inst", "gripper", "estimator", "condition")


@pytest.fixture(scope="module")
def rows() -> pd.DataFrame:
    return synthetic_rows(
        seed=5,
        obj_ids=(1, 2, 3, 4, 6),
        grippers=("franka", "wsg_50", "robotiq_3f"),
        recon_methods=("recon_a", "recon_b"),
        estimators=(("est_gt", "gt"), ("est_a", "recon_a"), ("est_b", "recon_b")),
        n_candidates=30,
        instances_per_obj=2,
    )


@pytest.fixture(scope="module")
def store_rows(tmp_path_factory: pytest.TempPathFactory, rows: pd.DataFrame) -> Path:
    path = tmp_path_factory.mktemp("fig") / "store"
    store = ResultsStore.open(path, config_hash="h")
    for task_id, part in rows.groupby("task_id"):
        store.write_task(str(task_id), part)
    return path


def _records(df: pd.DataFrame) -> list[dict]:
    plain = df.copy()
    for c in plain.columns:
        if isinstance(plain[c].dtype, pd.CategoricalDtype):
            plain[c] = plain[c].astype(str)
    return plain.to_dict("records")


def _indep_s_gen(rows: pd.DataFrame) -> dict[tuple[str, str, int], tuple[int, int]]:
    n: Counter = Counter()
    ok: Counter = Counter()
    for r in _records(rows):
        if r["stage"] == "library":
            key = (r["mesh_source"], r["gripper"], int(r["obj_id"]))
            n[key] += 1
            ok[key] += r["outcome"] == "success"
    return {k: (ok[k], n[k]) for k in n}


def _indep_s_est(rows: pd.DataFrame) -> dict[tuple, tuple[int, int]]:
    gt_ok: dict[tuple, set[int]] = defaultdict(set)
    est_ok: dict[tuple, set[int]] = defaultdict(set)
    seen = set()
    for r in _records(rows):
        if r["stage"] == "library":
            continue
        key = tuple(r[k] for k in INST)
        seen.add(key)
        if r["outcome"] == "success":
            (gt_ok if r["stage"] == "gt" else est_ok)[key].add(int(r["grasp_id"]))
    return {k: (len(gt_ok[k] & est_ok[k]), len(gt_ok[k])) for k in seen}


def _row(**kw: object) -> dict:
    base = {
        "task_id": "t",
        "stage": "library",
        "condition": "",
        "estimator": "",
        "obj_id": 1,
        "gripper": "franka",
        "gripper_model_source": "real",
        "mesh_source": "gt",
        "est_mesh": "",
        "scene_id": -1,
        "im_id": -1,
        "inst": -1,
        "grasp_id": 0,
        "outcome": "success",
        "phase": "hold",
        "n_steps": 10,
        "sim_time_s": 1.0,
        "wall_time_s": 0.1,
        "error_reason": "",
        **dict.fromkeys(POSE_ERROR_COLUMNS, math.nan),
        "diameter_mm": 100.0,
        "symmetric": False,
        "width_m": 0.05,
        "settings_hash": "x",
        "seed": 0,
    }
    base.update(kw)
    return base


def _frame(records: list[dict]) -> pd.DataFrame:
    return to_table(pd.DataFrame(records, columns=list(COLUMNS))).to_pandas()


def test_s_est_counts_only_grasps_that_succeeded_at_the_true_pose() -> None:
    inst = {
        "stage": "gt",
        "condition": "gt->gt",
        "estimator": "e",
        "est_mesh": "gt",
        "scene_id": 48,
        "im_id": 1,
        "inst": 0,
        "te_mm": 5.0,
        "re_deg": 1.0,
        "add_mm": 6.0,
        "adi_mm": 4.0,
        "mssd_mm": 7.0,
        "mspd_px": 3.0,
    }
    gt = [_row(**inst, grasp_id=g, outcome=o) for g, o in enumerate(["success"] * 3 + ["slipped"])]
    est = [
        _row(**{**inst, "stage": "est"}, grasp_id=0, outcome="success"),
        _row(**{**inst, "stage": "est"}, grasp_id=1, outcome="collision"),
        _row(**{**inst, "stage": "est"}, grasp_id=2, outcome="slipped"),
        _row(**{**inst, "stage": "est"}, grasp_id=3, outcome="success"),  # failed at gt
    ]
    # a second instance where no grasp succeeded at the true pose: S_est undefined
    other = {**inst, "inst": 1}
    gt2 = [_row(**other, grasp_id=0, outcome="no_contact")]
    table = s_est_table(_frame(gt + est + gt2))
    assert len(table) == 2
    first = table[table["inst"] == 0].iloc[0]
    assert (first["n_gt_success"], first["n_est_success"]) == (3, 1)
    assert first["s_est"] == pytest.approx(1 / 3)
    assert first["te_mm"] == 5.0 and first["mspd_px"] == 3.0
    second = table[table["inst"] == 1].iloc[0]
    assert second["n_gt_success"] == 0 and np.isnan(second["s_est"])
    trans = grasp_transitions(_frame(gt + est + gt2))
    got = {
        (int(r.inst), int(r.grasp_id)): (r.outcome_gt, r.outcome_est) for r in trans.itertuples()
    }
    assert got == {
        (0, 0): ("success", "success"),
        (0, 1): ("success", "collision"),
        (0, 2): ("success", "slipped"),
        (0, 3): ("slipped", "success"),
        (1, 0): ("no_contact", ""),
    }


def test_best_gripper_reports_ties_as_ties_and_ungraspable_objects_as_none() -> None:
    recs = []
    # obj 1: franka 2/4, wsg_50 2/4 (tie); obj 2: franka 1/4, wsg_50 3/4; obj 3: nobody
    for obj, grip, n_ok in [
        (1, "franka", 2),
        (1, "wsg_50", 2),
        (2, "franka", 1),
        (2, "wsg_50", 3),
        (3, "franka", 0),
        (3, "wsg_50", 0),
    ]:
        for g in range(4):
            recs.append(
                _row(
                    obj_id=obj,
                    gripper=grip,
                    grasp_id=g,
                    outcome="success" if g < n_ok else "slipped",
                )
            )
    df = _frame(recs)
    best = best_gripper_table(df).set_index("gripper")
    assert list(best.index) == ["franka", "wsg_50", "none"]
    assert (best.loc["franka", "n_best_alone"], best.loc["franka", "n_tied"]) == (0, 1)
    assert (best.loc["wsg_50", "n_best_alone"], best.loc["wsg_50", "n_tied"]) == (1, 1)
    assert best.loc["wsg_50", "objects"] == "1 2" and best.loc["franka", "objects"] == "1"
    assert best.loc["none", "n_best"] == 1 and best.loc["none", "objects"] == "3"
    # 3/4 against 1/4 over 4 candidates each: not distinguishable
    assert best.loc["wsg_50", "n_clear"] == 0
    mean = mean_s_gen_table(df).set_index("gripper")
    assert mean.loc["franka", "mean_s_gen"] == pytest.approx((0.5 + 0.25 + 0) / 3)
    assert mean.loc["wsg_50", "ci_low"] <= mean.loc["wsg_50", "mean_s_gen"]
    assert mean.loc["wsg_50", "mean_s_gen"] <= mean.loc["wsg_50", "ci_high"]
    assert mean.loc["franka", "max_width_mm"] == pytest.approx(80.0)
    assert list(mean.index) == ["franka", "wsg_50"]


def test_s_gen_and_s_est_match_independent_recomputation(rows: pd.DataFrame) -> None:
    sg = s_gen_table(rows)
    indep = _indep_s_gen(rows)
    assert len(sg) == len(indep)
    for r in sg.itertuples():
        ok, n = indep[(r.mesh_source, r.gripper, r.obj_id)]
        assert (r.n_success, r.n_candidates) == (ok, n)
        assert r.s_gen == ok / n
    se = s_est_table(rows)
    indep_e = _indep_s_est(rows)
    assert len(se) == len(indep_e)
    for r in se.to_dict("records"):
        n_est, n_gt = indep_e[tuple(r[k] for k in INST)]
        assert (r["n_est_success"], r["n_gt_success"]) == (n_est, n_gt)
        assert (np.isnan(r["s_est"]) and n_gt == 0) or r["s_est"] == n_est / n_gt


def test_rank_correlation_equals_pearson_of_ranks(rows: pd.DataFrame) -> None:
    se = s_est_table(rows)
    corr = instance_correlation_table(se)
    assert set(corr["condition"]) == {"gt->gt", "gt->recon", "recon->recon"}
    assert set(corr["level"]) == {"instance"}
    se = se[se["s_est"].notna()]
    # one point per (instance, estimator): S_est averaged over the grippers
    keys = ["scene_id", "im_id", "obj_id", "inst", "estimator", "condition"]
    se = se.groupby(keys, as_index=False).agg(
        {"s_est": "mean", "symmetric": "first", **{m: "first" for m in POSE_ERROR_COLUMNS}}
    )
    for r in corr.itertuples():
        sub = se[se["condition"] == r.condition]
        if r.group != "all":
            sub = sub[sub["symmetric"] == (r.group == "symmetric")]
        x = sub[r.metric].rank().to_numpy()
        y = sub["s_est"].rank().to_numpy()
        assert r.n == len(sub)
        if len(sub) >= 3 and x.std() > 0 and y.std() > 0:
            assert r.rho == pytest.approx(np.corrcoef(x, y)[0, 1], abs=1e-12)
        else:
            assert np.isnan(r.rho)


def test_compounded_error_means(rows: pd.DataFrame) -> None:
    se = s_est_table(rows)
    comp = compounded_error_table(se)
    got = {(r.reconstruction, r.estimator, r.condition): r.mean_s_est for r in comp.itertuples()}
    sums: dict[tuple, list[float]] = defaultdict(list)
    for key, (n_est, n_gt) in _indep_s_est(rows).items():
        if n_gt:
            est = key[5]
            recon = {"est_gt": "gt", "est_a": "recon_a", "est_b": "recon_b"}[est]
            sums[(recon, est, key[6])].append(n_est / n_gt)
    assert set(got) == set(sums)
    for k, vals in sums.items():
        assert got[k] == pytest.approx(sum(vals) / len(vals), rel=1e-12)


def test_figures_show_the_table_numbers(rows: pd.DataFrame) -> None:
    fig = gripper_s_gen_figure(rows)
    heat = fig.data[0]
    assert isinstance(heat, go.Heatmap)
    indep = _indep_s_gen(rows)
    assert list(heat.x) == ["Franka Hand", "WSG 50", "Robotiq 3F"]
    grippers = ["franka", "wsg_50", "robotiq_3f"]
    # objects sorted by their mean S_gen over grippers, best grasped first (the paper's order)
    mean = {o: np.mean([ok / n for (m, g, oo), (ok, n) in indep.items() if m == "gt" and oo == o])
            for o in [1, 2, 3, 4, 6]}  # fmt: skip
    order = sorted(mean, key=lambda o: -mean[o])
    assert list(heat.y) == [f"obj {o}" for o in order]
    for i, obj in enumerate(order):
        for j, grip in enumerate(grippers):
            ok, n = indep[("gt", grip, obj)]
            assert heat.z[i][j] == pytest.approx(ok / n)

    out = gripper_outcome_figure(rows)
    assert [t.name for t in out.data] == list(OUTCOMES)
    assert [t.marker.color for t in out.data] == [OUTCOME_COLORS[o] for o in OUTCOMES]
    shares = np.array([np.asarray(t.y, dtype=float) for t in out.data])
    np.testing.assert_allclose(shares.sum(axis=0), 1.0)
    notes = sorted(a.text for a in out.layout.annotations)
    assert notes == ["110 mm", "150 mm", "80 mm"]  # wsg_50, robotiq_3f, franka max openings

    sc = s_est_vs_pose_error_figure(rows, condition="gt->recon")
    se = s_est_table(rows)
    se = se[(se["condition"] == "gt->recon") & se["s_est"].notna()]
    # one point per (instance, estimator): S_est averaged over the grippers
    inst_keys = ["scene_id", "im_id", "obj_id", "inst", "estimator"]
    se = se.groupby(inst_keys, as_index=False).agg(
        {"s_est": "mean", **{m: "first" for m in POSE_ERROR_COLUMNS}}
    )
    titles = [a.text for a in sc.layout.annotations]
    for metric, title in zip(POSE_ERROR_COLUMNS, titles, strict=True):
        rho = stats.spearmanr(se[metric], se["s_est"]).statistic
        assert re.search(rf"ρ = {rho:.2f} \(n={len(se)}\)", title), title
    n_points = sum(len(t.x) for t in sc.data if t.xaxis == "x")
    assert n_points == len(se)
    colours = {t.name: t.marker.color for t in sc.data}
    assert colours["symmetric"] != colours["not symmetric"]


def test_report_csvs_match_independent_numbers(
    tmp_path: Path, rows: pd.DataFrame, store_rows: Path
) -> None:
    out = tmp_path / "rep" / "report.html"
    assert cli_main(["report", str(store_rows), "--out", str(out)]) == 0
    page = out.read_text()
    assert page.count("<script type='text/javascript'>") == 1  # plotly.js inlined once
    assert page.count("Plotly.newPlot") >= 11  # but one call per figure
    assert "src=" not in re.sub(
        r"<script type='text/javascript'>.*?</script>", "", page, flags=re.S
    )
    for name in (
        "gripper_s_gen",
        "best_gripper",
        "compounded_error",
        "s_est_vs_pose_error_gt_to_gt",
    ):
        assert f"id='{name}'" in page

    sg = pd.read_csv(out.with_name("report-s_gen.csv"))
    indep = _indep_s_gen(rows)
    assert len(sg) == len(indep)
    for r in sg.itertuples():
        ok, n = indep[(r.mesh_source, r.gripper, r.obj_id)]
        assert (r.n_success, r.n_candidates) == (ok, n) and r.s_gen == pytest.approx(ok / n)

    indep_e = _indep_s_est(rows)
    n_csv = 0
    for tag in ("gt_to_gt", "gt_to_recon", "recon_to_recon"):
        csv = pd.read_csv(out.with_name(f"report-s_est_{tag}.csv"), keep_default_na=False)
        n_csv += len(csv)
        for r in csv.to_dict("records"):
            n_est, n_gt = indep_e[tuple(r[k] for k in INST)]
            assert (r["n_est_success"], r["n_gt_success"]) == (n_est, n_gt)
    assert n_csv == len(indep_e)

    outcomes = pd.read_csv(out.with_name("report-gripper_outcomes.csv"))
    counts: Counter = Counter(
        (r["gripper"], r["outcome"])
        for r in _records(rows)
        if r["stage"] == "library" and r["mesh_source"] == "gt"
    )
    for r in outcomes.to_dict("records"):
        for o in OUTCOMES:
            assert r[f"n_{o}"] == counts[(r["gripper"], o)]
        assert r["n_trials"] == sum(counts[(r["gripper"], o)] for o in OUTCOMES)

    best = pd.read_csv(out.with_name("report-best_gripper.csv"), keep_default_na=False)
    credit: Counter = Counter()
    for obj in {k[2] for k in indep}:
        s = {g: ok / n for (m, g, o), (ok, n) in indep.items() if m == "gt" and o == obj}
        winners = [g for g, v in s.items() if v == max(s.values())] if max(s.values()) else []
        for g in winners or ["none"]:
            credit[g] += 1  # a tie counts for every tied gripper
    assert {r.gripper: r.n_best for r in best.itertuples()} == {
        g: credit.get(g, 0) for g in ["franka", "wsg_50", "robotiq_3f", "none"]
    }

    est_out = pd.read_csv(out.with_name("report-estimator_outcomes.csv"))
    est_counts: Counter = Counter(
        (r["estimator"], r["condition"], r["obj_id"], r["outcome"])
        for r in _records(rows)
        if r["stage"] == "est"
    )
    for r in est_out.to_dict("records"):
        for o in OUTCOMES:
            assert r[f"n_{o}"] == est_counts[(r["estimator"], r["condition"], r["obj_id"], o)]


def test_report_of_a_library_only_store_explains_missing_figures(
    tmp_path: Path, rows: pd.DataFrame
) -> None:
    lib = rows[rows.stage == "library"]
    files = write_report(lib, tmp_path / "lib.html")
    page = files.html.read_text()
    assert "no instance with a successful gt grasp under gt-\\u003egt" in page
    assert "no est rows" in page
    assert pd.read_csv(files.csv["compounded_error"]).empty
    assert len(pd.read_csv(files.csv["s_gen"])) == len(_indep_s_gen(lib))
    empty = all_figures(empty_rows())
    assert all(isinstance(f.figure, go.Figure) for f in empty)
    with pytest.raises(ValueError, match=r"expected a \.html"):
        write_report(lib, tmp_path / "lib.pdf")


def test_status_cli_prints_progress(
    store_rows: Path, rows: pd.DataFrame, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli_main(["status", str(store_rows)]) == 0
    text = capsys.readouterr().out
    n_lib = int((rows.stage == "library").sum())
    assert re.search(rf"^library\s+{n_lib:,}\s", text, flags=re.M)
    n_eval_tasks = rows.loc[rows.stage != "library", "task_id"].nunique()
    assert re.search(rf"^eval\s+{n_eval_tasks:,}\s+0\s", text, flags=re.M)
    assert re.search(rf"^total\s+{len(rows):,}$", text, flags=re.M)
    assert cli_main(["status", str(store_rows.parent / "nope")]) == 1
    assert "not a results store" in capsys.readouterr().err


def test_single_metric_scatter_highlights_the_selected_instance(rows: pd.DataFrame) -> None:
    se = s_est_table(rows)
    sel = se[(se["condition"] == "gt->gt") & (se["gripper"] == "wsg_50") & se["s_est"].notna()]
    first = sel.iloc[0]
    key = tuple(int(first[k]) for k in ("scene_id", "im_id", "obj_id", "inst"))
    fig = s_est_scatter_figure(
        se, metric="add_mm", condition="gt->gt", gripper="wsg_50", highlight=key
    )
    points = [t for t in fig.data if t.name != "selected instance"]
    assert sum(len(t.x) for t in points) == len(sel)
    marked = next(t for t in fig.data if t.name == "selected instance")
    assert list(marked.x) == [first["add_mm"]] and list(marked.y) == [first["s_est"]]
    rho = stats.spearmanr(sel["add_mm"], sel["s_est"]).statistic
    assert f"ρ = {rho:.2f} (n={len(sel)})" in fig.layout.title.text
    ids = {tuple(int(v) for v in c) for t in points for c in t.customdata}
    assert key in ids
    with pytest.raises(ValueError, match="unknown pose error 'add'"):
        s_est_scatter_figure(se, metric="add")
    empty = s_est_scatter_figure(se, estimator="nobody")
    assert empty.layout.annotations[0].text == "no S_est values for this selection"


def test_approximate_gripper_models_are_labelled_in_the_figures() -> None:
    """A generated gripper model is never shown as the real one (gripper_model_source)."""
    from graspbench_core.figures import gripper_labels

    records = [
        _row(gripper="franka", grasp_id=0),
        _row(gripper="robotiq_2f_140", gripper_model_source="approximate", grasp_id=0),
        _row(gripper="wsg_50", gripper_model_source="packaged", grasp_id=0),
        _row(gripper="sawyer", gripper_model_source="approximate", grasp_id=0),
        _row(gripper="sawyer", gripper_model_source="real", grasp_id=1),
    ]
    df = _frame(records)
    labels = gripper_labels(df)
    assert labels == {
        "franka": "Franka Hand",
        "robotiq_2f_140": "Robotiq 2F-140 (approximate model)",
        "wsg_50": "WSG 50 (packaged model)",
        "sawyer": "Sawyer Electric Gripper (real + approximate models)",
    }
    heat = gripper_s_gen_figure(df).data[0]
    assert "Robotiq 2F-140 (approximate model)" in list(heat.x)
    bars = gripper_outcome_figure(df).data[0]
    assert "Franka Hand" in list(bars.x) and "WSG 50 (packaged model)" in list(bars.x)


def test_error_grid_has_one_panel_per_pose_error_with_its_rho(rows: pd.DataFrame) -> None:
    """The inspector's S_est-against-each-error view: six panels, each with Spearman's rho of
    the filtered instances, every instance once per panel, the selection ringed."""
    from graspbench_core.figures import POSE_ERROR_LABELS, s_est_error_grid_figure

    se = s_est_table(rows)
    sel = se[(se["condition"] == "gt->gt") & (se["gripper"] == "wsg_50") & se["s_est"].notna()]
    first = sel.iloc[0]
    key = tuple(int(first[k]) for k in ("scene_id", "im_id", "obj_id", "inst"))
    fig = s_est_error_grid_figure(se, gripper="wsg_50", condition="gt->gt", highlight=key)
    titles = [a.text for a in fig.layout.annotations]
    assert len(titles) == 6
    for metric, title in zip(POSE_ERROR_LABELS, titles, strict=True):
        rho = stats.spearmanr(sel[metric], sel["s_est"]).statistic
        assert title == f"{POSE_ERROR_LABELS[metric]}: ρ = {rho:.2f} (n={len(sel)})"
    points = [t for t in fig.data if t.name != "selected instance"]
    assert sum(len(t.x) for t in points) == 6 * len(sel)
    rings = [t for t in fig.data if t.name == "selected instance"]
    assert len(rings) == 6 and all(list(t.y) == [first["s_est"]] for t in rings)
    empty = s_est_error_grid_figure(se, gripper="nobody")
    assert "no S_est values" in empty.layout.annotations[0].text


def test_mesh_source_outcomes_show_both_readings_of_a_reconstruction() -> None:
    """A reconstruction's library: its outcomes on the mesh planned on, and the same candidates'
    outcomes on the GT object, as two bars (the paper's Fig. 4 breakdown, both readings)."""
    recs = []
    for stage, mesh, outcomes in [
        ("library", "gt", ["success", "success", "collision", "collision"]),
        ("library", "recon_a", ["success", "success", "success", "collision"]),
        ("library_on_gt", "recon_a", ["success", "collision", "collision", "slipped"]),
    ]:
        for g, o in enumerate(outcomes):
            phase = {"success": "hold", "collision": "approach", "slipped": "lift"}[o]
            recs.append(_row(stage=stage, mesh_source=mesh, grasp_id=g, outcome=o, phase=phase))
    table = mesh_source_outcome_table(_frame(recs))
    got = {(r.executed_on, r.mesh_source): (r.share_success, r.share_collision)
           for r in table.itertuples()}  # fmt: skip
    assert got == {
        ("same mesh", "gt"): (0.5, 0.5),
        ("same mesh", "recon_a"): (0.75, 0.25),
        ("gt object", "recon_a"): (0.25, 0.5),
    }
    fig = mesh_source_outcome_figure(_frame(recs))
    assert list(fig.data[0].x) == ["gt", "recon_a", "recon_a (on GT)"]
