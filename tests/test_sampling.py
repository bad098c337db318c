"""Antipodal grasp sampler, GraspSet .npz format and ``graspbench sample`` on real YCB-V meshes."""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from graspbench_core.cli import main
from graspbench_core.grasps import GraspSet, load_grasps, save_grasps
from graspbench_core.grippers import GRIPPER_NAMES, GripperSpec, get_gripper
from graspbench_core.meshes import load_object_mesh, mesh_content_hash
from graspbench_core.sampling import (
    PAIR_REJECT_REASONS,
    POSE_REJECT_REASONS,
    sample_antipodal_grasps,
)
from graspbench_core.tolerances import tol

MU = 0.5
ANGLE_SLACK_RAD = 1e-6  # float64 round-off on unit vectors, far below any real violation


@functools.cache
def _spec(name: str, grippers_dir: str | None) -> GripperSpec:
    return get_gripper(name, grippers_dir=grippers_dir)


@pytest.fixture(scope="module")
def spec_of(grippers_dir: Path):
    """Real (burg-toolkit) specs by name."""
    return lambda name: _spec(name, str(grippers_dir))


@pytest.fixture(scope="module")
def embedded_spec_of(tmp_path_factory):
    """Embedded default specs (packaged / approximate) by name, generated into a temp cache."""
    mp = pytest.MonkeyPatch()
    mp.setenv("GRASPBENCH_CACHE", str(tmp_path_factory.mktemp("gbcache")))
    mp.delenv("GRASPBENCH_GRIPPERS", raising=False)
    specs: dict[str, GripperSpec] = {}
    yield lambda name: specs.setdefault(name, get_gripper(name))
    mp.undo()


@functools.cache
def _mesh(path: str) -> trimesh.Trimesh:
    return load_object_mesh(path)


@pytest.fixture(scope="module")
def ycb_mesh(ycbv_dir: Path):
    return lambda obj_id: _mesh(str(ycbv_dir / "models" / f"obj_{obj_id:06d}.ply"))


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cos = np.einsum("ij,ij->i", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    return np.arccos(np.clip(cos, -1.0, 1.0))


def _assert_frames_and_geometry(gs: GraspSet, spec: GripperSpec) -> None:
    R = gs.T_o2g[:, :3, :3]
    x, y, z = R[:, :, 0], R[:, :, 1], R[:, :, 2]
    # rotations orthonormal and proper, last row homogeneous
    np.testing.assert_allclose(
        np.einsum("nji,njk->nik", R, R), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_array_equal(
        gs.T_o2g[:, 3], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (len(gs), 4))
    )
    # approach (+z) perpendicular to the closing axis (+x), y = z × x
    np.testing.assert_allclose(np.einsum("ij,ij->i", z, x), 0.0, atol=1e-12)
    np.testing.assert_allclose(y, np.cross(z, x), atol=1e-12)
    # widths inside the opening range, both bounds; the model can close beyond every width
    assert np.all(gs.width_m >= spec.min_width_m)
    assert np.all(gs.width_m <= spec.max_width_m)
    assert np.all(gs.width_m >= min(spec.width_m) + tol.closed_width_margin_m)
    # TCP at the midpoint of the contacts; contacts along +x, width apart
    c0, c1 = gs.contacts_m[:, 0], gs.contacts_m[:, 1]
    np.testing.assert_allclose(gs.tcp_m, 0.5 * (c0 + c1), atol=1e-12)
    np.testing.assert_allclose(c1 - c0, gs.width_m[:, None] * x, atol=1e-12)


def _assert_antipodal_on_surface(gs: GraspSet, mesh: trimesh.Trimesh, mu: float) -> None:
    """Both contacts on the surface, both surface normals (from trimesh proximity) in the cone."""
    x = gs.closing_axis
    pts = gs.contacts_m.reshape(-1, 3)
    _, dist, tri = trimesh.proximity.closest_point(mesh, pts)
    assert float(dist.max()) < 1e-6, "contact points must lie on the mesh surface"
    n = mesh.face_normals[tri].reshape(len(gs), 2, 3)
    half_angle = math.atan(mu) + ANGLE_SLACK_RAD
    # finger 0 pushes along +x into the surface at contact 0 (inward normal -n0);
    # finger 1 pushes along -x at contact 1 (inward normal -n1)
    assert float(_angle(x, -n[:, 0]).max()) <= half_angle
    assert float(_angle(-x, -n[:, 1]).max()) <= half_angle


@pytest.mark.parametrize("gripper", GRIPPER_NAMES)
@pytest.mark.parametrize("obj_id", [5, 14])  # mustard bottle, mug (both open scans)
def test_real_mesh_candidates_are_valid_antipodal_grasps(gripper, obj_id, spec_of, ycb_mesh):
    spec = spec_of(gripper)
    mesh = ycb_mesh(obj_id)
    gs = sample_antipodal_grasps(mesh, spec, n_candidates=150, seed=7, mu=MU)
    assert len(gs) == 150
    assert gs.gripper == gripper
    assert (gs.gripper_model_source, gs.gripper_urdf_hash) == ("real", spec.urdf_hash)
    assert gs.mesh_hash == mesh_content_hash(mesh)
    assert gs.params["mu"] == MU and gs.seed == 7
    _assert_frames_and_geometry(gs, spec)
    _assert_antipodal_on_surface(gs, mesh, MU)
    # counts are consistent: every valid pose was kept, dropped as surplus or rejected once
    c = gs.counts
    assert c["kept"] == 150
    assert c["poses"] == c["kept"] + c["surplus"] + sum(c[r] for r in POSE_REJECT_REASONS)
    valid_pairs = c["pairs"] - sum(c[r] for r in PAIR_REJECT_REASONS[1:])
    assert c["poses"] == valid_pairs * gs.params["n_rotations"]


def test_palm_box_points_are_outside_a_watertight_mesh(spec_of, ycb_mesh):
    mesh = ycb_mesh(2)  # cracker box, watertight
    assert mesh.is_watertight
    spec = spec_of("franka")
    gs = sample_antipodal_grasps(mesh, spec, n_candidates=400, seed=1, collision_free=True)
    p = gs.params
    assert p["palm_depth_m"] == spec.palm_depth_m == 0.045
    assert (p["palm_half_x_m"], p["palm_half_y_m"]) == (spec.palm_half_x_m, spec.palm_half_y_m)
    assert p["base_depth_m"] == spec.tcp_offset_m
    x, y, z = gs.closing_axis, gs.T_o2g[:, :3, 1], gs.approach
    points = [gs.tcp_m - p["base_depth_m"] * z]
    for gx in (-p["palm_half_x_m"], 0.0, p["palm_half_x_m"]):
        for gy in (-p["palm_half_y_m"], 0.0, p["palm_half_y_m"]):
            points.append(gs.tcp_m + gx * x + gy * y - p["palm_depth_m"] * z)
    assert not np.any(mesh.contains(np.concatenate(points)))
    assert gs.counts["palm_collision"] > 0  # the box is big: some approaches do hit the palm
    _assert_frames_and_geometry(gs, spec)


@pytest.mark.parametrize("gripper", ["kinova_3f", "robotiq_3f"])
def test_three_finger_grasps_have_support_under_both_side_fingers(gripper, spec_of, ycb_mesh):
    """Checked with trimesh's own ray tracer (not embree) on an independent code path."""
    spec = spec_of(gripper)
    mesh = ycb_mesh(5)
    gs = sample_antipodal_grasps(mesh, spec, n_candidates=120, seed=3)
    assert gs.params["finger_spacing_m"] == spec.finger_spacing_m > 0
    x, y = gs.closing_axis, gs.T_o2g[:, :3, 1]
    caster = trimesh.ray.ray_triangle.RayMeshIntersector(mesh)
    half = 0.5 * gs.params["finger_spacing_m"]
    thumb = gs.contacts_m[:, 0]  # the thumb closes on -x, the two fingers on the +x side
    normals = []
    for sign in (-1.0, 1.0):
        origins = thumb + spec.max_width_m * x + sign * half * y
        loc, ray, tri = caster.intersects_location(origins, -x, multiple_hits=False)
        assert len(np.unique(ray)) == len(gs), "every side finger must meet the surface"
        order = np.argsort(ray)
        loc, tri = loc[order], tri[order]
        thumb_to_finger = np.einsum("ij,ij->i", loc - thumb, x)
        assert np.all(thumb_to_finger >= spec.min_width_m - 1e-6)
        assert np.all(thumb_to_finger <= spec.max_width_m + 1e-6)
        n = mesh.face_normals[tri]
        assert np.all(np.einsum("ij,ij->i", n, x) > 0)
        normals.append(n)
    assert float(_angle(normals[0] + normals[1], x).max()) <= math.atan(MU) + 1e-4


def test_cube_yields_grasps_across_all_three_face_pairs(spec_of):
    cube = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    spec = spec_of("franka")
    gs = sample_antipodal_grasps(cube, spec, n_candidates=600, seed=0)
    assert len(gs) == 600
    np.testing.assert_allclose(gs.width_m, 0.05, atol=1e-9)
    x = gs.closing_axis
    axis = np.argmax(np.abs(x), axis=1)
    np.testing.assert_allclose(np.abs(x[np.arange(len(x)), axis]), 1.0, atol=1e-12)
    share = np.bincount(axis, minlength=3) / len(gs)
    assert np.all(share > 0.2), f"face pairs x/y/z shares {share}"
    # the TCP is the centre of the cube's face pair: on the axis through the face centres' plane
    np.testing.assert_allclose(gs.tcp_m[np.arange(len(x)), axis], 0.0, atol=1e-9)
    _assert_antipodal_on_surface(gs, cube, MU)
    # a perfect cube with normal rays: no pair fails width or friction
    assert gs.counts["friction_cone"] == 0 and gs.counts["width_too_large"] == 0


def test_both_width_bounds_are_enforced(spec_of):
    box = trimesh.creation.box(extents=(0.03, 0.05, 0.2))
    spec = spec_of("franka")
    assert 0.05 < spec.max_width_m < 0.2
    gs = sample_antipodal_grasps(box, spec, n_candidates=300, seed=0)
    axis = np.argmax(np.abs(gs.closing_axis), axis=1)
    assert set(np.unique(axis)) == {0, 1}  # 0.03 and 0.05 fit, 0.2 does not
    assert gs.counts["width_too_large"] > 0
    narrow = dataclasses.replace(spec, min_width_m=0.04)
    gs2 = sample_antipodal_grasps(box, narrow, n_candidates=300, seed=0)
    assert set(np.unique(np.argmax(np.abs(gs2.closing_axis), axis=1))) == {1}  # only 0.05
    np.testing.assert_allclose(gs2.width_m, 0.05, atol=1e-9)
    assert gs2.counts["width_too_small"] > 0 and gs2.counts["width_too_large"] > 0


def test_too_big_object_raises_clear_error(spec_of):
    cube = trimesh.creation.box(extents=(0.2, 0.2, 0.2))
    with pytest.raises(
        ValueError,
        match=r"no antipodal grasp candidate for gripper franka.*"
        r"width_too_large",
    ):
        sample_antipodal_grasps(
            cube, spec_of("franka"), n_candidates=10, seed=0, max_surface_points=2000
        )


def test_same_seed_identical_different_seed_different(spec_of, ycb_mesh):
    mesh, spec = ycb_mesh(14), spec_of("robotiq_2f_140")
    a = sample_antipodal_grasps(mesh, spec, n_candidates=300, seed=11)
    b = sample_antipodal_grasps(mesh, spec, n_candidates=300, seed=11)
    c = sample_antipodal_grasps(mesh, spec, n_candidates=300, seed=12)
    for key in ("T_o2g", "width_m", "contacts_m"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
    assert a.counts == b.counts and a.params == b.params
    assert not np.array_equal(a.T_o2g, c.T_o2g)
    # shuffled: neighbours rarely share a contact pair (8 rotations per pair are generated)
    same_pair = np.all(a.contacts_m[1:] == a.contacts_m[:-1], axis=(1, 2))
    assert np.mean(same_pair) < 0.3
    assert not np.array_equal(a.width_m, c.width_m)
    g1 = sample_antipodal_grasps(mesh, spec, n_candidates=100, seed=np.random.default_rng(5))
    g2 = sample_antipodal_grasps(mesh, spec, n_candidates=100, seed=np.random.default_rng(5))
    np.testing.assert_array_equal(g1.T_o2g, g2.T_o2g)
    assert g1.seed is None


def test_open_and_degenerate_mesh_gives_fewer_candidates_and_a_warning(spec_of, caplog):
    cube = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    top = np.flatnonzero(cube.face_normals[:, 2] > 0.9)
    keep = np.setdiff1d(np.arange(len(cube.faces)), top)
    v = cube.vertices
    # an open box (top removed) plus two zero-area faces
    faces = np.vstack([cube.faces[keep], [[0, 0, 1], [2, 2, 2]]])
    open_box = trimesh.Trimesh(vertices=v, faces=faces, process=False)
    spec = spec_of("franka")
    with caplog.at_level(logging.WARNING, logger="graspbench_core.sampling"):
        gs = sample_antipodal_grasps(open_box, spec, n_candidates=300, seed=0)
    assert "not watertight" in caplog.text and "degenerate" in caplog.text
    assert gs.counts["no_opposite_hit"] > 0  # rays from the bottom escape through the hole
    assert len(gs) == 300
    _assert_frames_and_geometry(gs, spec)
    np.testing.assert_allclose(gs.width_m, 0.05, atol=1e-9)
    # the bottom face's rays have no partner: the z axis is under-represented
    share_z = np.mean(np.argmax(np.abs(gs.closing_axis), axis=1) == 2)
    assert share_z < 0.1


def test_meshes_without_volume_or_area_raise_value_error(spec_of):
    spec = spec_of("franka")
    sheet = trimesh.Trimesh(
        vertices=[[0, 0, 0], [0.05, 0, 0], [0.05, 0.05, 0], [0, 0.05, 0]],
        faces=[[0, 1, 2], [0, 2, 3]],
        process=False,
    )
    # refused before sampling: a physics object needs a volume
    with pytest.raises(ValueError, match=r"the mesh is flat \(0 mm thick"):
        sample_antipodal_grasps(sheet, spec, n_candidates=5, seed=0, max_surface_points=2000)
    flat = trimesh.Trimesh(
        vertices=[[0, 0, 0], [1, 0, 0], [2, 0, 0]], faces=[[0, 1, 2]], process=False
    )
    with pytest.raises(ValueError, match="the mesh is flat"):
        sample_antipodal_grasps(flat, spec, n_candidates=5)
    with pytest.raises(ValueError, match="no triangle faces"):
        sample_antipodal_grasps(trimesh.Trimesh(), spec, n_candidates=5)
    # a solid no candidate fits: too wide for the jaws everywhere
    big = trimesh.creation.box(extents=(0.5, 0.5, 0.5))
    with pytest.raises(ValueError, match=r"no antipodal grasp candidate.*width_too_large 2000"):
        sample_antipodal_grasps(big, spec, n_candidates=5, seed=0, max_surface_points=2000)
    with pytest.raises(ValueError, match="mu must be"):
        sample_antipodal_grasps(big, spec, mu=0.0)


def test_unknown_gripper_lists_known_ones():
    cube = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    with pytest.raises(ValueError, match="franka"):
        sample_antipodal_grasps(cube, "no_such_gripper", n_candidates=5)


def test_npz_round_trip(tmp_path, spec_of):
    cube = trimesh.creation.box(extents=(0.04, 0.05, 0.06))
    gs = sample_antipodal_grasps(
        cube, spec_of("wsg_50"), n_candidates=50, seed=4, mesh_source="cube"
    )
    out = save_grasps(gs, tmp_path / "g")  # suffix added
    assert out == tmp_path / "g.npz"
    back = load_grasps(out)
    for key in ("T_o2g", "width_m", "contacts_m"):
        np.testing.assert_array_equal(getattr(back, key), getattr(gs, key))
        assert getattr(back, key).dtype == np.float64
        assert not getattr(back, key).flags.writeable
    assert (back.gripper, back.mesh_hash, back.seed, back.mesh_source) == (
        "wsg_50",
        gs.mesh_hash,
        4,
        "cube",
    )
    assert back.params == gs.params and back.counts == gs.counts
    spec = spec_of("wsg_50")
    assert (back.gripper_model_source, back.gripper_urdf_hash) == ("real", spec.urdf_hash)
    assert len(spec.urdf_hash) == 16
    sub = back.select(back.width_m > 0.045)
    assert len(sub) == int(np.count_nonzero(gs.width_m > 0.045)) and sub.gripper == "wsg_50"
    assert (sub.gripper_model_source, sub.gripper_urdf_hash) == ("real", spec.urdf_hash)
    assert GraspSet.load(gs.save(tmp_path / "h.npz")).seed == 4


def test_npz_format_errors_name_file_and_key(tmp_path, spec_of):
    cube = trimesh.creation.box(extents=(0.04, 0.05, 0.06))
    gs = sample_antipodal_grasps(cube, spec_of("wsg_50"), n_candidates=20, seed=0)
    good = dict(np.load(save_grasps(gs, tmp_path / "good.npz")))

    def write(name: str, **changes) -> Path:
        d = {k: v for k, v in good.items() if k not in changes or changes[k] is not None}
        d.update({k: v for k, v in changes.items() if v is not None})
        p = tmp_path / name
        np.savez(p, **d)
        return p

    p = write("missing.npz", width_m=None)
    with pytest.raises(ValueError, match=r"missing\.npz.*missing key\(s\) width_m"):
        load_grasps(p)
    p = write("shape.npz", width_m=np.zeros((20, 2)))
    with pytest.raises(ValueError, match=r"shape\.npz.*'width_m'.*\(N,\)"):
        load_grasps(p)
    p = write("contacts.npz", contacts_m=np.zeros((20, 3)))
    with pytest.raises(ValueError, match=r"contacts\.npz.*'contacts_m'.*\(N, 2, 3\)"):
        load_grasps(p)
    p = write("fmt.npz", format=np.array("something.else"))
    with pytest.raises(ValueError, match=r"fmt\.npz.*'format'.*graspbench\.GraspSet"):
        load_grasps(p)
    p = write("len.npz", width_m=np.zeros(19))
    with pytest.raises(ValueError, match=r"len\.npz.*different lengths"):
        load_grasps(p)
    p = write("nan.npz", T_o2g=np.full((20, 4, 4), np.nan))
    with pytest.raises(ValueError, match=r"nan\.npz.*'T_o2g'.*NaN"):
        load_grasps(p)
    # version 1 (before the gripper model was recorded): read, the model unknown ("")
    assert int(good["format_version"]) == 2 and good["gripper_model_source"] == "real"
    v1 = {k: v for k, v in good.items() if not k.startswith("gripper_")}
    v1["format_version"] = np.array(1, dtype=np.int64)
    np.savez(tmp_path / "v1.npz", **v1)
    old = load_grasps(tmp_path / "v1.npz")
    assert (old.gripper_model_source, old.gripper_urdf_hash) == ("", "")
    np.testing.assert_array_equal(old.T_o2g, gs.T_o2g)
    p = write("v2.npz", gripper_urdf_hash=None)
    with pytest.raises(ValueError, match=r"v2\.npz.*format_version 2.*gripper_urdf_hash"):
        load_grasps(p)
    p = write("src.npz", gripper_model_source=np.array("guessed"))
    with pytest.raises(ValueError, match=r"src\.npz.*'gripper_model_source'.*approximate"):
        load_grasps(p)
    p = write("v3.npz", format_version=np.array(3, dtype=np.int64))
    with pytest.raises(ValueError, match=r"v3\.npz.*'format_version' is 3.*versions 1, 2"):
        load_grasps(p)
    text = tmp_path / "text.npz"
    text.write_text("not a zip")
    with pytest.raises(ValueError, match=r"text\.npz"):
        load_grasps(text)
    with pytest.raises(FileNotFoundError, match=r"absent\.npz"):
        load_grasps(tmp_path / "absent.npz")
    with pytest.raises(ValueError, match="same length"):
        GraspSet(
            T_o2g=gs.T_o2g,
            width_m=gs.width_m[:-1],
            contacts_m=gs.contacts_m,
            gripper="x",
            mesh_hash="",
        )


def test_cli_sample_end_to_end(tmp_path, ycbv_dir, grippers_dir, capsys, spec_of):
    mesh_path = ycbv_dir / "models" / "obj_000005.ply"
    out = tmp_path / "grasps.npz"
    rc = main(
        [
            "sample",
            "--mesh",
            str(mesh_path),
            "--gripper",
            "robotiq_2f_140",
            "-n",
            "300",
            "--seed",
            "1",
            "--grippers",
            str(grippers_dir),
            "--out",
            str(out),
        ]
    )
    text = capsys.readouterr().out
    assert rc == 0
    assert "kept 300 of 300" in text
    for reason in (*PAIR_REJECT_REASONS, "palm_collision", "finger_collision"):
        assert f"rejected {reason}: " in text
    gs = load_grasps(out)
    assert len(gs) == 300 and gs.gripper == "robotiq_2f_140" and gs.seed == 1
    assert gs.mesh_source == str(mesh_path)
    # the file holds exactly what the library gives for the same inputs
    ref = sample_antipodal_grasps(
        load_object_mesh(mesh_path), spec_of("robotiq_2f_140"), n_candidates=300, seed=1
    )
    np.testing.assert_array_equal(gs.T_o2g, ref.T_o2g)
    for reason in PAIR_REJECT_REASONS:
        assert f"rejected {reason}: {gs.counts[reason]}\n" in text


def test_cli_sample_bad_input_exits_1_with_message(tmp_path, ycbv_dir, capsys):
    mesh_path = ycbv_dir / "models" / "obj_000005.ply"
    rc = main(
        ["sample", "--mesh", str(mesh_path), "--gripper", "nope", "--out", str(tmp_path / "g.npz")]
    )
    err = capsys.readouterr().err
    assert rc == 1 and "nope" in err and "robotiq_2f_85" in err
    rc = main(
        [
            "sample",
            "--mesh",
            str(tmp_path / "missing.ply"),
            "--gripper",
            "franka",
            "--out",
            str(tmp_path / "g.npz"),
        ]
    )
    err = capsys.readouterr().err
    assert rc == 1 and "missing.ply" in err
    assert not (tmp_path / "g.npz").exists()


def _open_gripper_world(spec: GripperSpec, mesh: trimesh.Trimesh | None):
    """A DIRECT world with the real gripper model (and the object as a static mesh)."""
    import pybullet as pb

    from graspbench_core.transforms import pose_to_pybullet

    cid = pb.connect(pb.DIRECT)
    obj = None
    if mesh is not None:
        shape = pb.createCollisionShape(
            pb.GEOM_MESH,
            vertices=mesh.vertices.tolist(),
            indices=mesh.faces.ravel().tolist(),
            physicsClientId=cid,
        )
        obj = pb.createMultiBody(0, shape, physicsClientId=cid)
    pos, orn = pose_to_pybullet(spec.T_g2base)
    gid = pb.loadURDF(spec.urdf_path, pos, orn, globalScaling=spec.urdf_scale, physicsClientId=cid)
    joints = {
        pb.getJointInfo(gid, j, physicsClientId=cid)[1].decode(): j
        for j in range(pb.getNumJoints(gid, physicsClientId=cid))
    }

    def open_to(width_m: float) -> None:
        q = spec.width_to_driver_q(width_m)
        pb.resetJointState(gid, joints[spec.driver_joint], q, physicsClientId=cid)
        for (name, _, _), qf in zip(spec.follower_joints, spec.follower_positions(q), strict=True):
            pb.resetJointState(gid, joints[name], qf, physicsClientId=cid)

    return pb, cid, gid, obj, open_to, pose_to_pybullet


@pytest.mark.parametrize("gripper", ["kinova_3f", "robotiq_3f"])
def test_three_finger_convention_matches_the_gripper_model(gripper, spec_of):
    """The thumb of the loaded model is on -x, the two other fingers on +x at the spacing used."""
    spec = spec_of(gripper)
    pb, cid, gid, _, open_to, _ = _open_gripper_world(spec, None)
    try:
        open_to(spec.max_width_m)
        link_of = {
            pb.getJointInfo(gid, j, physicsClientId=cid)[12].decode(): j
            for j in range(pb.getNumJoints(gid, physicsClientId=cid))
        }
        tips = []  # per finger: centre of the box of its last (tip) link, in the TCP frame
        for group in spec.finger_groups:
            lo, hi = pb.getAABB(gid, link_of[group[-1]], physicsClientId=cid)
            tips.append(0.5 * (np.asarray(lo) + np.asarray(hi)))
    finally:
        pb.disconnect(cid)
    tips = np.array(tips)
    assert len(tips) == 3
    thumb = tips[tips[:, 0] < 0]
    pair = tips[tips[:, 0] > 0]
    assert len(thumb) == 1 and len(pair) == 2
    spacing = abs(pair[0, 1] - pair[1, 1])
    assert spacing == pytest.approx(spec.finger_spacing_m, abs=0.005)


def _penetrating_share(spec: GripperSpec, mesh: trimesh.Trimesh, gs: GraspSet) -> float:
    """Share of ``gs`` whose open gripper model (width + 1 cm) penetrates ``mesh`` at the pose."""
    pb, cid, gid, obj, open_to, to_pb = _open_gripper_world(spec, mesh)
    depth = []
    try:
        for T_o2g, w in zip(gs.T_o2g, gs.width_m, strict=True):
            open_to(min(w + 0.01, spec.max_width_m))
            pos, orn = to_pb(T_o2g @ spec.T_g2base)
            pb.resetBasePositionAndOrientation(gid, pos, orn, physicsClientId=cid)
            pts = pb.getClosestPoints(gid, obj, 0.0, physicsClientId=cid)
            depth.append(min((p[8] for p in pts), default=0.0))
    finally:
        pb.disconnect(cid)
    return float(np.mean(np.asarray(depth) < -tol.penetration_depth_m))


@pytest.mark.parametrize("gripper", ["franka", "robotiq_2f_85", "wsg_50", "kinova_3f"])
def test_kept_candidates_rarely_penetrate_the_open_real_gripper(gripper, spec_of, ycb_mesh):
    """The cheap pre-filter against the real model: open to width + 1 cm at the grasp pose."""
    spec, mesh = spec_of(gripper), ycb_mesh(5)
    gs = sample_antipodal_grasps(mesh, spec, n_candidates=100, seed=2, collision_free=True)
    # measured 0-1% on this bottle; without the palm box / pad rods it was 5-22%
    assert _penetrating_share(spec, mesh, gs) <= 0.05


@pytest.mark.parametrize(
    "gripper", ["robotiq_2f_140", "wsg_32", "ezgripper", "sawyer", "kinova_3f", "robotiq_3f"]
)
def test_kept_candidates_rarely_penetrate_the_open_approximate_gripper(
    gripper, embedded_spec_of, ycb_mesh
):
    """The generated model is built from the spec's palm / finger numbers the sampler uses."""
    spec, mesh = embedded_spec_of(gripper), ycb_mesh(5)
    assert spec.model_source == "approximate"
    gs = sample_antipodal_grasps(mesh, spec, n_candidates=100, seed=2, collision_free=True)
    assert (gs.gripper_model_source, gs.gripper_urdf_hash) == ("approximate", spec.urdf_hash)
    # measured 0-2% (seeds 2, 5); 59-84% while the generated palm face sat 4 cm behind the TCP
    assert _penetrating_share(spec, mesh, gs) <= 0.05


def test_runner_reuses_a_cached_candidate_set_only_for_the_same_gripper_model(
    tmp_path, ycbv_dir, grippers_dir, embedded_spec_of
):
    """``<store>/grasps/...npz`` sampled with one model is refused for another (and for a
    version 1 file, whose model is unknown); the same model reuses it as is."""
    from graspbench_core import task_execution, tasks

    mesh_path = ycbv_dir / "models" / "obj_000005.ply"
    path = tmp_path / "grasps" / "gt" / "wsg_32" / "obj_000005.npz"

    def task(gdir: Path | None) -> tasks.LibraryTask:
        return tasks.LibraryTask(
            task_id="t",
            mesh_source="gt",
            mesh_path=str(mesh_path),
            obj_id=5,
            gripper="wsg_32",
            grippers_dir=None if gdir is None else str(gdir),
            n_candidates=20,
            seed=3,
            grasps_path=str(path),
        )

    embedded_spec_of("wsg_32")  # the approximate model's URDF goes to the test cache
    mesh = load_object_mesh(mesh_path)
    first = task_execution.task_grasps(
        task(None), mesh
    )  # sampled with the approximate model, saved
    assert path.is_file() and first.gripper_model_source == "approximate"
    again = task_execution.task_grasps(task(None), mesh)
    np.testing.assert_array_equal(again.T_o2g, first.T_o2g)
    with pytest.raises(
        ValueError, match=r"obj_000005\.npz.*approximate.*this run uses wsg_32 \(real"
    ):
        task_execution.task_grasps(task(grippers_dir), mesh)
    v1 = {k: v for k, v in np.load(path).items() if not k.startswith("gripper_")}
    v1["format_version"] = np.array(1, dtype=np.int64)
    np.savez(path, **v1)
    with pytest.raises(ValueError, match=r"obj_000005\.npz.*unknown model.*delete the file"):
        task_execution.task_grasps(task(None), mesh)


# --------------------------------------------- verified candidate files


@pytest.fixture(scope="module")
def saved_set(spec_of, tmp_path_factory) -> tuple[GraspSet, bytes]:
    cube = trimesh.creation.box(extents=(0.04, 0.05, 0.06))
    gs = sample_antipodal_grasps(cube, spec_of("wsg_50"), n_candidates=20, seed=1)
    path = save_grasps(gs, tmp_path_factory.mktemp("npz") / "g.npz")
    return gs, path.read_bytes()


def test_every_byte_flip_of_an_npz_reads_back_exactly_or_fails_naming_the_file(
    saved_set, tmp_path
) -> None:
    gs, data = saved_set
    rng = np.random.default_rng(0)
    outcomes = {"same": 0, "refused": 0}
    for k, pos in enumerate(rng.choice(len(data), size=80, replace=False)):
        flipped = bytearray(data)
        flipped[pos] ^= 1 << int(rng.integers(8))
        path = tmp_path / f"flip{k}.npz"
        path.write_bytes(bytes(flipped))
        try:
            back = load_grasps(path)
        except ValueError as exc:  # CorruptGraspSetError is one
            assert str(path) in str(exc), exc
            outcomes["refused"] += 1
            continue
        for key in ("T_o2g", "width_m", "contacts_m"):  # a flip outside the data: harmless
            np.testing.assert_array_equal(getattr(back, key), getattr(gs, key))
        outcomes["same"] += 1
    assert outcomes["refused"] > outcomes["same"], outcomes  # most bytes are data


def test_the_checksum_catches_a_changed_value_and_the_cache_moves_the_file_aside(
    saved_set, tmp_path, caplog
) -> None:
    from graspbench_core.grasps import CorruptGraspSetError, read_cached_candidates

    _, data = saved_set
    (tmp_path / "g.npz").write_bytes(data)
    arrays = dict(np.load(tmp_path / "g.npz"))
    assert read_cached_candidates(tmp_path / "g.npz") is not None
    arrays["width_m"] = arrays["width_m"] + 1e-9  # finite, well-formed, but not what was written
    np.savez(tmp_path / "edited.npz", **arrays)
    with pytest.raises(CorruptGraspSetError, match=r"edited\.npz: content checksum mismatch"):
        load_grasps(tmp_path / "edited.npz")
    arrays["width_m"][3] = np.nan
    np.savez(tmp_path / "nan.npz", **arrays)
    with caplog.at_level("WARNING", logger="graspbench_core.grasps"):
        assert read_cached_candidates(tmp_path / "nan.npz") is None
    assert not (tmp_path / "nan.npz").exists() and (tmp_path / "nan.npz.corrupt").is_file()
    assert "nan.npz" in caplog.text and "NaN" in caplog.text
    assert read_cached_candidates(tmp_path / "absent.npz") is None
