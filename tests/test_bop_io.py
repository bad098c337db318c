"""BOP file formats: round trips, the real files, and every kind of bad input named in the issue."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh

from graspbench_core import transforms as tf
from graspbench_core.bop import (
    BopDataset,
    CameraEntry,
    Estimate,
    GtEntry,
    GtInfoEntry,
    check_dataset,
    match_estimates,
    parse_results_name,
    read_models_info,
    read_results,
    read_scene_camera,
    read_scene_gt,
    read_scene_gt_info,
    write_models_info,
    write_results,
    write_scene_camera,
    write_scene_gt,
    write_scene_gt_info,
)
from graspbench_core.bop.results import read_results_lenient, resolve_duplicates
from graspbench_core.meshes import load_object_mesh

HEADER = "scene_id,im_id,obj_id,score,R,t,time\n"
R_ID = "1 0 0 0 1 0 0 0 1"


def _pose(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    R = tf.rotation_about_axis(rng.normal(size=3), rng.uniform(-3, 3))
    return tf.make_transform(R, rng.normal(size=3) * 0.3 + [0, 0, 1])


def _write(tmp_path: Path, text: str, name: str = "m_ycbv-test.csv") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


# ---------------------------------------------------------------- round trips


def test_scene_camera_round_trip_and_world_convention(tmp_path: Path) -> None:
    K = np.array([[1066.778, 0, 312.9869], [0, 1067.487, 241.3109], [0, 0, 1]])
    T_w2c = _pose(1)
    write_scene_camera(tmp_path / "c.json", {3: CameraEntry(K, 0.1, T_w2c), 1: CameraEntry(K, 1.0)})
    back = read_scene_camera(tmp_path / "c.json")
    assert list(back) == [1, 3]
    np.testing.assert_allclose(back[3].K, K)
    np.testing.assert_allclose(back[3].T_w2c, T_w2c, atol=1e-12)
    assert back[1].T_w2c is None
    # The file stores BOP's world->camera map: p_c = R_w2c p_w + t_w2c (in mm).
    raw = json.loads((tmp_path / "c.json").read_text())["3"]
    R_file = np.array(raw["cam_R_w2c"]).reshape(3, 3)
    t_file_m = np.array(raw["cam_t_w2c"]) / 1000.0
    p_w = np.array([0.1, 0.2, 0.3])
    p_c = tf.invert(T_w2c)[:3, :3] @ p_w + tf.invert(T_w2c)[:3, 3]
    np.testing.assert_allclose(R_file @ p_w + t_file_m, p_c, atol=1e-12)


def test_scene_gt_and_gt_info_round_trip(tmp_path: Path) -> None:
    gt = {5: [GtEntry(2, _pose(2)), GtEntry(14, _pose(3))]}
    write_scene_gt(tmp_path / "gt.json", gt)
    back = read_scene_gt(tmp_path / "gt.json")
    assert [e.obj_id for e in back[5]] == [2, 14]
    np.testing.assert_allclose(back[5][1].T_c2o, gt[5][1].T_c2o, atol=1e-12)
    raw = json.loads((tmp_path / "gt.json").read_text())
    np.testing.assert_allclose(raw["5"][0]["cam_t_m2c"], gt[5][0].T_c2o[:3, 3] * 1000)
    info = {5: [GtInfoEntry((1, 2, 3, 4), (1, 2, 3, 3), 100, 90, 80, 0.8)]}
    write_scene_gt_info(tmp_path / "info.json", info)
    assert read_scene_gt_info(tmp_path / "info.json") == info


def test_models_info_round_trip_and_real_file(ycbv_dir: Path, tmp_path: Path) -> None:
    infos = read_models_info(ycbv_dir / "models" / "models_info.json")
    assert sorted(infos) == list(range(1, 22))
    assert infos[2].diameter_mm == pytest.approx(269.573)
    assert not infos[2].is_symmetric
    assert len(infos[16].symmetries_discrete) == 7
    np.testing.assert_allclose(infos[13].symmetries_continuous[0].axis, [0, 0, 1])
    assert infos[1].symmetries_discrete.shape == (1, 4, 4)
    write_models_info(tmp_path / "mi.json", infos)
    back = read_models_info(tmp_path / "mi.json")
    for k in infos:
        assert back[k].diameter_m == pytest.approx(infos[k].diameter_m)
        np.testing.assert_allclose(back[k].symmetries_discrete, infos[k].symmetries_discrete)
        np.testing.assert_allclose(back[k].size_m, infos[k].size_m)


def test_results_round_trip_is_lossless(tmp_path: Path) -> None:
    ests = [Estimate(48, 1, 2, 0.9, _pose(4), 0.5), Estimate(49, 7, 21, 0.1, _pose(5), -1.0)]
    p = tmp_path / "acc-gt_ycbv-test.csv"
    write_results(p, ests)
    back = read_results(p)
    assert [(e.scene_id, e.im_id, e.obj_id, e.score, e.time_s) for e in back] == [
        (48, 1, 2, 0.9, 0.5),
        (49, 7, 21, 0.1, -1.0),
    ]
    np.testing.assert_allclose(back[1].T_c2o, ests[1].T_c2o, atol=1e-15)
    assert [e.line for e in back] == [2, 3]


def test_results_name_schema() -> None:
    assert parse_results_name("gdrnppso_ycbv-test.csv") == ("gdrnppso", "ycbv", "test")
    assert (
        parse_results_name("foundationpose-nerfacto_ycbv-test.csv")[0] == "foundationpose-nerfacto"
    )
    assert parse_results_name("a_b_tless-test_primesense.csv") == (
        "a_b",
        "tless",
        "test_primesense",
    )
    with pytest.raises(ValueError, match=r"\{method\}_\{dataset\}-\{split\}"):
        parse_results_name("results.csv")


def test_zero_padded_ids_and_duplicates_by_score(tmp_path: Path) -> None:
    p = _write(
        tmp_path,
        HEADER
        + f"000048,000001,2,0.5,{R_ID},1 2 603,0.1\n"
        + f"48,1,2,0.9,{R_ID},4 5 606,0.1\n"
        + f"48,1,2,0.7,{R_ID},7 8 609,0.1\n",
    )
    ests = read_results(p)
    assert [e.scene_id for e in ests] == [48, 48, 48]
    kept = resolve_duplicates(ests)
    assert len(kept) == 1 and kept[0].score == 0.9
    np.testing.assert_allclose(kept[0].T_c2o[:3, 3], [0.004, 0.005, 0.606])
    two = resolve_duplicates(ests, {(48, 1, 2): 2})
    assert [e.score for e in two] == [0.9, 0.7]


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("line", "message"),
    [
        (f"48,1,2,0.9,{R_ID},1 2 3", "line 2: expected 7 comma-separated fields"),
        (
            "48,1,2,0.9,1 0 0 0 1 0 0 0,1 2 3,0.1",
            "line 2: R must have 9 space-separated numbers, got 8",
        ),
        (f"48,1,2,0.9,{R_ID},1 nan 3,0.1", "line 2: t contains NaN or inf"),
        ("48,1,2,0.9,1 0 0 0 1 0 0 0 inf,1 2 3,0.1", "line 2: R contains NaN or inf"),
        ("48,1,2,0.9,1 0 0 0 2 0 0 0 1,1 2 3,0.1", "line 2: R: rotation is not orthonormal"),
        (f"48,1,2,nan,{R_ID},1 2 3,0.1", "line 2: score must be finite"),
        (f"x,1,2,0.9,{R_ID},1 2 3,0.1", "line 2: scene_id must be an integer id"),
    ],
)
def test_bad_results_lines_name_file_and_line(tmp_path: Path, line: str, message: str) -> None:
    p = _write(tmp_path, HEADER + line + "\n")
    with pytest.raises(ValueError, match=message) as info:
        read_results(p)
    assert str(p) in str(info.value)


def test_non_orthonormal_R_is_fixed_only_when_asked(tmp_path: Path) -> None:
    R = tf.rotation_about_axis([1, 2, 3], 0.5)
    skewed = " ".join(repr(float(x)) for x in (R * 1.02).reshape(9))
    p = _write(tmp_path, HEADER + f"48,1,2,0.9,{skewed},1 2 603,0.1\n")
    with pytest.raises(ValueError, match="not orthonormal"):
        read_results(p)
    (fixed,) = read_results(p, orthonormalize=True)
    np.testing.assert_allclose(fixed.T_c2o[:3, :3], R, atol=1e-12)


def test_bad_results_header_and_lenient_reading(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="line 1: expected the header"):
        read_results(_write(tmp_path, "a,b,c\n"))
    p = _write(tmp_path, HEADER + f"48,1,2,0.9,{R_ID},1 2 603,0.1\n48,1,3,0.9,{R_ID},1 2\n")
    good, problems = read_results_lenient(p)
    assert len(good) == 1 and good[0].obj_id == 2
    assert len(problems) == 1 and "line 3" in problems[0]
    with pytest.raises(FileNotFoundError, match="results file not found"):
        read_results(tmp_path / "missing_ycbv-test.csv")


def test_malformed_json_names_file_and_line(tmp_path: Path) -> None:
    p = tmp_path / "scene_gt.json"
    p.write_text('{\n  "1": [\n    {"obj_id": 1,\n  ]\n}\n')
    with pytest.raises(ValueError, match=r"scene_gt.json: malformed JSON at line 4"):
        read_scene_gt(p)


def test_bad_json_fields_name_the_key(tmp_path: Path) -> None:
    p = tmp_path / "scene_gt.json"
    p.write_text(
        json.dumps(
            {"1": [{"obj_id": 1, "cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0], "cam_t_m2c": [0, 0, 1]}]}
        )
    )
    with pytest.raises(ValueError, match="image 1 instance 0 R: expected 9 numbers, got 8"):
        read_scene_gt(p)
    p.write_text(json.dumps({"1": [{"obj_id": 1, "cam_t_m2c": [0, 0, 1]}]}))
    with pytest.raises(ValueError, match="missing key 'cam_R_m2c'"):
        read_scene_gt(p)
    c = tmp_path / "scene_camera.json"
    c.write_text(
        json.dumps(
            {"1": {"cam_K": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_R_w2c": [1, 0, 0, 0, 1, 0, 0, 0, 1]}}
        )
    )
    with pytest.raises(ValueError, match="cam_R_w2c and cam_t_w2c must be given together"):
        read_scene_camera(c)
    m = tmp_path / "models_info.json"
    m.write_text(json.dumps({"1": {"diameter": -3}}))
    with pytest.raises(ValueError, match="object 1 diameter: expected a positive number"):
        read_models_info(m)


def _mini_dataset(ycbv_dir: Path, tmp_path: Path, obj_ids=(2, 14)) -> Path:
    """A BOP folder with real models (symlinked, not copied) and one hand-written scene."""
    root = tmp_path / "ds"
    (root / "models").mkdir(parents=True)
    info = json.loads((ycbv_dir / "models" / "models_info.json").read_text())
    (root / "models" / "models_info.json").write_text(
        json.dumps({str(k): info[str(k)] for k in obj_ids})
    )
    for k in obj_ids:
        (root / "models" / f"obj_{k:06d}.ply").symlink_to(ycbv_dir / "models" / f"obj_{k:06d}.ply")
    scene = root / "test" / "000001"
    scene.mkdir(parents=True)
    shutil.copy(ycbv_dir / "test" / "000048" / "scene_camera.json", scene / "scene_camera.json")
    gt = {1: [GtEntry(k, tf.make_transform(t=[0.1 * i, 0, 0.8])) for i, k in enumerate(obj_ids)]}
    write_scene_gt(scene / "scene_gt.json", gt)
    return root


def test_missing_model_file_lists_existing_ids(ycbv_dir: Path, tmp_path: Path) -> None:
    root = _mini_dataset(ycbv_dir, tmp_path)
    (root / "models" / "obj_000014.ply").unlink()
    ds = BopDataset(root)
    with pytest.raises(
        FileNotFoundError, match=r"obj_000014.ply or .obj; model files exist for ids \[2\]"
    ):
        ds.mesh(14)


def test_models_info_without_the_id(ycbv_dir: Path, tmp_path: Path) -> None:
    root = _mini_dataset(ycbv_dir, tmp_path)
    write_scene_gt(root / "test" / "000001" / "scene_gt.json", {1: [GtEntry(5, np.eye(4))]})
    with pytest.raises(
        ValueError, match=r"models_info.json: no entry for object 5 \(has \[2, 14\]\)"
    ):
        BopDataset(root).instances()


def test_not_a_bop_folder(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="not a BOP dataset folder"):
        BopDataset(tmp_path)
    with pytest.raises(FileNotFoundError):
        BopDataset(tmp_path / "nope")


def test_mesh_in_metres_where_mm_expected(ycbv_dir: Path, tmp_path: Path) -> None:
    mesh = trimesh.load(ycbv_dir / "models" / "obj_000002.ply", force="mesh")
    mesh.apply_scale(0.001)
    p = tmp_path / "obj_000002.ply"
    mesh.export(p)
    with pytest.raises(ValueError, match="looks like the file is in metres where millimetres"):
        load_object_mesh(p, expected_diameter_mm=269.573)
    m = load_object_mesh(p, file_units="m", expected_diameter_mm=269.573)
    assert m.extents.max() == pytest.approx(0.213486, rel=1e-3)


# ---------------------------------------------------------------- the real slice


def test_real_dataset_instances_and_matching(
    ycbv_dir: Path, shared_data: Path, ycbv_instances
) -> None:
    instances = ycbv_instances
    targets = json.loads((ycbv_dir / "test_targets_slice.json").read_text())
    assert len(instances) == sum(t["inst_count"] for t in targets) == 55
    assert {(i.scene_id, i.im_id, i.obj_id) for i in instances} == {
        (t["scene_id"], t["im_id"], t["obj_id"]) for t in targets
    }
    first = instances[0]
    assert (first.scene_id, first.im_id, first.obj_id) == (48, 1, 1)
    # scene_gt.json: cam_t_m2c of the first instance, in mm, becomes metres.
    raw = json.loads((ycbv_dir / "test" / "000048" / "scene_gt.json").read_text())["1"][0]
    np.testing.assert_allclose(first.T_c2o_gt[:3, 3] * 1000, raw["cam_t_m2c"])
    assert first.K[0, 0] == pytest.approx(1066.778)
    assert not first.world_from_file

    ests = read_results(shared_data / "pose_results" / "gdrnppso_ycbv-test.csv")
    assert len(ests) == 4109
    matches = match_estimates(instances, ests)
    assert len(matches) == 55 and all(m.matched for m in matches)
    for m in matches:
        assert m.estimate.key_tuple == m.instance.key
    # ZS6D ids are zero-padded strings in the file.
    zs = read_results(shared_data / "pose_results" / "zs6d_ycbv-test.csv")
    assert zs[0].scene_id == 56 and zs[0].im_id == 1


def test_instances_of_some_objects(ycbv_dir: Path, ycbv_instances) -> None:
    """Filtering by object gives the same instances, world frames included, as the full list."""
    from graspbench_core.bop import BopDataset

    fresh = BopDataset(ycbv_dir, split="test")
    some = fresh.instances(obj_ids=[2, 14])
    expected = [i for i in ycbv_instances if i.obj_id in (2, 14)]
    assert len(some) == len(expected) >= 2
    for a, b in zip(some, expected, strict=True):
        assert a.key == b.key and a.inst == b.inst
        np.testing.assert_allclose(a.T_w2c, b.T_w2c, atol=1e-12)
    assert fresh.instances(obj_ids=[]) == []


def test_unmatched_instances_are_reported_missed(shared_data: Path, ycbv_instances) -> None:
    instances = ycbv_instances
    ests = [
        e
        for e in read_results(shared_data / "pose_results" / "gdrnppso_ycbv-test.csv")
        if e.obj_id != 1
    ]
    matches = match_estimates(instances, ests)
    assert len(matches) == 55
    missed = [m for m in matches if not m.matched]
    assert missed and all(m.instance.obj_id == 1 for m in missed)
    assert len(missed) == sum(i.obj_id == 1 for i in instances)


def test_multiple_instances_matched_by_nearest_translation(ycbv_dir: Path, tmp_path: Path) -> None:
    root = _mini_dataset(ycbv_dir, tmp_path, obj_ids=(2,))
    gt = {
        1: [
            GtEntry(2, tf.make_transform(t=[0.0, 0, 0.8])),
            GtEntry(2, tf.make_transform(t=[0.3, 0, 0.8])),
        ]
    }
    write_scene_gt(root / "test" / "000001" / "scene_gt.json", gt)
    instances = BopDataset(root).instances()
    # The higher-scored estimate lies near the second instance.
    ests = [
        Estimate(1, 1, 2, 0.9, tf.make_transform(t=[0.29, 0, 0.8]), 0.0),
        Estimate(1, 1, 2, 0.5, tf.make_transform(t=[0.02, 0, 0.8]), 0.0),
        Estimate(1, 1, 2, 0.1, tf.make_transform(t=[0.0, 0, 0.8]), 0.0),  # third: dropped
    ]
    matches = match_estimates(instances, ests)
    assert [m.estimate.score for m in matches] == [0.5, 0.9]


def test_derived_world_is_a_support_plane(ycbv_dir: Path, ycbv_dataset, ycbv_instances) -> None:
    ds, instances = ycbv_dataset, ycbv_instances
    by_image: dict[tuple[int, int], list] = {}
    for inst in instances:
        by_image.setdefault((inst.scene_id, inst.im_id), []).append(inst)
    touching_total = 0
    for group in by_image.values():
        T_w2c = group[0].T_w2c
        tf.check_transform(T_w2c)
        lows = []
        for inst in group:
            np.testing.assert_array_equal(inst.T_w2c, T_w2c)
            T_w2o = T_w2c @ inst.T_c2o_gt
            pts_w = ds.model_points(inst.obj_id) @ T_w2o[:3, :3].T + T_w2o[:3, 3]
            lows.append(pts_w[:, 2].min())
        lows = np.array(lows)
        assert lows.min() == pytest.approx(0.0, abs=1e-4)  # plane touches the lowest object
        assert lows.min() > -1e-4  # nothing below the table
        touching_total += int(np.sum(lows < 0.010))
        # The camera is above the table, looking down at it.
        assert T_w2c[2, 3] > 0.1
        assert T_w2c[:3, 2] @ [0, 0, -1] > 0.2
    # Most objects rest on the derived plane (some YCB-V objects are stacked).
    assert touching_total >= 0.85 * len(instances)
    # Deterministic: a fresh dataset object derives the same frames.
    again = BopDataset(ycbv_dir).instances(scene_ids=[48, 49])
    for a, b in zip(instances[: len(again)], again, strict=True):
        np.testing.assert_array_equal(a.T_w2c, b.T_w2c)


# ---------------------------------------------------------- writers check, whole-dataset check


def test_writers_refuse_what_the_readers_would_refuse(tmp_path: Path) -> None:
    """A writer checks its data with the reader's checks first and writes nothing when bad."""
    K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
    T_nan, T_shear = np.eye(4), np.eye(4)
    T_nan[0, 3] = np.nan
    T_shear[0, 1] = 0.2
    cases = [
        (write_scene_gt, {1: [GtEntry(1, T_nan)]}, r"image 1 instance 0 t: contains NaN"),
        (write_scene_gt, {1: [GtEntry(1, T_shear)]}, r"image 1 instance 0 R: rotation is not"),
        (
            write_scene_gt,
            {1: [GtEntry(0, np.eye(4))]},
            r"image 1 instance 0 obj_id: expected a positive integer",
        ),
        (write_scene_camera, {2: CameraEntry(K, 1.0, T_shear)}, r"image 2 cam_\*_w2c R"),
        (write_scene_camera, {2: CameraEntry(K * np.nan, 1.0)}, r"image 2 cam_K: contains NaN"),
        (
            write_scene_gt_info,
            {1: [GtInfoEntry((0, 0, 1, 1), (0, 0, 1, 1), 1, 1, 1, 1.5)]},
            r"image 1 instance 0 visib_fract: expected a value in \[0, 1\]",
        ),
    ]
    for i, (writer, data, message) in enumerate(cases):
        path = tmp_path / f"f{i}.json"
        with pytest.raises(ValueError, match=rf"f{i}.json \(writing\) {message}"):
            writer(path, data)
        assert not path.exists()
    bad = [Estimate(48, 1, 2, 0.9, T_shear, 0.1), Estimate(48, 1, 2, float("inf"), np.eye(4), 0.1)]
    for i, e in enumerate(bad):
        path = tmp_path / f"m{i}_ycbv-test.csv"
        with pytest.raises(ValueError, match=r"\(writing\) estimate 0: (R: rotation|score must)"):
            write_results(path, [e])
        assert not path.exists()


def test_results_header_is_optional_as_in_bop(tmp_path: Path) -> None:
    row = f"48,1,2,0.9,{R_ID},1 2 603,0.1\n"
    with_header = read_results(_write(tmp_path, HEADER + row, "a_ycbv-test.csv"))
    without = read_results(_write(tmp_path, row, "b_ycbv-test.csv"))
    assert [e.key_tuple for e in without] == [e.key_tuple for e in with_header] == [(48, 1, 2)]
    assert without[0].line == 1 and with_header[0].line == 2
    p = tmp_path / "c_ycbv-test.csv"
    p.write_bytes(b"scene_id,im_id\xff\n")
    with pytest.raises(ValueError, match=r"c_ycbv-test.csv: not UTF-8 text"):
        read_results(p)


def test_real_scene_gt_info_is_parallel_to_scene_gt(ycbv_dir: Path) -> None:
    for scene in sorted((ycbv_dir / "test").iterdir()):
        gt, info = (
            read_scene_gt(scene / "scene_gt.json"),
            read_scene_gt_info(scene / "scene_gt_info.json"),
        )
        assert sorted(gt) == sorted(info)
        for im_id, entries in gt.items():
            assert len(info[im_id]) == len(entries)
            for e in info[im_id]:
                assert 0.0 <= e.visib_fract <= 1.0 and e.px_count_visib <= e.px_count_all
                assert e.bbox_obj[2] > 0 and e.bbox_obj[3] > 0


def test_check_dataset_on_the_real_slice(ycbv_dir: Path, shared_data: Path) -> None:
    results = sorted((shared_data / "pose_results").glob("*.csv"))
    report = check_dataset(ycbv_dir, results=results)
    assert report.ok, report.problems
    assert (report.n_objects, report.n_scenes, report.n_instances) == (21, 12, 55)
    assert report.n_estimates == sum(len(read_results(p)) for p in results)


def test_check_dataset_lists_every_problem(ycbv_dir: Path, tmp_path: Path) -> None:
    root = _mini_dataset(ycbv_dir, tmp_path)
    scene = root / "test" / "000001"
    T = tf.make_transform(t=[0.0, 0.0, 0.6])  # 600 mm in front of the camera
    gt = {1: [GtEntry(2, T), GtEntry(5, T)], 99: [GtEntry(14, T)]}
    write_scene_gt(scene / "scene_gt.json", gt)
    write_scene_gt_info(
        scene / "scene_gt_info.json", {1: [GtInfoEntry((0, 0, 1, 1), (0, 0, 1, 1), 1, 1, 1, 1.0)]}
    )
    (scene.parent / "000002").mkdir()
    (scene.parent / "000002" / "scene_camera.json").write_text("{")
    (root / "models" / "obj_000014.ply").unlink()
    bad_csv = _write(tmp_path, HEADER + f"48,1,2,0.9,{R_ID},1 2,0.1\n", "m_ycbv-train.csv")
    report = check_dataset(root, results=[bad_csv, tmp_path / "results.csv"])
    text = "\n".join(report.problems)
    assert not report.ok and len(report.problems) == 9, text
    for fragment in (
        "no model file obj_000014.ply",
        "image 1 instance 1: object id 5 has no models_info entry (has [2, 14])",
        "scene_camera.json: no entry for image 99",
        "scene_gt_info.json image 1: 1 entries, but scene_gt.json has 2 instances",
        "scene_gt_info.json image 99: 0 entries",
        "000002/scene_camera.json: malformed JSON",
        "m_ycbv-train.csv: results of split 'train', not 'test'",
        "m_ycbv-train.csv line 2: t must have 3 space-separated numbers, got 2",
        "results.csv: results file name must follow",
    ):
        assert fragment in text, (fragment, text)


def test_cli_data_check_and_output_folder_errors(
    ycbv_dir: Path, shared_data: Path, tmp_path: Path, capsys
) -> None:
    from graspbench_core.cli import main

    assert main(["data", "check", str(ycbv_dir), "--no-meshes"]) == 0
    assert capsys.readouterr().out.rstrip().endswith("OK")
    root = _mini_dataset(ycbv_dir, tmp_path)
    (root / "models" / "obj_000014.ply").unlink()
    assert main(["data", "check", str(root)]) == 1
    out = capsys.readouterr().out
    assert "problem: " in out and "obj_000014.ply" in out and out.rstrip().endswith("1 problem(s)")
    res = shared_data / "pose_results" / "gdrnppso_ycbv-test.csv"
    (tmp_path / "out.csv").mkdir()  # --out is a folder: one clear line, no traceback
    argv = ["pose-errors", "--dataset", str(ycbv_dir), "--results", str(res)]
    assert main([*argv, "--out", str(tmp_path / "out.csv")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("graspbench pose-errors: error:") and "out.csv" in err
    assert "Traceback" not in err


# ------------------------------------------------- units and rotations


def _in_metres(src: Path, dst: Path) -> Path:
    """The real results CSV with every ``t`` divided by 1000 (a unit mistake)."""
    lines = src.read_text().splitlines()
    out = [lines[0]]
    for line in lines[1:]:
        f = line.split(",")
        f[5] = " ".join(repr(float(x) / 1000.0) for x in f[5].split())
        out.append(",".join(f))
    dst.write_text("\n".join(out) + "\n")
    return dst


def test_results_in_metres_are_refused_with_the_fix(
    ycbv_dir: Path, shared_data: Path, tmp_path: Path, capsys
) -> None:
    from graspbench_core.cli import main

    real = shared_data / "pose_results" / "gdrnppso_ycbv-test.csv"
    metres = _in_metres(real, tmp_path / "gdrnppso_ycbv-test.csv")
    with pytest.raises(ValueError, match=r"t looks like metres: multiply by 1000") as err:
        read_results(metres)
    assert str(err.value).startswith(f"{metres}: median distance of t from the camera is 0.")
    report = check_dataset(ycbv_dir, results=[metres], meshes=False)
    assert [p for p in report.problems if "multiply by 1000" in p and str(metres) in p]
    argv = ["pose-errors", "--dataset", str(ycbv_dir), "--results", str(metres)]
    assert main([*argv, "--out", str(tmp_path / "errors.csv")]) == 1
    err_text = capsys.readouterr().err
    assert len(err_text.splitlines()) == 1 and "multiply by 1000" in err_text
    assert not (tmp_path / "errors.csv").exists()
    assert read_results(real)  # the real file, in mm, passes


def test_one_scene_gt_translation_in_metres_is_a_problem(ycbv_dir: Path, tmp_path: Path) -> None:
    root = _mini_dataset(ycbv_dir, tmp_path)
    scene = root / "test" / "000001"
    gt = read_scene_gt(scene / "scene_gt.json")
    gt[1][1] = GtEntry(gt[1][1].obj_id, tf.make_transform(t=[0.0001, 0.0, 0.0008]))
    write_scene_gt(scene / "scene_gt.json", gt)
    report = check_dataset(root, meshes=False)
    assert report.problems == (
        f"{scene}/scene_gt.json image 1 instance 1: cam_t_m2c t from the camera is 0.806 mm "
        f"(< 50 mm): t looks like metres: multiply by 1000 (BOP files are in millimetres)",
    )


@pytest.mark.parametrize(
    ("R", "message"),
    [
        ("0 0 0 0 0 0 0 0 0", r"line 2: R: cannot orthonormalize: R is all zero"),
        ("-1 0 0 0 1 0 0 0 1", r"line 2: R: cannot orthonormalize: R is a reflection"),
        ("1 0 0 0 1 0 0 0 2", r"line 2: R: cannot orthonormalize: R is far from a rotation"),
    ],
)
def test_orthonormalize_refuses_what_is_not_a_near_rotation(
    tmp_path: Path, R: str, message: str
) -> None:
    p = _write(tmp_path, HEADER + f"48,1,2,0.9,{R},1 2 603,0.1\n")
    with pytest.raises(ValueError, match=message) as err:
        read_results(p, orthonormalize=True)
    assert str(err.value).startswith(f"{p} line 2")
