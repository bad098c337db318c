"""Gripper registry and PyBullet models: the nine real grippers of ../shared/data and the
embedded defaults."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pybullet as pb
import pytest
import trimesh

from graspbench_core.grippers import (
    GRIPPER_NAMES,
    GRIPPERS_ENV,
    check_urdf_meshes,
    get_gripper,
)
from graspbench_core.grippers.display import display_meshes
from graspbench_core.grippers.pybullet_model import _joint_maps, load_gripper
from graspbench_core.meshes import load_object_mesh
from graspbench_core.tolerances import tol

DT_S = 1 / 240
STEPS = 360  # 1.5 s at 240 Hz


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("GRASPBENCH_CACHE", str(tmp_path_factory.getbasetemp() / "gbcache"))
    monkeypatch.delenv(GRIPPERS_ENV, raising=False)


@pytest.fixture
def client():
    c = pb.connect(pb.DIRECT)
    pb.setPhysicsEngineParameter(fixedTimeStep=DT_S, numSolverIterations=100, physicsClientId=c)
    yield c
    pb.disconnect(c)


def _box(client: int, half_extents, mass: float = 0.3) -> int:
    col = pb.createCollisionShape(
        pb.GEOM_BOX, halfExtents=list(half_extents), physicsClientId=client
    )
    body = pb.createMultiBody(mass, col, basePosition=[0, 0, 0], physicsClientId=client)
    pb.changeDynamics(body, -1, lateralFriction=0.5, physicsClientId=client)
    return body


def _close(model, obj: int | None, steps: int = STEPS):
    """Close with the driver, followers slaved every step; stop driving when stalled."""
    model.attach_mount()
    model.drive_close()
    q_prev, still, errors, qs = model.driver_q(), 0, [], []
    span = abs(model.spec.driver_closed_q - model.spec.driver_open_q)
    for i in range(steps):
        model.slave_followers()
        pb.stepSimulation(physicsClientId=model.client)
        jp = model.joint_positions()
        qs.append(jp)
        if i >= 24 and len(jp) > 1:
            errors.append(np.max(np.abs(jp[1:] - model.spec.follower_positions(jp[0]))))
        still = still + 1 if abs(jp[0] - q_prev) < 2e-4 * span else 0
        q_prev = jp[0]
        if still >= 10:
            model.hold_driver()
    return np.array(qs), (max(errors) if errors else 0.0)


def test_unknown_gripper_lists_known_names():
    with pytest.raises(ValueError, match="known grippers: franka, robotiq_2f_85") as exc:
        get_gripper("robotiq_4f")
    for name in GRIPPER_NAMES:
        assert name in str(exc.value)


def test_missing_meshes_are_named(tmp_path, grippers_dir):
    # a burg-layout folder whose franka model lost one of its meshes
    shutil.copytree(grippers_dir / "franka", tmp_path / "franka")
    (tmp_path / "franka" / "meshes" / "finger_vhacd.obj").unlink()
    with pytest.raises(FileNotFoundError, match=r"finger_vhacd\.obj") as exc:
        get_gripper("franka", grippers_dir=tmp_path)
    assert "hand_vhacd.obj" not in str(exc.value)  # only the missing one is named
    with pytest.raises(FileNotFoundError, match=r"robotiq_2f_85.*no model\.urdf"):
        get_gripper("robotiq_2f_85", grippers_dir=tmp_path)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        get_gripper("franka", grippers_dir=tmp_path / "nowhere")


def test_check_urdf_meshes_lists_all_meshes(grippers_dir):
    meshes = check_urdf_meshes(grippers_dir / "robotiq_2f_85" / "model.urdf")
    assert len(meshes) >= 8 and all(p.is_file() for p in meshes)


def test_env_var_selects_asset_folder(monkeypatch, grippers_dir):
    monkeypatch.setenv(GRIPPERS_ENV, str(grippers_dir))
    spec = get_gripper("sawyer")
    assert spec.model_source == "real"
    assert Path(spec.urdf_path) == (grippers_dir / "sawyer" / "model.urdf").resolve()


@pytest.mark.parametrize("name", GRIPPER_NAMES)
def test_real_gripper_loads_opens_closes_on_box(name, grippers_dir, client):
    spec = get_gripper(name, grippers_dir=grippers_dir)
    assert spec.model_source == "real" and spec.n_fingers == len(spec.finger_groups)
    # T_g2base: the base sits tcp_offset behind the TCP along -z, fingers between base and TCP
    assert np.allclose(spec.T_g2base[:3, 3], [0.0, 0.0, -spec.tcp_offset_m], atol=1e-9)
    # width table: open to at least the (capped) maximum, closed to (almost) nothing
    w = np.asarray(spec.width_m)
    assert np.all(np.diff(w) <= 1e-12)
    assert w[0] >= spec.max_width_m - 1e-9 and w[-1] < 0.02
    # the minimum width: what the model closes to plus the margin, never below the global floor
    assert spec.min_width_m == max(tol.min_grasp_width_m, w[-1] + tol.closed_width_margin_m)
    if name == "robotiq_3f":  # closes only to ~16.5 mm at the paper's 0.8 scale
        assert spec.min_width_m > 0.015
    assert spec.max_width_m >= 0.5 * spec.published_max_width_m
    q_half = spec.width_to_driver_q(0.5 * spec.max_width_m)
    assert spec.driver_q_to_width(q_half) == pytest.approx(0.5 * spec.max_width_m, abs=1e-3)

    box_w = 0.6 * spec.max_width_m
    box = _box(client, [box_w / 2, 0.03, 0.04])
    model = load_gripper(spec, client=client, width_m=box_w + 0.02)
    # opened to the asked width, not touching the box yet
    assert spec.driver_q_to_width(model.driver_q()) == pytest.approx(box_w + 0.02, abs=1e-3)
    assert not pb.getClosestPoints(model.body, box, 0.0, physicsClientId=client)
    for link in model.link_to_finger:  # every finger link is between the base and the TCP + 3 cm
        lo, hi = pb.getAABB(model.body, link, physicsClientId=client)
        assert -spec.tcp_offset_m < (lo[2] + hi[2]) / 2 < 0.03
    _, follow_err = _close(model, box)
    fingers = model.fingers_in_contact(box)
    assert fingers == frozenset(range(spec.n_fingers)), fingers
    # the fingers close symmetrically about the TCP: the box is still centred on it
    pos = np.array(pb.getBasePositionAndOrientation(box, physicsClientId=client)[0])
    assert np.linalg.norm(pos) < 0.006, pos
    # the followers moved with the driver (their mimic relation held while closing)
    assert follow_err < 0.2  # rad or m: squeezing loads bend linkages (kinova tips ~0.14 rad)


@pytest.mark.parametrize("name", GRIPPER_NAMES)
def test_followers_move_together_in_free_space(name, grippers_dir, client):
    spec = get_gripper(name, grippers_dir=grippers_dir)
    model = load_gripper(spec, client=client)
    span = abs(spec.driver_closed_q - model.driver_q())
    # long enough to close at the spec's speed (robotiq_3f: 0.1 rad/s over 0.3 rad)
    steps = math.ceil(1.2 * span / spec.closing_speed / DT_S) + 48
    qs, _ = _close(model, None, steps=steps)
    driver_travel = abs(qs[-1, 0] - qs[0, 0])
    assert driver_travel > 0.9 * span
    # until the fingers meet each other (near closed), every follower tracks the driver: its
    # target is set from the driver's position before a step, so it trails the driver by two
    # steps of motion at the closing speed (measured: ratio 1.000-1.002 on all nine models)
    free = np.asarray(spec.driver_q_to_width(qs[:, 0])) > min(0.015, 0.5 * spec.max_width_m)
    free[:12] = False
    assert free.sum() >= 5
    expected = spec.follower_positions(qs[free, 0])
    max_mult = max(abs(f[1]) for f in spec.follower_joints)
    lag_bound = 2.0 * max_mult * spec.closing_speed * DT_S
    assert np.max(np.abs(qs[free, 1:] - expected)) <= 1.05 * lag_bound
    moving = np.abs(np.array([f[1] for f in spec.follower_joints])) > 0
    assert np.all(np.abs(qs[-1, 1:] - qs[0, 1:])[moving] > 0.9 * driver_travel)
    # the jaws end closed as far as the model closes: the width mapping agrees with the joints
    assert spec.driver_q_to_width(qs[-1, 0]) <= min(spec.width_m) + 1e-3


def test_franka_closes_on_real_ycbv_mesh(ycbv_dir, grippers_dir, client):
    mesh = load_object_mesh(ycbv_dir / "models" / "obj_000005.ply")  # mustard bottle
    hull = mesh.convex_hull
    col = pb.createCollisionShape(
        pb.GEOM_MESH, vertices=hull.vertices.tolist(), physicsClientId=client
    )
    obj = pb.createMultiBody(0.3, col, basePosition=[0, 0, 0], physicsClientId=client)
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    thin_axis = int(np.argmin(mesh.extents))
    assert mesh.extents[thin_axis] < spec.max_width_m
    # TCP at the object centre, closing across the thinnest extent, approaching along the middle
    # one (the palm stays outside the bottle)
    x = np.eye(3)[thin_axis]
    z = np.eye(3)[int(np.argsort(mesh.extents)[1])]
    T_w2g = np.eye(4)
    T_w2g[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    T_w2g[:3, 3] = mesh.bounds.mean(axis=0)
    model = load_gripper(spec, client=client, T_w2g=T_w2g)
    assert np.allclose(model.tcp_pose(), T_w2g, atol=1e-6)
    _close(model, obj)
    assert model.fingers_in_contact(obj) == {0, 1}
    width = spec.driver_q_to_width(model.driver_q())
    assert width == pytest.approx(mesh.extents[thin_axis], abs=0.01)


def test_embedded_defaults_without_asset_folder(client):
    sources = {name: get_gripper(name).model_source for name in GRIPPER_NAMES}
    assert sources["franka"] == "packaged" and sources["wsg_50"] == "packaged"
    assert sources["robotiq_2f_85"] == "packaged"  # airo-models is a dependency
    for name in ("robotiq_2f_140", "wsg_32", "ezgripper", "sawyer", "kinova_3f", "robotiq_3f"):
        spec = get_gripper(name)
        assert sources[name] == "approximate" and "approximate" in spec.source
        assert "APPROXIMATE" in Path(spec.urdf_path).read_text()
        # the generated model opens to exactly the published width (width = 2 q)
        assert spec.model_max_width_m == pytest.approx(spec.published_max_width_m, abs=2e-3)


@pytest.mark.parametrize("name", GRIPPER_NAMES)
def test_embedded_gripper_closes_on_box(name, client):
    spec = get_gripper(name)
    box_w = 0.6 * spec.max_width_m
    box = _box(client, [box_w / 2, 0.03, 0.04])
    model = load_gripper(spec, client=client, width_m=box_w + 0.02)
    _close(model, box)
    assert model.fingers_in_contact(box) == frozenset(range(spec.n_fingers))
    pos = np.array(pb.getBasePositionAndOrientation(box, physicsClientId=client)[0])
    assert np.linalg.norm(pos) < 0.01


@pytest.mark.parametrize("asset", ["real", "embedded"])
@pytest.mark.parametrize("name", GRIPPER_NAMES)
def test_display_meshes_match_physics_model(name, asset, grippers_dir, client):
    spec = get_gripper(name, grippers_dir=grippers_dir if asset == "real" else None)
    parts = display_meshes(spec, width_m=spec.max_width_m, max_faces=3000)
    faces = sum(len(m.faces) for _, m in parts)
    if spec.model_source == "approximate":  # one box (12 triangles) per palm and finger
        assert faces == 12 * (1 + spec.n_fingers)
    else:
        assert 200 < faces <= 1.6 * 3000  # the simplifier stops early on convex-part meshes
    opened = _assert_display_matches_physics(spec, parts, spec.max_width_m, client)
    # posed per opening: the display follows the physics model closed too, and the fingers moved
    closed_parts = display_meshes(spec, width_m=0.0)
    closed = _assert_display_matches_physics(spec, closed_parts, 0.0, client)
    moved = [abs(closed[n][0] - opened[n][0]) for n in spec.finger_links if n in opened]
    assert moved and max(moved) > 0.25 * (spec.max_width_m - min(spec.width_m)), moved


def _assert_display_matches_physics(spec, parts, width_m: float, client: int):
    """Every link's visual lies where its collision shape is, in the PyBullet model at the same
    opening with its TCP at the origin (PyBullet's AABBs are loose: compare centres, and
    containment; links without a collision shape have no AABB to compare). Returns the
    display mesh centre per link."""
    model = load_gripper(spec, client=client, width_m=width_m)
    _, links = _joint_maps(model.body, client)
    by_link: dict[str, list[trimesh.Trimesh]] = {}
    for link_name, mesh in parts:
        by_link.setdefault(link_name, []).append(mesh)
    centres = {}
    for link_name, meshes in by_link.items():
        mesh = trimesh.util.concatenate(meshes)
        centres[link_name] = mesh.bounds.mean(axis=0)
        if not pb.getCollisionShapeData(model.body, links[link_name], physicsClientId=client):
            continue  # e.g. robotiq_2f_140's inner fingers: visual only (the pads collide)
        lo, hi = (
            np.array(v) for v in pb.getAABB(model.body, links[link_name], physicsClientId=client)
        )
        assert np.allclose(centres[link_name], (lo + hi) / 2, atol=0.008), (link_name, width_m)
        assert np.all(mesh.bounds[0] > lo - 0.008) and np.all(mesh.bounds[1] < hi + 0.008), (
            link_name,
            width_m,
        )
    model.remove()
    return centres


@pytest.mark.parametrize("name", ["kinova_3f", "robotiq_3f"])
def test_three_finger_thumb_on_minus_x(name, grippers_dir, client):
    """The sampler's pinch convention: thumb alone on -x, the pair side by side on +x."""
    for spec in (get_gripper(name, grippers_dir=grippers_dir), get_gripper(name)):
        model = load_gripper(spec, client=client)
        centres = []
        for group in model.finger_link_groups:
            boxes = [pb.getAABB(model.body, j, physicsClientId=client) for j in group]
            lo = np.min([b[0] for b in boxes], axis=0)
            hi = np.max([b[1] for b in boxes], axis=0)
            centres.append((lo + hi) / 2)
        centres = np.array(centres)
        minus = centres[centres[:, 0] < 0]
        plus = centres[centres[:, 0] > 0]
        assert len(minus) == 1 and len(plus) == 2, (spec.model_source, centres)
        assert abs(minus[0, 1]) < 0.01 and plus[0, 1] * plus[1, 1] < 0
        model.remove()


def test_pybullet_link_warnings_go_to_the_log_not_stdout(monkeypatch, capfd, caplog) -> None:
    """The packaged 2F-85 (airo-models) has links without inertials: PyBullet's C++ warnings
    about them reach the log only, not the terminal."""
    import logging

    monkeypatch.delenv(GRIPPERS_ENV, raising=False)
    caplog.set_level(logging.DEBUG, logger="graspbench_core.native_output")
    spec = get_gripper("robotiq_2f_85")
    assert spec.model_source != "approximate"
    print("before", flush=True)
    client = pb.connect(pb.DIRECT)
    try:
        load_gripper(spec, client=client)
    finally:
        pb.disconnect(client)
    print("after", flush=True)
    out = capfd.readouterr().out
    assert "No inertial data" not in out and "b3Warning" not in out
    assert "before" in out and "after" in out  # Python's own stdout is untouched
    assert any("No inertial data" in r.getMessage() for r in caplog.records)


APPROXIMATE = ("robotiq_2f_140", "wsg_32", "ezgripper", "sawyer", "kinova_3f", "robotiq_3f")


@pytest.mark.parametrize("name", APPROXIMATE)
def test_approximate_model_is_built_from_the_spec_geometry(name):
    """The generated palm and fingers are exactly where the sampler's pre-filter assumes them
    (``palm_*_m`` / ``finger_*_m`` of the spec), posed by PyBullet's own kinematics."""
    spec = get_gripper(name)
    assert spec.model_source == "approximate" and spec.palm_depth_m > 0
    parts = dict(display_meshes(spec, width_m=spec.max_width_m))  # one box per link
    palm = parts["palm"].bounds
    np.testing.assert_allclose(palm[1, 2], -spec.palm_depth_m, atol=1e-6)  # the front face
    np.testing.assert_allclose(palm[0, 2], -spec.tcp_offset_m, atol=1e-6)  # back to the base
    np.testing.assert_allclose(palm[1, :2], [spec.palm_half_x_m, spec.palm_half_y_m], atol=1e-6)
    np.testing.assert_allclose(palm[0, :2], [-spec.palm_half_x_m, -spec.palm_half_y_m], atol=1e-6)
    pair_y = 0.5 * spec.finger_spacing_m
    for link in spec.finger_links:
        b = parts[link].bounds
        # from the palm face to the TCP plane, the inner face at max_width / 2, pad as wide
        np.testing.assert_allclose(b[:, 2], [-spec.palm_depth_m, 0.0], atol=1e-6)
        inner = b[0, 0] if b[0, 0] > 0 else b[1, 0]
        np.testing.assert_allclose(abs(inner), 0.5 * spec.max_width_m, atol=1e-6)
        np.testing.assert_allclose(b[1, 1] - b[0, 1], 2 * spec.finger_half_width_m, atol=1e-6)
        centre_y = b[:, 1].mean()
        expected_y = 0.0 if (spec.n_fingers == 2 or b[0, 0] < 0) else pair_y
        np.testing.assert_allclose(abs(centre_y), expected_y, atol=1e-6)


def test_changed_generator_writes_a_new_cached_model(monkeypatch):
    """Generated URDFs are named by their content hash (generator version included): a changed
    generator never reuses a stale cached file, and the spec's urdf_hash tells them apart."""
    from graspbench_core.grippers import urdf_models as grippers

    old = get_gripper("wsg_32")
    assert Path(old.urdf_path).name == f"wsg_32_approximate_{old.urdf_hash}.urdf"
    monkeypatch.setattr(grippers, "GENERATOR_VERSION", grippers.GENERATOR_VERSION + 1)
    new = get_gripper("wsg_32")
    assert new.urdf_path != old.urdf_path and new.urdf_hash != old.urdf_hash
    assert Path(old.urdf_path).is_file() and Path(new.urdf_path).is_file()
    text = Path(new.urdf_path).read_text()
    assert f"generator v{grippers.GENERATOR_VERSION}" in text
    # the palm / finger numbers are part of the content too
    from graspbench_core.grippers import spec as facts

    monkeypatch.setattr(
        facts, "_GEOMETRY", {**facts._GEOMETRY, "wsg_32": (0.06, 0.073, 0.021, 0.018, 0.0)}
    )
    moved = get_gripper("wsg_32")
    assert moved.palm_depth_m == 0.06 and moved.urdf_path != new.urdf_path


def test_config_without_a_configured_gripper_in_its_asset_folder_is_refused(
    tmp_path, ycbv_dir, grippers_dir
):
    """get_gripper(name, grippers_dir=...) has no fallback model, so the config says so."""
    import os

    from graspbench_core.config import ConfigError, load_config
    from tests.test_config import OBJECTS, write

    os.symlink(ycbv_dir, tmp_path / "data")
    recon = tmp_path / "recon" / "recon_a"
    recon.mkdir(parents=True)
    for obj in OBJECTS:
        os.symlink(ycbv_dir / "models" / f"obj_{obj:06d}.ply", recon / f"obj_{obj:06d}.ply")
    assets = tmp_path / "assets"
    assets.mkdir()
    os.symlink(grippers_dir / "franka", assets / "franka")  # robotiq_2f_85 is missing
    header = 'grippers = ["franka", "robotiq_2f_85"]\n'
    path = write(tmp_path, **{header: header + f'gripper_assets = "{assets}"\n'})
    with pytest.raises(ConfigError, match=r"gripper_assets: .*no model for robotiq_2f_85") as exc:
        load_config(path)
    assert str(assets / "robotiq_2f_85" / "model.urdf") in str(exc.value)
    assert "franka" not in str(exc.value).split("no model for")[1].split("(")[0]
    with pytest.raises(FileNotFoundError, match=r"robotiq_2f_85.*no model\.urdf"):
        get_gripper("robotiq_2f_85", grippers_dir=assets)  # what the run would have hit
