"""The synthetic demo dataset: BOP format, real sizes, settled scenes, recon and estimate stats."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from graspbench_core.bop import (
    BopDataset,
    match_estimates,
    parse_results_name,
    read_models_info,
    read_results,
    read_scene_camera,
    read_scene_gt,
    read_scene_gt_info,
)
from graspbench_core.config import load_config
from graspbench_core.demo.generate import CONFIG_N_CANDIDATES
from graspbench_core.demo.make import CONFIG_FILE, METADATA_FILE, make_demo
from graspbench_core.demo.objects import YCBV_OBJECTS, build_proxies, build_proxy
from graspbench_core.demo.reconstructions import METHODS, PROFILES
from graspbench_core.pose_errors import te
from graspbench_core.surface_distance import chamfer_distance_mm
from graspbench_core.symmetries import symmetry_transforms
from graspbench_core.tolerances import tol
from graspbench_core.transforms import rotation_about_axis

SUBSET = (2, 4, 10, 13, 14, 17)  # box, can, banana, bowl, mug, scissors
SYM_TOL_MM = 0.3  # tessellation of the proxies (64 sections) stays well below this
NOT_SYM_MM = 1.5


@pytest.fixture(scope="session")
def demo(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("demo") / "ds"
    make_demo(root, seed=0, obj_ids=SUBSET, n_scenes=3, n_images=4)
    return root


@pytest.fixture(scope="session")
def proxies():
    return build_proxies()


def test_proxies_watertight_with_real_sizes(proxies, ycbv_dir: Path) -> None:
    real = json.loads((ycbv_dir / "models" / "models_info.json").read_text())
    assert sorted(proxies) == list(range(1, 22))
    assert [f.obj_id for f in YCBV_OBJECTS] == list(range(1, 22))
    for i, p in proxies.items():
        r = real[str(i)]
        assert p.mesh.is_watertight, p.name
        assert p.mesh.volume > 0
        assert len(p.mesh.split(only_watertight=False)) == 1, p.name  # one connected body
        size_mm = p.mesh.extents * 1000
        want = np.array([r["size_x"], r["size_y"], r["size_z"]])
        assert np.all(np.abs(size_mm / want - 1) < 0.01), (p.name, size_mm, want)
        assert abs(p.diameter_m * 1000 / r["diameter"] - 1) < 0.01, p.name
        lo, hi = p.mesh.bounds  # centred like BOP: bounding-box centre at the origin
        assert np.allclose((lo + hi) / 2, 0, atol=1e-9)


def _dev_mm(mesh: trimesh.Trimesh, R: np.ndarray) -> float:
    pts, _ = trimesh.sample.sample_surface(mesh, 300, seed=3)
    _, d, _ = trimesh.proximity.closest_point(mesh, pts @ R.T)
    return float(d.max() * 1000)


def test_declared_symmetries_are_real_and_others_are_not(proxies, tmp_path) -> None:
    from graspbench_core.bop import ModelInfo
    from graspbench_core.bop.models_info import ContinuousSymmetry

    candidates = [rotation_about_axis(a, np.pi) for a in np.eye(3)]
    candidates.append(rotation_about_axis([0, 0, 1], np.pi / 2))
    for p in proxies.values():
        for S in p.symmetries_discrete:
            assert _dev_mm(p.mesh, S[:3, :3]) < SYM_TOL_MM, p.name
        for axis in p.symmetries_continuous:
            for ang in (0.37, 1.9, 4.0):
                assert _dev_mm(p.mesh, rotation_about_axis(axis, ang)) < SYM_TOL_MM, p.name
        info = ModelInfo(
            p.obj_id,
            p.diameter_m,
            np.zeros(3),
            np.ones(3),
            p.symmetries_discrete,
            tuple(ContinuousSymmetry(np.asarray(a), np.zeros(3)) for a in p.symmetries_continuous),
        )
        group = symmetry_transforms(info, step_deg=1.0)[:, :3, :3]
        for R in candidates:
            if not np.any(np.all(np.abs(group - R) < 1e-6, axis=(1, 2))):
                assert _dev_mm(p.mesh, R) > NOT_SYM_MM, (p.name, R)


def test_bop_format_read_back(demo: Path) -> None:
    ds = BopDataset(demo, split="test")
    assert ds.obj_ids() == list(SUBSET)
    for i in SUBSET:
        mesh = ds.mesh(i)  # checks units against models_info's diameter
        assert mesh.is_watertight
    infos = read_models_info(demo / "models" / "models_info.json")
    assert infos[4].symmetries_continuous and len(infos[4].symmetries_discrete) == 1
    assert ds.scene_ids() == [1, 2, 3]
    n_inst = 0
    for sid in ds.scene_ids():
        d = ds.scene_dir(sid)
        cams, gts, infos_v = (
            read_scene_camera(d / "scene_camera.json"),
            read_scene_gt(d / "scene_gt.json"),
            read_scene_gt_info(d / "scene_gt_info.json"),
        )
        assert sorted(cams) == sorted(gts) == sorted(infos_v) == [1, 2, 3, 4]
        for im in cams:
            assert cams[im].T_w2c is not None
            assert 3 <= len(gts[im]) <= 6 and len(infos_v[im]) == len(gts[im])
            insts = ds.image_instances(sid, im)
            assert all(x.world_from_file for x in insts)
            for x in insts:  # the object is in front of the camera and projects into the image
                t = x.T_c2o_gt[:3, 3]
                u, v, w = x.K @ t
                assert w > 0.3 and 0 <= u / w < 640 and 0 <= v / w < 480
            n_inst += len(insts)
    results = sorted((demo / "results").glob("*.csv"))
    assert len(results) == 2 * (1 + len(METHODS))
    for path in results:
        _, dataset, split = parse_results_name(path)
        assert dataset == "ycbvdemo" and split == "test"
        assert len(read_results(path)) == n_inst
    meta = json.loads((demo / METADATA_FILE).read_text())
    assert meta["synthetic"] is True
    assert all(r["synthetic"] for r in meta["reconstructions"].values())
    assert all(e["synthetic"] for e in meta["estimators"].values())
    for m in METHODS:
        for i in SUBSET:
            assert (demo / "recon" / m / f"obj_{i:06d}.ply").is_file()


def test_config_loads(demo: Path) -> None:
    cfg = load_config(demo / CONFIG_FILE)
    assert cfg.objects == (4, 14)  # the demo objects present in this reduced variant
    assert {m.name for m in cfg.mesh_sources} == {"gt", "neuralangelo", "instant-ngp"}


def test_scenes_rest_on_the_table_without_interpenetration(demo: Path) -> None:
    ds = BopDataset(demo, split="test")
    meta = json.loads((demo / METADATA_FILE).read_text())
    assert all(s["max_penetration_mm"] <= 1.0 for s in meta["scenes"])
    for sid in ds.scene_ids():
        insts = ds.image_instances(sid, 1)
        posed = []
        for x in insts:
            m = ds.mesh(x.obj_id).copy()
            m.apply_transform(x.T_w2c @ x.T_c2o_gt)
            posed.append(m)
            assert -1e-3 <= m.bounds[0, 2] <= 0.05, (sid, x.obj_id, m.bounds[0, 2])
        for a in range(len(posed)):
            pts, _ = trimesh.sample.sample_surface(posed[a], 3000, seed=a)
            for b in range(len(posed)):
                if a == b:
                    continue
                inside = posed[b].contains(pts)
                if inside.any():  # only touching, never deeper than 1 mm
                    _, d, _ = trimesh.proximity.closest_point(posed[b], pts[inside])
                    assert d.max() < 1e-3


def test_settled_poses_are_at_rest_without_rolling_friction(demo: Path, proxies) -> None:
    """Re-simulated for 1 s with PyBullet's default rolling friction (0), nothing moves: the poses
    are real rest poses, not ones held up by friction torques."""
    from graspbench_core.demo.scenes import SceneObject, settle_drift_m

    ds = BopDataset(demo, split="test")
    drifts = []
    for sid in ds.scene_ids():
        objs = [SceneObject(x.obj_id, x.T_w2c @ x.T_c2o_gt) for x in ds.image_instances(sid, 1)]
        drift_mm = settle_drift_m(proxies, objs, seconds=1.0, rolling_friction=0.0) * 1000
        assert drift_mm.shape == (len(objs),)
        drifts += list(drift_mm)
        limit_mm = 3 * tol.demo_rest_drift_m * 1000  # kept at < 1 mm; the files round poses
        assert np.all(drift_mm < limit_mm), (sid, [o.obj_id for o in objs], drift_mm)
    assert len(drifts) >= 9


@pytest.mark.slow  # surface sampling of every demo reconstruction
def test_reconstructions_have_the_intended_chamfer(demo: Path, proxies) -> None:
    meta = json.loads((demo / METADATA_FILE).read_text())
    med = {}
    for m in METHODS:
        cds = []
        for i in SUBSET:
            rec = trimesh.load(demo / "recon" / m / f"obj_{i:06d}.ply", force="mesh")
            rec.apply_scale(1e-3)
            assert rec.is_watertight, (m, i)
            cd = chamfer_distance_mm(proxies[i].mesh, rec, n_points=1500)
            assert 0.05 < cd <= PROFILES[m].chamfer_max_mm, (m, i, cd)
            measured = meta["reconstructions"][m]["measured_chamfer_mm"][str(i)]
            assert abs(measured - cd) < 0.1 + 0.25 * cd, (m, i, measured, cd)  # the fast one
            cds.append(cd)
        med[m] = float(np.median(cds))
        lo, hi = PROFILES[m].chamfer_median_mm
        assert lo / 1.5 <= med[m] <= hi * 1.5, (m, med[m])  # ranges are set on all 21 objects
    assert med["realitycapture"] < med["neuralangelo"] < med["volsdf"] < med["unisurf"]
    assert med["neuralangelo"] < med["instant-ngp"]


def _topology(mesh: trimesh.Trimesh) -> tuple[int, int]:
    """(connected components, total genus) of a closed mesh (Euler: V - E + F = 2 (C - g))."""
    n = len(mesh.split(only_watertight=False))
    return n, (2 * n - mesh.euler_number) // 2


def test_high_fidelity_reconstructions_keep_thin_walls(demo: Path, proxies) -> None:
    """No perforated wall, no lost or floating piece: same components and genus as the GT on the
    thin-walled objects (bowl 3 mm, scissors' 4 mm blades, mug 5 mm, the soup can's rims)."""
    from graspbench_core.demo.reconstructions import wall_thickness_mm

    thin = []
    for i in SUBSET:
        gt_mm = proxies[i].mesh.copy()
        gt_mm.apply_scale(1000.0)
        if wall_thickness_mm(gt_mm) < 6.0:
            thin.append(i)
    assert thin == [4, 13, 14, 17]
    assert _topology(proxies[13].mesh) == (1, 0) and _topology(proxies[14].mesh) == (1, 1)
    for m in ("neuralangelo", "bakedsdf", "realitycapture"):
        for i in thin:
            rec = trimesh.load(demo / "recon" / m / f"obj_{i:06d}.ply", force="mesh")
            assert _topology(rec) == _topology(proxies[i].mesh), (m, i, _topology(rec))


def _te_mm(demo: Path, name: str) -> np.ndarray:
    ds = BopDataset(demo, split="test")
    ests = read_results(demo / "results" / f"{name}_ycbvdemo-test.csv")
    matches = match_estimates(ds.instances(), ests)
    assert all(mt.matched for mt in matches)
    return np.array(
        [te(mt.estimate.T_c2o[:3, 3] * 1000, mt.instance.T_c2o_gt[:3, 3] * 1000) for mt in matches]
    )


def test_estimate_error_statistics(demo: Path) -> None:
    acc, coarse = _te_mm(demo, "fpsynth-gt"), _te_mm(demo, "mpsynth-gt")
    assert 1.0 < np.median(acc) < 8.0
    assert 10.0 < np.median(coarse) < 35.0
    assert np.median(acc) < 0.3 * np.median(coarse)
    assert np.mean(acc > 30.0) < 0.1
    # worse reconstruction -> larger errors, instance by instance (common random numbers)
    good, bad = _te_mm(demo, "fpsynth-realitycapture"), _te_mm(demo, "fpsynth-instant-ngp")
    assert np.median(good) < np.median(bad)
    assert np.median(acc) <= np.median(good)


def test_same_seed_same_bytes_and_cache_reuse(tmp_path: Path) -> None:
    kw = dict(seed=3, obj_ids=(4, 14, 21), n_scenes=2, n_images=2, methods=("neuralangelo",))
    a = make_demo(tmp_path / "a", **kw)
    build_proxy.cache_clear()  # the second copy rebuilds every object from scratch
    b = make_demo(tmp_path / "b", **kw)
    assert not a.reused and not b.reused
    files = sorted(
        p.relative_to(a.root) for p in a.root.rglob("*") if p.suffix in (".json", ".csv", ".ply")
    )
    assert len(files) > 10
    for rel in files:
        assert (a.root / rel).read_bytes() == (b.root / rel).read_bytes(), rel
    t0 = time.perf_counter()
    again = make_demo(tmp_path / "a", **kw)
    assert again.reused and time.perf_counter() - t0 < 1.0
    # a fresh process (what the CLI pays): answered before trimesh / PyBullet / SciPy load
    code = (
        "import sys, time; t0 = time.perf_counter()\n"
        "from graspbench_core.demo.make import make_demo\n"
        f"r = make_demo({str(tmp_path / 'a')!r}, **{kw!r})\n"
        "heavy = [m for m in ('trimesh', 'pybullet', 'scipy') if m in sys.modules]\n"
        "print(r.reused, heavy, time.perf_counter() - t0)\n"
    )
    t0 = time.perf_counter()
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    elapsed = time.perf_counter() - t0
    assert run.stdout.split()[:2] == ["True", "[]"], run.stdout + run.stderr
    assert elapsed < 1.5, elapsed  # generous: 2 shared cores; typically ~0.1 s
    with pytest.raises(ValueError, match="not a graspbench demo"):
        (tmp_path / "other").mkdir()
        (tmp_path / "other" / "x.txt").write_text("x")
        make_demo(tmp_path / "other", **kw)


def test_coarse_flips_are_symmetric_equivalents(demo: Path) -> None:
    from graspbench_core.pose_errors import mssd, re

    ds = BopDataset(demo, split="test")
    ests = read_results(demo / "results" / "mpsynth-gt_ycbvdemo-test.csv")
    flips = 0
    for mt in match_estimates(ds.instances(), ests):
        info = ds.info(mt.instance.obj_id)
        if not info.is_symmetric:
            continue
        Te, Tg = mt.estimate.T_c2o, mt.instance.T_c2o_gt
        args = (Te[:3, :3], Te[:3, 3] * 1000, Tg[:3, :3], Tg[:3, 3] * 1000)
        if re(Te[:3, :3], Tg[:3, :3]) > 90 and te(args[1], args[3]) < 60:
            flips += 1
            pts = ds.model_points(mt.instance.obj_id) * 1000
            syms = symmetry_transforms(info, step_deg=5.0).copy()
            syms[:, :3, 3] *= 1000
            aware = mssd(*args, pts, syms)
            blind = mssd(*args, pts, np.eye(4)[None])
            assert aware < 0.5 * blind, (mt.instance.key, aware, blind)
    assert flips >= 1


def test_nerf_reconstructions_have_floaters_and_boxes_project_right(demo: Path) -> None:
    rec = trimesh.load(demo / "recon" / "instant-ngp" / "obj_000002.ply", force="mesh")
    assert len(rec.split(only_watertight=False)) > 1  # the box plus floating blobs
    ds = BopDataset(demo, split="test")
    d = ds.scene_dir(1)
    info = read_scene_gt_info(d / "scene_gt_info.json")
    for im, entries in read_scene_gt(d / "scene_gt.json").items():
        K = read_scene_camera(d / "scene_camera.json")[im].K
        for e, v in zip(entries, info[im], strict=True):
            u, w_, z = K @ e.T_c2o[:3, 3]
            x, y, bw, bh = v.bbox_obj
            assert v.px_count_all >= v.px_count_visib > 0
            assert x - 8 <= u / z <= x + bw + 8 and y - 8 <= w_ / z <= y + bh + 8


def test_regeneration_keeps_other_content(tmp_path: Path) -> None:
    kw = dict(seed=1, obj_ids=(4, 14, 21), n_scenes=1, n_images=1, methods=("realitycapture",))
    root = make_demo(tmp_path / "d", **kw).root
    (root / "runs").mkdir()
    (root / "runs" / "keep.txt").write_text("results of a run")
    (root / "results" / "stale.csv").write_text("x")
    again = make_demo(root, force=True, **kw)
    assert not again.reused
    assert (root / "runs" / "keep.txt").read_text() == "results of a run"
    assert not (root / "results" / "stale.csv").exists()  # the demo's own folders are replaced
    assert json.loads((root / METADATA_FILE).read_text())["options"]["seed"] == 1
    assert not list(tmp_path.glob(".d.partial-*"))


def test_estimator_error_models_on_many_instances() -> None:
    from graspbench_core.demo.estimates import ESTIMATORS, GtInstance, synthesize_estimates
    from graspbench_core.transforms import make_transform

    rng = np.random.default_rng(0)
    n = 3000
    insts = []
    for k in range(n):  # objects 0.6-1.4 m in front of the camera, random orientations
        t = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.15, 0.15), rng.uniform(0.6, 1.4)])
        q = rng.normal(size=4)
        R = rotation_about_axis(q[1:], 2 * np.arccos(abs(q[0]) / np.linalg.norm(q)))
        insts.append(GtInstance(1 + k // 100, 1 + k % 100, 1 + k % 2, make_transform(R, t)))
    # object 1 symmetric (180 deg about z), object 2 not
    syms = {
        1: np.stack([np.eye(4), make_transform(rotation_about_axis([0, 0, 1], np.pi))]),
        2: np.eye(4)[None],
    }
    diam = {1: 0.1, 2: 0.1}

    def errors(est: str, mesh: str):
        out = synthesize_estimates(
            insts, estimator=est, mesh=mesh, symmetries=syms, diameters_m=diam, seed=0
        )
        d = (
            np.array([e.T_c2o[:3, 3] - g.T_c2o[:3, 3] for e, g in zip(out, insts, strict=True)])
            * 1000
        )
        ray = np.array([g.T_c2o[:3, 3] / np.linalg.norm(g.T_c2o[:3, 3]) for g in insts])
        along = np.abs(np.einsum("ij,ij->i", d, ray))
        lateral = np.linalg.norm(d - np.einsum("ij,ij->i", d, ray)[:, None] * ray, axis=1)
        angle = np.array(
            [
                np.degrees(
                    np.arccos(
                        np.clip((np.trace(e.T_c2o[:3, :3] @ g.T_c2o[:3, :3].T) - 1) / 2, -1, 1)
                    )
                )
                for e, g in zip(out, insts, strict=True)
            ]
        )
        return np.linalg.norm(d, axis=1), along, lateral, angle

    te_a, along_a, lat_a, ang_a = errors("fpsynth", "gt")
    inl = te_a < 30
    assert 2.0 < np.median(te_a) < 5.0
    assert np.median(along_a[inl]) > 2.0 * np.median(lat_a[inl])  # mostly along the camera ray
    assert 0.005 < np.mean(te_a > 30) < 0.05  # rare outliers
    assert 0.5 < np.median(ang_a[inl]) < 2.0  # about a degree
    te_c, _, _, ang_c = errors("mpsynth", "gt")
    assert 10.0 < np.median(te_c) < 30.0
    assert 0.07 < np.mean(te_c > 50) < 0.14  # ~10 % outliers
    assert np.mean(ang_c[te_c < 50] > 10) > 0.2  # frequent rotation errors
    sym = np.array([g.obj_id == 1 for g in insts])
    flips = (ang_c > 150) & (te_c < 50)
    assert flips[sym].mean() > 0.15 and flips[~sym].mean() < 0.02  # flips on the symmetric one
    # worse reconstruction, larger errors: instance by instance for the inliers
    te_good = errors("fpsynth", "realitycapture")[0]
    te_bad = errors("fpsynth", "unisurf")[0]
    both = (te_a < 30) & (te_bad < 30)
    assert np.median(te_a) < np.median(te_good) < np.median(te_bad)
    assert np.mean(te_bad[both] >= te_a[both] - 1e-9) > 0.7
    assert set(ESTIMATORS) == {"fpsynth", "mpsynth"}

    # measured per-object Chamfer: the same reconstruction method, a poor object and a good one
    few = insts[:1000]

    def te_by_object(chamfer_mm):
        out = synthesize_estimates(
            few,
            estimator="fpsynth",
            mesh="instant-ngp",
            symmetries=syms,
            diameters_m=diam,
            seed=0,
            chamfer_mm=chamfer_mm,
        )
        te_mm = np.array(
            [np.linalg.norm(e.T_c2o[:3, 3] - g.T_c2o[:3, 3]) for e, g in zip(out, few, strict=True)]
        )
        obj = np.array([g.obj_id for g in few])
        return np.median(te_mm[obj == 1]) * 1000, np.median(te_mm[obj == 2]) * 1000

    good, poor = te_by_object({1: 0.3, 2: 11.0})
    assert poor > 3.0 * good  # f = 1 + cd / 1.5: 8.3 vs 1.2
    nominal = float(np.mean(PROFILES["instant-ngp"].chamfer_median_mm))
    assert te_by_object({1: nominal, 2: nominal}) == te_by_object(None)
    with pytest.raises(
        ValueError, match=r"chamfer_mm: no measured Chamfer distance for objects \[2\]"
    ):
        te_by_object({1: 1.0})


def test_reconstruction_libraries_are_read_both_ways(demo: Path, tmp_path: Path) -> None:
    """A reconstruction's candidates are simulated on the reconstruction and executed on the GT
    object (``library_on_gt``); for the GT mesh the two readings are the same trials."""
    from graspbench_core.figures import mesh_source_s_gen_table
    from graspbench_core.runner import run_experiment
    from graspbench_core.store import ResultsStore

    text = (demo / CONFIG_FILE).read_text()
    cut = text.index("[dataset]")
    cfg_text = 'objects = [14]\ngrippers = ["robotiq_2f_85"]\nconditions = []\n\n' + text[
        cut:
    ].replace(f"n_candidates = {CONFIG_N_CANDIDATES}", "n_candidates = 16")
    cfg_text = cfg_text.replace('store = "runs/demo"', f'store = "{tmp_path / "store"}"')
    path = demo / "both_readings.toml"
    path.write_text(cfg_text)
    summary = run_experiment(load_config(path), executor="serial")
    assert not summary.tasks_failed
    rows = ResultsStore.open(tmp_path / "store", read_only=True).read(categorical=False)
    on_gt = rows[rows.stage == "library_on_gt"]
    assert set(on_gt.mesh_source) == {"neuralangelo", "instant-ngp"}
    for source, lib in rows[rows.stage == "library"].groupby("mesh_source"):
        if source == "gt":
            continue
        assert sorted(on_gt.grasp_id[on_gt.mesh_source == source]) == sorted(lib.grasp_id)
    table = mesh_source_s_gen_table(rows).set_index(["executed_on", "mesh_source", "gripper"])
    assert {"same mesh", "gt object"} == set(table.index.get_level_values(0))
    gt_same = table.loc[("same mesh", "gt", "robotiq_2f_85"), "mean_s_gen"]
    gt_on_gt = table.loc[("gt object", "gt", "robotiq_2f_85"), "mean_s_gen"]
    assert gt_same == gt_on_gt
    for source in ("neuralangelo", "instant-ngp"):
        lib = rows[(rows.stage == "library") & (rows.mesh_source == source)]
        ex = on_gt[on_gt.mesh_source == source]
        assert table.loc[("same mesh", source, "robotiq_2f_85"), "mean_s_gen"] == pytest.approx(
            (lib.outcome == "success").mean()
        )
        assert table.loc[("gt object", source, "robotiq_2f_85"), "mean_s_gen"] == pytest.approx(
            (ex.outcome == "success").mean()
        )
