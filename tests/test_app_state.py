"""Inspector logic without a browser: data loading and bad input, selection resolution, what-if
pose errors, the pose chain, grasp filters (real YCB-V slice, real GDRNPP estimates)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from app.model.data import WHAT_IF, InspectorData, decimate_for_display, split_estimator_name
from app.model.poses import scene_poses, what_if_T_c2o
from app.model.state import FILTERS, GraspOutcomes, Selection, filter_grasps, resolve
from app.view.scene import frustum_fov_aspect, grasp_glyph
from graspbench_core.tolerances import tol
from graspbench_core.transforms import euler_xyz_deg_to_matrix, make_transform

GDRNPP = (
    Path(__file__).resolve().parents[1].parent / "shared/data/pose_results/gdrnppso_ycbv-test.csv"
)


@pytest.fixture(scope="module")
def data(ycbv_dir: Path, grippers_dir: Path) -> InspectorData:
    return InspectorData(ycbv_dir, results=[GDRNPP], grippers_dir=grippers_dir, n_candidates=40)


def test_estimator_names_split_mesh_suffix() -> None:
    assert split_estimator_name("fpsynth-gt") == ("fpsynth", "gt")
    assert split_estimator_name("fpsynth-instant-ngp") == ("fpsynth", "instant-ngp")
    assert split_estimator_name("mpsynth-nerfacto") == ("mpsynth", "nerfacto")
    assert split_estimator_name("gdrnppso") == ("gdrnppso", "gt")
    assert split_estimator_name("my-est", ("est",)) == ("my", "est")


def test_real_data_loads(data: InspectorData) -> None:
    assert data.problems == []
    assert len(data.images) == 12  # one image per real test scene 48-59
    assert data.estimators == ["gdrnppso"]
    assert data.conditions("gdrnppso") == ["gt->gt"]
    assert data.source("gdrnppso", "gt->gt").n_rows == 4109


def test_resolve_real_estimate_matches_bop_errors(data: InspectorData) -> None:
    sel = Selection(image=data.images[0], estimator="gdrnppso", gripper="franka")
    r = resolve(data, sel)
    assert r.problems == ()
    inst = r.instance
    est = data.estimate_for("gdrnppso", inst)
    assert est is not None
    np.testing.assert_array_equal(r.T_c2o_est, est.T_c2o)
    te_mm = np.linalg.norm(est.T_c2o[:3, 3] - inst.T_c2o_gt[:3, 3]) * 1e3
    assert r.errors.te_mm == pytest.approx(te_mm, rel=1e-12)
    # the chain of PROTOCOL.md: executed at T_w2c @ T_c2o_est @ T_o2g, physical object at GT
    T_o2g = r.grasps.T_o2g[r.selection.grasp]
    np.testing.assert_allclose(r.poses.T_w2g_est, inst.T_w2c @ est.T_c2o @ T_o2g, atol=1e-12)
    np.testing.assert_allclose(r.poses.T_w2g_gt, inst.T_w2c @ inst.T_c2o_gt @ T_o2g, atol=1e-12)
    np.testing.assert_allclose(r.poses.T_w2o_gt, inst.T_w2c @ inst.T_c2o_gt, atol=1e-12)
    assert r.T_w2g_exec is r.poses.T_w2g_est
    assert resolve(data, sel.with_(execute_at="gt")).T_w2g_exec is not None


@pytest.mark.parametrize(
    ("t_mm", "r_deg", "te_mm", "re_deg"),
    [
        ((10.0, 0.0, 0.0), (0.0, 0.0, 0.0), 10.0, 0.0),
        ((3.0, 4.0, 0.0), (0.0, 0.0, 0.0), 5.0, 0.0),
        ((0.0, 0.0, 0.0), (0.0, 0.0, 7.5), 0.0, 7.5),
        ((0.0, 0.0, 0.0), (20.0, 0.0, 0.0), 0.0, 20.0),
    ],
)
def test_what_if_pose_errors_are_the_dialled_error(
    data: InspectorData, t_mm: tuple, r_deg: tuple, te_mm: float, re_deg: float
) -> None:
    sel = Selection(image=data.images[3], estimator=WHAT_IF, what_if_t_mm=t_mm, what_if_r_deg=r_deg)
    r = resolve(data, sel)
    # the error is in the object frame: |t| is preserved by the GT rotation, the angle too (up
    # to the orthonormality of BOP's 7-digit rotations)
    assert r.errors.te_mm == pytest.approx(te_mm, rel=tol.rotation_orthonormal, abs=1e-9)
    assert r.errors.re_deg == pytest.approx(re_deg, abs=0.05)
    E = make_transform(euler_xyz_deg_to_matrix(*r_deg), np.array(t_mm) / 1e3)
    np.testing.assert_allclose(r.T_c2o_est, r.instance.T_c2o_gt @ E, atol=1e-12)
    if te_mm == 0 and re_deg == 0:
        assert r.errors.add_mm == pytest.approx(0.0, abs=1e-9)
    elif re_deg == 0:
        # pure translation: ADD = |t|
        assert r.errors.add_mm == pytest.approx(te_mm, rel=tol.rotation_orthonormal)


def test_what_if_helper_and_pose_chain_are_exact() -> None:
    T_c2o = make_transform(euler_xyz_deg_to_matrix(10, 20, 30), [0.1, -0.2, 0.7])
    T = what_if_T_c2o(T_c2o, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0))
    np.testing.assert_allclose(T[:3, 3] - T_c2o[:3, 3], T_c2o[:3, :3] @ [0.001, 0.002, 0.003])
    T_w2c = make_transform(euler_xyz_deg_to_matrix(-100, 5, 0), [0.3, 0.1, 0.5])
    T_o2g = make_transform(euler_xyz_deg_to_matrix(0, 90, 0), [0, 0, 0.05])
    p = scene_poses(T_w2c, T_c2o, T, T_o2g)
    np.testing.assert_allclose(p.T_w2g_est, T_w2c @ T @ T_o2g)
    np.testing.assert_allclose(p.T_w2g_gt, T_w2c @ T_c2o @ T_o2g)


def test_frustum_from_intrinsics() -> None:
    K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])
    fov, aspect = frustum_fov_aspect(K)
    assert fov == pytest.approx(2 * np.arctan(240 / 500))
    assert aspect == pytest.approx(640 / 480)


def test_grasp_glyph_unit_width() -> None:
    v, f = grasp_glyph()
    assert v.dtype == np.float32 and f.dtype == np.uint32
    # fingers at x = +-0.5 (+- half their 0.04 thickness): scaled by the width per instance
    assert v[:, 0].max() == pytest.approx(0.52, abs=1e-6)
    assert v[:, 0].min() == pytest.approx(-0.52, abs=1e-6)
    assert v[:, 2].max() == pytest.approx(0.0, abs=1e-7)  # nothing beyond the TCP


def test_grasp_filters() -> None:
    o = GraspOutcomes(
        gt={0: "success", 1: "success", 2: "slipped", 3: "success"},
        est={0: "success", 1: "collision", 3: "slipped"},
    )
    assert filter_grasps(5, o, "all").tolist() == [0, 1, 2, 3, 4]
    assert filter_grasps(5, o, "success").tolist() == [0]
    assert filter_grasps(5, o, "collision").tolist() == [1]
    assert filter_grasps(5, o, "untested").tolist() == [2, 4]
    assert filter_grasps(5, o, "gt success -> est fail").tolist() == [1, 3]
    assert filter_grasps(5, o, "gt success -> est success").tolist() == [0]
    assert filter_grasps(5, o, "gt fail").tolist() == [2]
    assert set(FILTERS) >= {"all", "untested", "gt fail"}
    with pytest.raises(ValueError, match="grasp filter"):
        filter_grasps(5, o, "bogus")


def test_display_decimation_keeps_the_shape(data: InspectorData) -> None:
    full = data.gt_mesh(2)
    small = decimate_for_display(full, 2000)
    assert len(small.faces) <= 2200 < len(full.faces)
    np.testing.assert_allclose(small.bounds, full.bounds, atol=3e-3)


def test_not_a_bop_folder_is_reported_not_raised(tmp_path: Path) -> None:
    (tmp_path / "some_file.txt").write_text("hello")
    d = InspectorData(tmp_path)
    assert d.images == []
    assert any("models_info.json" in p for p in d.problems)
    r = resolve(d, Selection(image=None))
    assert r.instance is None and r.problems


def test_broken_csv_lines_are_skipped_and_listed(tmp_path: Path, ycbv_dir: Path) -> None:
    lines = GDRNPP.read_text().splitlines()
    bad = tmp_path / "broken_ycbv-test.csv"
    bad.write_text("\n".join([lines[0], *lines[1:6], "48,1,2,0.9,not numbers,1 2 3,0.1", ""]))
    d = InspectorData(ycbv_dir, results=[bad, tmp_path / "missing_ycbv-test.csv"])
    assert d.source("broken", "gt->gt").n_rows == 5
    assert any("line 7" in p for p in d.problems), d.problems
    assert any("missing_ycbv-test.csv" in p and "not found" in p for p in d.problems)


def test_missing_gripper_model_is_a_selection_problem(tmp_path: Path, ycbv_dir: Path) -> None:
    grippers = tmp_path / "grippers"
    grippers.mkdir()
    d = InspectorData(ycbv_dir, results=[GDRNPP], grippers_dir=grippers)
    r = resolve(d, Selection(image=d.images[0], estimator="gdrnppso", gripper="franka"))
    assert r.instance is not None and r.errors is not None  # the rest stays usable
    assert r.grasps is None
    assert any("franka" in p and "model.urdf" in p for p in r.problems), r.problems


def test_missing_model_mesh_is_reported(tmp_path: Path, ycbv_dir: Path) -> None:
    root = tmp_path / "ycbv"
    shutil.copytree(ycbv_dir, root)
    (root / "models" / "obj_000001.ply").unlink()
    d = InspectorData(root, results=[GDRNPP])
    problems, usable = [], 0
    for img in d.images:
        r = resolve(d, Selection(image=img, estimator="gdrnppso"))
        problems += r.problems
        usable += r.instance is not None and r.errors is not None
    # images with object 1 say which file is missing; the others stay usable
    assert any("obj_000001" in p for p in problems), problems
    assert 0 < usable < len(d.images)


def test_overlay_distance_colouring_is_the_surface_distance() -> None:
    import trimesh

    from app.view.overlay import (
        colour_scale_mm,
        distance_coloured,
        overlay_summary,
    )
    from graspbench_core.surface_distance import nearest_sample_distance_m, surface_to_surface_mm

    gt = trimesh.creation.icosphere(subdivisions=4, radius=0.05)
    recon = trimesh.creation.icosphere(subdivisions=3, radius=0.052)
    d = nearest_sample_distance_m(recon.vertices, gt)
    np.testing.assert_allclose(d, 0.002, atol=3e-4)  # 2 mm, within the sample spacing
    coloured = distance_coloured(recon, d * 1e3, 4.0)
    c = np.asarray(coloured.visual.vertex_colors)
    assert len(c) == len(recon.vertices)
    np.testing.assert_allclose(c[:, 0], 255 * 0.5, atol=255 * 0.08)  # halfway to red
    area = surface_to_surface_mm(recon, gt)  # over the surface: 2 mm everywhere too
    np.testing.assert_allclose(area, 2.0, atol=0.35)
    auto = colour_scale_mm(area)  # the 95th percentile: a sphere 2 mm off is red at ~2 mm
    assert 1.7 < auto < 2.4 and colour_scale_mm(area, 5.0) == 5.0
    text = overlay_summary(area, auto, auto=True)
    import re

    median = float(re.search(r"median (\d+\.\d+) mm", text)[1])
    assert median == pytest.approx(2.0, abs=0.2) and "95th percentile" in text


def test_the_selection_model_reads_the_store_without_a_gui(tmp_path) -> None:
    """SelectionModel on a real store: the selected instance's S_est is the store's, its
    outcomes are the store's rows, a click stays in the page and never enters S_est, and an
    empty filter says why."""
    from app.model.data import InspectorData
    from app.model.selection_model import SelectionModel
    from app.model.state import Selection, resolve
    from graspbench_core.config import load_config
    from graspbench_core.metrics import s_est_table
    from graspbench_core.runner import run_experiment
    from graspbench_core.store import ResultsStore

    from .conftest import experiment_toml

    path = experiment_toml(tmp_path / "e.toml", store=tmp_path / "store", objects=(6,))
    cfg = load_config(path)
    run_experiment(cfg, executor="serial")
    rows = ResultsStore.open(cfg.store, read_only=True).read(categorical=False)
    d = InspectorData.from_config(cfg, store=cfg.store)
    table = s_est_table(rows)
    known = table[np.isfinite(table["s_est"].astype(float))].iloc[0]
    image = (int(known.scene_id), int(known.im_id))
    inst = next(k for k, i in enumerate(d.image_instances(*image)) if i.inst == int(known.inst))
    r = resolve(d, Selection(image=image, inst=inst, gripper="franka", estimator="gdrnppso"))
    model = SelectionModel(d)
    assert model.s_est(r) == pytest.approx(float(known.s_est))
    o = model.outcomes_for(r)
    est = rows[
        (rows["stage"] == "est") & (rows["task_id"] == model.instance_rows(r)["task_id"].iloc[0])
    ]
    assert o.est == dict(zip(est["grasp_id"].astype(int), est["outcome"].astype(str), strict=True))
    grasp = next(iter(o.est))
    flipped = "collision" if o.est[grasp] != "collision" else "success"
    r2 = resolve(d, r.selection.with_(grasp=grasp))
    model.record_click(r2, flipped)
    assert model.outcomes_for(r2).est[grasp] == flipped  # the page shows its click
    assert model.stored_outcome(r2) == est.set_index("grasp_id").loc[grasp, "outcome"]
    assert model.s_est(r2) == pytest.approx(float(known.s_est))  # never in S_est
    hint = model.empty_filter_hint(r2, o, computing="step 3 of 4")
    assert "computed in the background (step 3 of 4)" in hint
    assert "no outcomes known yet" in model.empty_filter_hint(r2, type(o)())


def test_the_first_view_prefers_the_experiments_grippers() -> None:
    """A gripper outside the experiment, evaluated by hand on one selection (its charts would
    hold that one point), does not become the first view even with more failures to show."""
    from types import SimpleNamespace

    from app.model.first_view import interesting_selection

    def est_rows(gripper: str, outcomes: list[str]) -> pd.DataFrame:
        return pd.DataFrame(
            {
                "stage": "est",
                "outcome": outcomes,
                "scene_id": 48,
                "im_id": 1,
                "inst": 0,
                "gripper": gripper,
                "estimator": "gdrnpp",
                "mesh_source": "gt",
                "est_mesh": "gt",
            }
        )

    rows = pd.concat(
        [
            est_rows("franka", ["success", "collision", "success"]),  # 1 of 3 fails
            est_rows("robotiq_3f", ["slipped", "collision", "no_contact", "success"]),  # 3 of 4
        ]
    )
    data = SimpleNamespace(
        images=[(48, 1)],
        estimators=["gdrnpp"],
        conditions=lambda estimator: ["gt->gt"],
        experiment=SimpleNamespace(grippers=("franka", "robotiq_2f_85")),
    )
    found = interesting_selection(data, rows)  # type: ignore[arg-type]
    assert found is not None and found.selection.gripper == "franka"
    assert (found.n_gt_success, found.n_est_fail) == (3, 1)
    data.experiment = None  # no experiment: every gripper alike, the most failures first
    found = interesting_selection(data, rows)  # type: ignore[arg-type]
    assert found is not None and found.selection.gripper == "robotiq_3f"
