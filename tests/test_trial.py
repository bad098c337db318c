"""The physics trial and the two stages, on real grippers (../shared/data) and real meshes."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import asdict, replace

import numpy as np
import pytest
import trimesh

from graspbench_core.grasps import GraspSet, save_grasps
from graspbench_core.grippers import GRIPPER_NAMES, GRIPPERS_ENV, get_gripper
from graspbench_core.meshes import load_object_mesh, mesh_content_hash
from graspbench_core.physics_world import convex_decomposition
from graspbench_core.sampling import sample_antipodal_grasps
from graspbench_core.stages import build_library, evaluate_instance
from graspbench_core.tolerances import tol
from graspbench_core.transforms import make_transform
from graspbench_core.trial import run_trial
from graspbench_core.trial_recording import TrialRecording
from graspbench_core.trial_settings import TrialSettings, reference_settings
from graspbench_core.vocabulary import PHASES

PARALLEL = [n for n in GRIPPER_NAMES if get_gripper(n).n_fingers == 2]
R_DOWN = np.diag([1.0, -1.0, -1.0])
"""Approach from above (z_g = -z_w), closing along world x."""


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("GRASPBENCH_CACHE", str(tmp_path_factory.getbasetemp() / "gbcache"))
    monkeypatch.delenv(GRIPPERS_ENV, raising=False)


def _box_for(spec) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=[0.6 * spec.max_width_m, 0.05, 0.08])


def _top_grasp(offset_w=(0.0, 0.0, 0.0)) -> np.ndarray:
    return make_transform(R_DOWN, offset_w)


def test_parallel_gripper_list_is_the_seven():
    assert [n for n in GRIPPER_NAMES if n not in ("kinova_3f", "robotiq_3f")] == PARALLEL


@pytest.mark.parametrize("name", PARALLEL)
def test_centred_box_grasp_succeeds(name, grippers_dir):
    spec = get_gripper(name, grippers_dir=grippers_dir)
    box = _box_for(spec)
    r = run_trial(spec, box, np.eye(4), _top_grasp(), 0.6 * spec.max_width_m)
    assert r.outcome == "success", r
    assert r.phase in ("lift", "hold") and r.n_fingers_in_contact == 2
    assert r.displacement_m < tol.slip_translation_m
    assert 0 < r.step_time_s < r.wall_time_s


def test_reference_protocol_agrees_on_centred_grasp(grippers_dir):
    spec = get_gripper("robotiq_2f_85", grippers_dir=grippers_dir)
    box = _box_for(spec)
    fast = run_trial(spec, box, np.eye(4), _top_grasp(), 0.05)
    ref = run_trial(spec, box, np.eye(4), _top_grasp(), 0.05, settings=reference_settings())
    assert fast.outcome == ref.outcome == "success"
    s = TrialSettings()
    assert ref.n_steps == s.max_steps and ref.phase == "hold"
    assert fast.n_steps < s.max_steps / 3
    # the inspector's progress bar runs to the longest a trial can simulate: the reference's
    assert ref.sim_time_s == pytest.approx(s.max_sim_time_s, abs=s.time_step_s)


def test_grasp_beside_the_object_is_no_contact(grippers_dir):
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    r = run_trial(spec, _box_for(spec), np.eye(4), _top_grasp((0.0, 0.10, 0.0)), 0.047)
    assert (r.outcome, r.phase, r.n_fingers_in_contact) == ("no_contact", "close", 0)


def test_tcp_inside_the_object_is_collision(grippers_dir):
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    # the TCP at the centre of a box wider than the opening: the fingers hit it on the way in
    wide = trimesh.creation.box(extents=[2.0 * spec.max_width_m, 0.05, 0.08])
    r = run_trial(spec, wide, np.eye(4), _top_grasp(), spec.max_width_m)
    assert (r.outcome, r.phase, r.n_steps) == ("collision", "approach", 0)
    assert "inside the object by" in r.reason and "mm before the target" in r.reason
    # the TCP pushed 10 cm down through a graspable box: the palm ends inside it
    r = run_trial(spec, _box_for(spec), np.eye(4), _top_grasp((0.0, 0.0, -0.10)), 0.047)
    assert (r.outcome, r.phase, r.n_steps) == ("collision", "approach", 0)


@pytest.mark.parametrize("name", ["robotiq_2f_85", "wsg_32"])
def test_slippery_object_slips(name, grippers_dir):
    spec = get_gripper(name, grippers_dir=grippers_dir)
    w = 0.6 * spec.max_width_m
    slippery = TrialSettings(object_friction=0.01)
    r = run_trial(spec, _box_for(spec), np.eye(4), _top_grasp(), w, settings=slippery)
    # held while closing (gravity off), lost under gravity
    assert r.outcome == "slipped" and r.phase in ("lift", "hold"), r
    held = run_trial(spec, _box_for(spec), np.eye(4), _top_grasp(), w)
    assert held.outcome == "success"  # the same grasp with friction 0.5


def test_recording_is_deterministic_and_ordered(grippers_dir, tmp_path):
    spec = get_gripper("wsg_50", grippers_dir=grippers_dir)
    box = _box_for(spec)
    a = run_trial(spec, box, np.eye(4), _top_grasp(), 0.06, record=True)
    # another trial in between, in the same (reused) world
    run_trial(spec, box, np.eye(4), _top_grasp((0.0, 0.1, 0.0)), 0.06)
    b = run_trial(spec, box, np.eye(4), _top_grasp(), 0.06, record=True)
    assert a.outcome == "success"
    assert (a.outcome, a.phase, a.n_steps, a.displacement_m) == (
        b.outcome,
        b.phase,
        b.n_steps,
        b.displacement_m,
    )
    ra, rb = a.recording, b.recording
    assert len(ra) > 10 and ra.phase == rb.phase
    for f in ("t_s", "T_w2g", "joint_q", "T_w2o"):
        assert np.array_equal(getattr(ra, f), getattr(rb, f)), f
    # time ordered, phases in protocol order, all of spawn..lift visited
    assert np.all(np.diff(ra.t_s) >= 0)
    order = [PHASES.index(p) for p in ra.phase]
    assert order == sorted(order)
    assert {"spawn", "approach", "close", "lift"} <= set(ra.phase)
    # the jaws close during "close" and the object rises with the gripper during "lift"
    ph = np.array(ra.phase)
    rise_g = ra.T_w2g[-1, 2, 3] - ra.T_w2g[ph == "lift"][0, 2, 3]
    rise_o = ra.T_w2o[-1, 2, 3] - ra.T_w2o[ph == "lift"][0, 2, 3]
    assert rise_g > 0.0 and rise_o == pytest.approx(rise_g, abs=0.001)
    # the full-length protocol lifts the whole way, and the object comes along
    full = run_trial(
        spec, box, np.eye(4), _top_grasp(), 0.06, record=True, settings=reference_settings()
    ).recording
    lift_h = TrialSettings().lift_height_m
    k = full.phase.index("lift")
    assert full.T_w2g[-1, 2, 3] - full.T_w2g[k, 2, 3] == pytest.approx(lift_h, abs=0.005)
    assert full.T_w2o[-1, 2, 3] - full.T_w2o[k, 2, 3] == pytest.approx(lift_h, abs=0.01)
    assert full.phase[-1] == "hold" and np.all(np.diff(full.t_s) >= 0)
    assert ra.joint_q[ph == "close"][-1, 0] != ra.joint_q[ph == "close"][0, 0]
    # JSON round trip
    path = ra.save_json(tmp_path / "rec.json")
    back = TrialRecording.from_json_dict(json.loads(path.read_text()))
    assert np.array_equal(back.T_w2o, ra.T_w2o) and back.phase == ra.phase


def test_frames_stream_while_the_trial_runs_and_a_callback_can_cancel(grippers_dir):
    spec = get_gripper("wsg_50", grippers_dir=grippers_dir)
    box = _box_for(spec)
    streamed = []
    a = run_trial(spec, box, np.eye(4), _top_grasp(), 0.06, on_frame=streamed.append)
    rec = a.recording  # on_frame implies a recording: the streamed frames are exactly its rows
    assert a.outcome == "success" and len(streamed) == len(rec) > 10
    assert [f.phase for f in streamed] == list(rec.phase)
    # one frame type: the recording's frames are the streamed ones
    assert [f.t_s for f in rec.frames()] == [f.t_s for f in streamed]
    pairs = zip(rec.frames(), streamed, strict=True)
    assert all(np.array_equal(a.joint_q, b.joint_q) for a, b in pairs)
    for k, frame in enumerate(streamed):
        assert frame.t_s == rec.t_s[k]
        assert np.array_equal(frame.T_w2g, rec.T_w2g[k])
        assert np.array_equal(frame.T_w2o, rec.T_w2o[k])

    class StopError(Exception):
        pass

    def stop_at_close(frame):
        if frame.phase == "close":
            raise StopError

    with pytest.raises(StopError):
        run_trial(spec, box, np.eye(4), _top_grasp(), 0.06, on_frame=stop_at_close)
    # The cancelled trial leaves nothing behind: the same world gives the same result again.
    b = run_trial(spec, box, np.eye(4), _top_grasp(), 0.06, record=True)
    assert (b.outcome, b.n_steps) == (a.outcome, a.n_steps)
    assert np.array_equal(b.recording.T_w2o, rec.T_w2o)


def _est_run(spec, box, err_m, *, record=False):
    T_w2o_gt = make_transform(None, (0.3, -0.2, 0.1))  # not at the origin: frames must chain
    T_w2o_est = T_w2o_gt @ make_transform(None, err_m)
    T_o2g = _top_grasp()
    return (
        run_trial(spec, box, T_w2o_gt, T_w2o_est @ T_o2g, 0.6 * spec.max_width_m, record=record),
        T_w2o_gt,
        T_w2o_est,
    )


def test_pose_error_few_mm_keeps_grasp_5cm_loses_it(grippers_dir):
    spec = get_gripper("robotiq_2f_85", grippers_dir=grippers_dir)
    box = _box_for(spec)
    small, *_ = _est_run(spec, box, (0.0, 0.003, 0.0))
    large, *_ = _est_run(spec, box, (0.0, 0.05, 0.0))
    assert small.outcome == "success"
    assert large.outcome != "success" and large.outcome == "no_contact"


def test_physics_body_is_at_the_true_pose_in_an_estimated_pose_run(grippers_dir):
    """The published mistake places the body at the estimate, which makes the 5 cm error of the
    previous test invisible; here the object starts exactly at the true pose."""
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    r, T_w2o_gt, T_w2o_est = _est_run(spec, _box_for(spec), (0.0, 0.05, 0.0), record=True)
    rec = r.recording
    assert np.allclose(rec.T_w2o[0], T_w2o_gt, atol=1e-9)
    assert not np.allclose(rec.T_w2o[0], T_w2o_est, atol=1e-3)
    # while the gripper goes to the estimated grasp pose
    first_close = rec.phase.index("close")
    assert np.allclose(rec.T_w2g[first_close], T_w2o_est @ _top_grasp(), atol=1e-3)


def test_bad_inputs_give_error_with_reason(grippers_dir):
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    box = _box_for(spec)
    nan = _top_grasp()
    nan[0, 3] = np.nan
    r = run_trial(spec, box, np.eye(4), nan, 0.047)
    assert r.outcome == "error" and "NaN" in r.reason
    shear = _top_grasp()
    shear[0, 1] = 0.3
    r = run_trial(spec, box, np.eye(4), shear, 0.047)
    assert r.outcome == "error" and "orthonormal" in r.reason
    # an estimate 5 m off is not an error: the fingers close on nothing (PROTOCOL.md)
    r = run_trial(spec, box, np.eye(4), _top_grasp((5.0, 0.0, 0.0)), 0.047)
    assert r.outcome == "no_contact" and "5.00 m from the object" in r.reason
    r = run_trial(spec, box, np.eye(4), _top_grasp(), float("nan"))
    assert r.outcome == "error" and "width_m" in r.reason
    with pytest.raises(ValueError, match="object_friction"):
        TrialSettings(object_friction=-1)
    with pytest.raises(ValueError, match="no triangle faces"):
        convex_decomposition(trimesh.Trimesh(), name="empty.ply")


def test_blow_up_is_error_and_the_batch_goes_on(grippers_dir):
    """A physics blow-up (object faster than ``explode_speed_m_s``) ends the trial as ``error``
    with its reason; a batch keeps going. A real blow-up cannot be provoked reliably, so the
    threshold is lowered until the first push of the closing fingers counts as one."""
    spec = get_gripper("robotiq_2f_85", grippers_dir=grippers_dir)
    box = _box_for(spec)
    touchy = TrialSettings(explode_speed_m_s=1e-4)
    r = run_trial(spec, box, np.eye(4), _top_grasp(), 0.05, settings=touchy)
    assert (r.outcome, r.phase) == ("error", "close") and "blow-up" in r.reason
    grasps = GraspSet(
        T_o2g=np.stack([_top_grasp(), _top_grasp((0.0, 0.1, 0.0))]),
        width_m=np.array([0.05, 0.05]),
        contacts_m=np.zeros((2, 2, 3)),
        gripper=spec.name,
        mesh_hash=mesh_content_hash(box),
    )
    lib = build_library(box, spec, grasps, settings=touchy)
    assert lib.outcomes == ("error", "no_contact") and lib.S_gen == 0.0
    assert build_library(box, spec, grasps).outcomes == ("success", "no_contact")


@pytest.fixture(scope="module")
def tuna_can(ycbv_dir):
    return load_object_mesh(ycbv_dir / "models" / "obj_000006.ply")


def test_build_library_and_evaluate_instance_on_real_mesh(tuna_can, grippers_dir):
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    grasps = sample_antipodal_grasps(
        tuna_can, spec, n_candidates=8, seed=3, mesh_units="m", collision_free=True
    )
    # one candidate is moved 5 m away: no_contact (not an error), and the batch goes on
    T = np.array(grasps.T_o2g)
    T[0, :3, 3] += [5.0, 0.0, 0.0]
    grasps = replace(grasps, T_o2g=T)
    lib = build_library(tuna_can, spec, grasps)
    assert len(lib.outcomes) == len(grasps) and lib.outcomes[0] == "no_contact"
    assert "close on nothing" in lib.results[0].reason
    assert set(lib.outcomes) <= {"success", "slipped", "no_contact", "collision", "error"}
    ok = [i for i, o in enumerate(lib.outcomes) if o == "success"]
    assert lib.library_ids.tolist() == ok and len(ok) >= 3
    assert lib.S_gen == pytest.approx(len(ok) / len(grasps))
    assert np.array_equal(lib.library.T_o2g, grasps.T_o2g[ok])

    # a real GT pose of the camera frame; estimate == truth -> exactly the same outcomes
    T_w2c = make_transform(None, (0.0, 0.0, 0.5))
    T_c2o = make_transform(np.diag([1.0, -1.0, -1.0]), (0.02, -0.01, 0.6))
    same = evaluate_instance(
        lib.library, T_w2c, T_c2o, T_c2o, tuna_can, spec, library_ids=lib.library_ids
    )
    assert len(same.G_gt) >= 1
    assert same.est_outcomes == tuple("success" for _ in same.G_gt) and same.S_est == 1.0
    # a 6 cm error: the linkage keeps library id -> gt -> est
    T_c2o_est = T_c2o @ make_transform(None, (0.0, 0.0, 0.06))
    off = evaluate_instance(
        lib.library, T_w2c, T_c2o, T_c2o_est, tuna_can, spec, library_ids=lib.library_ids
    )
    link = off.linkage()
    assert [i for i, *_ in link] == lib.library_ids.tolist()
    for _i, gt, est in link:
        assert (est is None) == (gt != "success")
    assert off.S_est < 1.0
    assert mesh_content_hash(tuna_can) == grasps.mesh_hash
    other = get_gripper("wsg_50", grippers_dir=grippers_dir)
    with pytest.raises(
        ValueError, match="planned for gripper 'franka', asked to run with 'wsg_50'"
    ):
        evaluate_instance(lib.library, T_w2c, T_c2o, T_c2o, tuna_can, other)


def test_cli_trial_json_and_record(tmp_path, grippers_dir):
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    box = _box_for(spec)
    mesh_path = tmp_path / "box.ply"
    box.export(mesh_path)
    grasps = GraspSet(
        T_o2g=_top_grasp()[None],
        width_m=np.array([0.047]),
        contacts_m=np.array([[[-0.0235, 0.0, 0.0], [0.0235, 0.0, 0.0]]]),
        gripper="franka",
        mesh_hash=mesh_content_hash(box),
    )
    gpath = save_grasps(grasps, tmp_path / "g.npz")
    main = "import sys; from graspbench_core.cli import main; sys.exit(main())"
    base = [sys.executable, "-c", main, "trial", "--mesh", str(mesh_path)]
    base += ["--mesh-units", "m", "--gripper", "franka", "--grippers", str(grippers_dir)]
    base += ["--grasps", str(gpath), "--grasp-id", "0"]
    out = subprocess.run(
        [*base, "--json", "--record", str(tmp_path / "rec.json")],
        capture_output=True,
        text=True,
        check=True,
    )
    d = json.loads(out.stdout)  # all of stdout is the one JSON object
    assert d["outcome"] == "success" and d["grasp_id"] == 0 and d["n_steps"] > 0
    rec = json.loads((tmp_path / "rec.json").read_text())
    assert rec["format"] == "graspbench.TrialRecording" and len(rec["t_s"]) > 10
    out = subprocess.run(
        [*base, "--pose-error", "0 50 0 0 0 0"], capture_output=True, text=True, check=True
    )
    assert "no_contact" in out.stdout and "phase close" in out.stdout
    bad = subprocess.run([*base, "--pose-error", "1 2 3"], capture_output=True, text=True)
    assert bad.returncode == 1 and "six numbers" in bad.stderr


@pytest.mark.parametrize(
    ("name", "n", "ids"),
    [
        # the ones that changed with the trials before them, and one that never did
        ("franka", 60, [13, 22, 28, 34, 55, 56]),
        ("wsg_32", 30, [5, 8, 16, 22, 28, 29]),
    ],
)
def test_a_trial_does_not_depend_on_the_trials_before_it(name, n, ids, ycbv_dir, grippers_dir):
    """The reused world gives each grasp the result of a freshly built world, in any order.

    PyBullet's ``restoreState`` alone leaves the previous trial's contacts behind: on the mug
    (a compound convex decomposition) 11 of 60 franka candidates changed result (4 their
    outcome) with the trials run before; the WSG 32's own jaw-to-jaw contacts did the same to
    9 of 30 until the reset flushed them too.
    """
    from graspbench_core.physics_world import clear_world_cache

    mug = load_object_mesh(ycbv_dir / "models" / "obj_000014.ply")
    spec = get_gripper(name, grippers_dir=grippers_dir)
    # the collision-free set these ids were chosen in (unfiltered, most would end at the approach)
    grasps = sample_antipodal_grasps(mug, spec, n_candidates=n, seed=0, collision_free=True)

    def key(k: int) -> tuple:
        r = run_trial(spec, mug, np.eye(4), grasps.T_o2g[k], grasps.width_m[k])
        d = r.displacement_m  # NaN when the object was never held
        return r.outcome, r.phase, r.n_steps, round(d, 9) if np.isfinite(d) else None

    clear_world_cache()
    forward = {k: key(k) for k in ids}
    backward = {k: key(k) for k in reversed(ids)}
    fresh = {}
    for k in ids:
        clear_world_cache()
        fresh[k] = key(k)
    assert forward == fresh
    assert backward == fresh
    assert len({v[0] for v in fresh.values()}) >= 2, "the candidates should not all end alike"


def test_a_flat_mesh_is_a_clear_error_and_the_batch_goes_on(grippers_dir, tmp_path):
    """A planar mesh has no volume: V-HACD would not return on it, so it is refused up front,
    naming the file, and every trial of a batch on it ends as ``error`` at once."""
    square = trimesh.Trimesh(
        vertices=[[0, 0, 0], [0.05, 0, 0], [0.05, 0.05, 0], [0, 0.05, 0]],
        faces=[[0, 1, 2], [0, 2, 3]],
    )
    path = tmp_path / "flat.ply"
    square.export(path)
    with pytest.raises(ValueError, match=r"flat.ply: the mesh is flat \(0 mm thick"):
        load_object_mesh(path, file_units="m")  # refused when read
    flat = square.copy()
    flat.metadata["file_path"] = str(path)
    with pytest.raises(ValueError, match=r"flat.ply: the mesh is flat \(0 mm thick"):
        convex_decomposition(flat, name=str(path))
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    grasps = GraspSet(
        T_o2g=np.stack([_top_grasp(), _top_grasp((0.0, 0.01, 0.0))]),
        width_m=np.array([0.03, 0.03]),
        contacts_m=np.zeros((2, 2, 3)),
        gripper=spec.name,
        mesh_hash=mesh_content_hash(flat),
    )
    t0 = time.perf_counter()
    lib = build_library(flat, spec, grasps)
    assert time.perf_counter() - t0 < 10.0  # refused, not decomposed
    assert lib.outcomes == ("error", "error")
    assert all("flat.ply: the mesh is flat" in r.reason for r in lib.results)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("solver_iterations", 0, "an integer >= 1"),
        ("lost_check_every_steps", 0, "an integer >= 1"),
        ("hold_time_s", -1.0, "a number >= 0"),
        ("lift_height_m", float("nan"), "a number >= 0"),
        ("slip_translation_m", 0.0, "a positive number"),
        ("contact_distance_m", -1e-3, "a positive number"),
    ],
)
def test_trial_settings_refuse_bad_values(field, value, message):
    with pytest.raises(ValueError, match=rf"TrialSettings.{field}: expected {message}"):
        TrialSettings(**{field: value})


def test_trial_tolerances_are_settings_with_the_tolerances_as_defaults():
    s = TrialSettings()
    for name in ("contact_distance_m", "penetration_depth_m", "slip_translation_m"):
        assert getattr(s, name) == getattr(tol, name)
    loose = TrialSettings(slip_translation_m=0.5)
    assert loose != s and asdict(loose)["slip_translation_m"] == 0.5


def test_whole_lift_runs_the_lift_and_hold_with_the_same_outcome(grippers_dir):
    """``early_lift_end=False`` keeps the fast close but lifts the whole way (the inspector's
    replays); the default fast trial decides a centred box grasp a millimetre or two up."""
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    box = _box_for(spec)
    fast = run_trial(spec, box, np.eye(4), _top_grasp(), 0.047, record=True)
    whole = run_trial(
        spec, box, np.eye(4), _top_grasp(), 0.047, record=True,
        settings=TrialSettings(early_lift_end=False),
    )  # fmt: skip
    assert fast.outcome == whole.outcome == "success"
    assert fast.phase == "lift" and whole.phase == "hold"
    rise = [r.recording.T_w2g[-1][2, 3] - _top_grasp()[2, 3] for r in (fast, whole)]
    assert 0.0 < rise[0] < 0.02
    assert rise[1] == pytest.approx(TrialSettings().lift_height_m, abs=2e-3)
    assert whole.n_steps > fast.n_steps


def test_the_physical_object_is_the_mesh_not_an_inflated_hull(ycbv_dir):
    """V-HACD's voxel hulls stand 2-4 mm proud of a scan; the refitted decomposition is built
    from the mesh's own vertices: same extents, and every vertex is inside the union."""
    from graspbench_core.physics_world import _read_obj_hulls

    mug = load_object_mesh(ycbv_dir / "models" / "obj_000014.ply")
    hulls = [trimesh.convex.convex_hull(v) for v in _read_obj_hulls(convex_decomposition(mug))]
    assert len(hulls) > 1  # the handle's hole stays open
    union = trimesh.util.concatenate(hulls)
    np.testing.assert_allclose(union.bounds, mug.bounds, atol=1e-6)
    _, d, _ = trimesh.proximity.closest_point(mug, union.vertices)
    assert d.max() < 1e-6  # hull vertices are mesh vertices
    X = np.asarray(mug.vertices)
    outside = np.full(len(X), np.inf)
    for h in hulls:
        n, p0 = h.face_normals, h.triangles[:, 0]
        outside = np.minimum(outside, np.max(X @ n.T - np.einsum("ij,ij->i", n, p0), axis=1))
    assert outside.max() < 1e-6


def test_refit_drops_degenerate_hulls_and_keeps_every_vertex():
    from graspbench_core.physics_world import refit_hulls

    cube = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], float) * 0.01
    flat = cube[cube[:, 2] == 0]
    inflated = (cube - 0.005) * 1.2 + 0.005  # a V-HACD-like hull, 1 mm proud on every side
    hulls = refit_hulls([flat, inflated], cube)
    assert len(hulls) == 1
    np.testing.assert_allclose(hulls[0].bounds, [[0, 0, 0], [0.01, 0.01, 0.01]], atol=1e-12)
    with pytest.raises(ValueError, match="every V-HACD hull is degenerate"):
        refit_hulls([flat], cube)


def test_concurrent_decompositions_of_one_mesh_in_threads_agree(tmp_path, monkeypatch):
    """The inspector's thread workers decompose a mesh nobody has cached yet at the same time
    (a background evaluation and a Run trial click): each gets the one cached file (they used
    to share a temporary file, and one failed with "produced no hulls")."""
    import threading

    monkeypatch.setenv("GRASPBENCH_CACHE", str(tmp_path / "fresh"))
    mesh = trimesh.creation.annulus(r_min=0.02, r_max=0.04, height=0.03)  # not convex
    out: list[object] = []

    def work() -> None:
        try:
            out.append(convex_decomposition(mesh, name="annulus"))
        except Exception as exc:  # collected for the assertion
            out.append(exc)

    threads = [threading.Thread(target=work) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(out) == 8 and all(not isinstance(o, Exception) for o in out), out
    assert len({str(o) for o in out}) == 1
    assert "\nv " in "\n" + out[0].read_text()


def test_staged_near_query_gives_the_same_trials_as_one_wide_query(ycbv_dir, grippers_dir):
    """``near_query="staged"`` (1 cm, 5 cm, then ``far_from_object_m``) is an exact speed-up:
    the same outcome, phase, steps, motion and reason as the single 0.5 m query, on real
    candidates and on targets that only the 5 cm, the 0.5 m or no query reaches."""
    from graspbench_core.trial import NEAR_QUERY_RADII_M

    mug = load_object_mesh(ycbv_dir / "models" / "obj_000014.ply")
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    grasps = sample_antipodal_grasps(mug, spec, n_candidates=10, seed=0, collision_free=True)
    poses = list(grasps.T_o2g)
    widths = list(grasps.width_m)
    for dy in (0.03, 0.2, 1.0):  # beside the mug: reached at 5 cm, at 0.5 m, never
        T = grasps.T_o2g[0].copy()
        T[:3, 3] += dy * T[:3, 1]
        poses.append(T)
        widths.append(grasps.width_m[0])
    assert NEAR_QUERY_RADII_M[-1] < TrialSettings().far_from_object_m

    def key(T, w, mode):
        r = run_trial(spec, mug, np.eye(4), T, w, settings=TrialSettings(near_query=mode))
        d = r.displacement_m
        return r.outcome, r.phase, r.n_steps, r.reason, d if np.isfinite(d) else None

    single = [key(T, w, "single") for T, w in zip(poses, widths, strict=True)]
    staged = [key(T, w, "staged") for T, w in zip(poses, widths, strict=True)]
    assert staged == single
    assert {k[0] for k in single} >= {"success", "no_contact"}
    with pytest.raises(ValueError, match=r"TrialSettings\.near_query"):
        TrialSettings(near_query="wide")  # type: ignore[arg-type]


def test_a_can_sliding_in_a_three_finger_hand_is_judged_at_the_end_as_the_reference_does(
    ycbv_dir, grippers_dir
):
    """The Robotiq 3F lets the tuna can slide ~30 mm during the lift, one
    finger losing it for a moment, and holds it again by the end. The reference protocol
    (judged only at the end) says ``success``; the fast one used to stop at the first moment
    under two fingers (``early_drop="fewer_than_two_fingers"``) and say ``slipped``. It now
    stops early only when the object is clear of the gripper, which a real drop reaches in a
    few steps."""
    can = load_object_mesh(ycbv_dir / "models" / "obj_000006.ply")
    spec = get_gripper("robotiq_3f", grippers_dir=grippers_dir)
    grasps = sample_antipodal_grasps(can, spec, n_candidates=100, seed=0, mesh_units="m")

    def run(i, settings):
        return run_trial(
            spec, can, np.eye(4), grasps.T_o2g[i], grasps.width_m[i], settings=settings
        )

    before = TrialSettings(early_drop="fewer_than_two_fingers")
    # grasp 1: slides, is held again
    old, new, ref = run(1, before), run(1, TrialSettings()), run(1, reference_settings())
    assert (old.outcome, new.outcome, ref.outcome) == ("slipped", "success", "success")
    assert "touch it" in old.reason and new.displacement_m > 0.02  # it did slide in the hand
    # grasp 5: a real drop, called early by both rules and at the end by the reference
    old, new, ref = run(5, before), run(5, TrialSettings()), run(5, reference_settings())
    assert old.outcome == new.outcome == ref.outcome == "slipped"
    assert "no part of the gripper within 20 mm" in new.reason
    assert new.n_steps < ref.n_steps / 3
    with pytest.raises(ValueError, match=r"TrialSettings\.early_drop"):
        TrialSettings(early_drop="never")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"TrialSettings\.dropped_clearance_m"):
        TrialSettings(dropped_clearance_m=0.0)
    with pytest.raises(ValueError, match=r"dropped_clearance_m: expected at least contact"):
        TrialSettings(dropped_clearance_m=0.5e-3)  # under the 1 mm touching distance
