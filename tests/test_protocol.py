"""The protocol as the paper defines it: candidates, labels, missed detections, mass.

Real grippers and real YCB-V meshes, annotations and estimates from ../shared/data.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from graspbench_core.bop import read_results
from graspbench_core.grippers import GRIPPERS_ENV, get_gripper
from graspbench_core.meshes import load_object_mesh
from graspbench_core.object_masses import resolve_object_mass_kg, ycb_masses_kg
from graspbench_core.physics_world import get_world
from graspbench_core.sampling import sample_antipodal_grasps
from graspbench_core.stages import build_library
from graspbench_core.transforms import make_transform
from graspbench_core.trial import run_trial
from graspbench_core.trial_settings import TrialSettings

from .conftest import experiment_toml

R_DOWN = np.diag([1.0, -1.0, -1.0])
"""Approach from above (z_g = -z_w), closing along world x."""


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("GRASPBENCH_CACHE", str(tmp_path_factory.getbasetemp() / "gbcache"))
    monkeypatch.delenv(GRIPPERS_ENV, raising=False)


# -- outcome labels -----------------------------------------------------------------------------


def test_zs6d_failed_estimates_are_no_contact_with_a_reason(ycbv_dir, ycbv_dataset, grippers_dir):
    """ZS6D's ``t = 0`` rows put the gripper at the camera: the fingers close on nothing."""
    rows = read_results(ycbv_dir.parent / "pose_results" / "zs6d_ycbv-test.csv")
    failed = [e for e in rows if np.allclose(e.T_c2o[:3, 3], 0.0)]
    assert failed, "the ZS6D slice has failed (t = 0) estimates"
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    instances = {(i.scene_id, i.im_id, i.obj_id): i for i in ycbv_dataset.instances()}
    checked = 0
    for est in failed[:3]:
        inst = instances[(est.scene_id, est.im_id, est.obj_id)]
        mesh = ycbv_dataset.mesh(inst.obj_id)
        grasps = sample_antipodal_grasps(mesh, spec, n_candidates=2, seed=0)
        T_w2o_gt = inst.T_w2c @ inst.T_c2o_gt
        T_w2g_est = inst.T_w2c @ est.T_c2o @ grasps.T_o2g[0]
        r = run_trial(spec, mesh, T_w2o_gt, T_w2g_est, float(grasps.width_m[0]))
        assert r.outcome == "no_contact", r
        assert "m from the object" in r.reason and "close on nothing" in r.reason
        assert r.n_steps == 0
        checked += 1
    assert checked >= 1


def _box(spec) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=[0.6 * spec.max_width_m, 0.05, 0.08])


def _turn_in_hand(world, angle_deg: float):
    """An ``on_frame`` callback that turns the object about the jaws' closing axis (through
    the TCP) by ``angle_deg`` once, when the lift starts: the pads still pinch the same faces."""
    done = []

    def on_frame(frame: dict) -> None:
        if frame.phase != "lift" or done:
            return
        done.append(True)
        T_w2g = np.asarray(frame.T_w2g)
        a = np.radians(angle_deg)
        Rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
        T_turn = T_w2g @ make_transform(Rx, (0.0, 0.0, 0.0)) @ np.linalg.inv(T_w2g)
        world.set_object_pose(T_turn @ np.asarray(frame.T_w2o))

    return on_frame


@pytest.mark.parametrize("rule, outcome", [("lifted", "success"), ("held_still", "slipped")])
def test_object_turned_30_deg_but_held(rule, outcome, grippers_dir):
    spec = get_gripper("robotiq_2f_85", grippers_dir=grippers_dir)
    box = _box(spec)
    settings = TrialSettings(success_rule=rule)
    world = get_world(box, spec, settings.physics)
    r = run_trial(
        spec,
        box,
        np.eye(4),
        make_transform(R_DOWN, (0.0, 0.0, 0.0)),
        0.6 * spec.max_width_m,
        settings=settings,
        world=world,
        on_frame=_turn_in_hand(world, 30.0),
    )
    assert r.outcome == outcome, r
    assert r.rotation_deg == pytest.approx(30.0, abs=5.0)
    assert r.n_fingers_in_contact == 2
    if outcome == "success":
        assert "held" in r.reason or "at rest" in r.reason
        assert "turned 3" in r.reason  # the in-hand motion is in the reason, in numbers
    else:
        assert "held-still limit 20 deg" in r.reason


def test_collision_reason_names_the_link_and_depth(grippers_dir):
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    wide = trimesh.creation.box(extents=[2.0 * spec.max_width_m, 0.05, 0.08])
    r = run_trial(spec, wide, np.eye(4), make_transform(R_DOWN, (0, 0, 0)), spec.max_width_m)
    assert r.outcome == "collision"
    assert "inside the object by" in r.reason and "mm before the target" in r.reason
    assert r.reason.startswith(("finger", "palm", "link"))


def test_no_contact_reason_says_how_the_object_moved(grippers_dir):
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    r = run_trial(spec, _box(spec), np.eye(4), make_transform(R_DOWN, (0.0, 0.10, 0.0)), 0.047)
    assert r.outcome == "no_contact"
    assert r.reason == "object pushed 0 mm and turned 0 deg while closing; 0 fingers touch it"


def test_full_opening_opens_to_the_range(grippers_dir):
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    box = _box(spec)
    T = make_transform(R_DOWN, (0.0, 0.0, 0.0))
    narrow = run_trial(spec, box, np.eye(4), T, 0.6 * spec.max_width_m, record=True)
    full = run_trial(
        spec, box, np.eye(4), T, 0.6 * spec.max_width_m, record=True,
        settings=TrialSettings(opening="full"),
    )  # fmt: skip
    assert narrow.outcome == full.outcome == "success"
    # the driver starts further open (the first recorded joint position)
    q0_narrow = narrow.recording.joint_q[0, 0]
    q0_full = full.recording.joint_q[0, 0]
    assert q0_narrow != pytest.approx(q0_full)
    with pytest.raises(ValueError, match=r"TrialSettings\.opening"):
        TrialSettings(opening="wide")


# -- candidates as the paper samples them --------------------------------------------------------


def test_franka_cracker_box_collisions_unfiltered_vs_collision_free(ycbv_dir, grippers_dir):
    mesh = load_object_mesh(ycbv_dir / "models" / "obj_000002.ply")
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    paper = sample_antipodal_grasps(mesh, spec, n_candidates=60, seed=1)
    filtered = sample_antipodal_grasps(mesh, spec, n_candidates=60, seed=1, collision_free=True)
    assert paper.params["collision_free"] is False and filtered.params["collision_free"] is True
    assert paper.counts["palm_collision"] == paper.counts["finger_collision"] == 0
    assert filtered.counts["palm_collision"] + filtered.counts["finger_collision"] > 0
    lib_paper = build_library(mesh, spec, paper)
    lib_free = build_library(mesh, spec, filtered)
    share_paper = lib_paper.outcomes.count("collision") / len(paper)
    share_free = lib_free.outcomes.count("collision") / len(filtered)
    assert share_paper > 0.5, lib_paper.outcomes
    assert share_free < 0.05, lib_free.outcomes


# -- object mass ---------------------------------------------------------------------------------


def test_ycb_masses_match_the_published_table(ycbv_dir):
    import json

    ref = json.loads((ycbv_dir / "ycb_masses.json").read_text())["masses_kg"]
    masses = ycb_masses_kg()
    assert sorted(masses) == list(range(1, 22))
    for key, entry in ref.items():
        assert masses[int(key)] == pytest.approx(entry["mass_kg"])
    assert resolve_object_mass_kg("ycb", 14) == pytest.approx(0.118)
    assert resolve_object_mass_kg(0.3, 14) == 0.3
    for bad in (-0.1, 0.0, float("nan"), "heavy", True):
        with pytest.raises(ValueError, match="object_mass"):
            resolve_object_mass_kg(bad, 1)
    with pytest.raises(ValueError, match="not a YCB-V object"):
        resolve_object_mass_kg("ycb", 99)


# -- missed detections, config values -------------------------------------------------------------


def _experiment(tmp_path, shared, *, missing: str, results, extra: str = "") -> Path:
    return experiment_toml(
        tmp_path / f"{missing}.toml",
        store=tmp_path / missing,
        n_candidates=10,
        results=results,
        sampling_extra="collision_free = true",
        extra=f'[evaluation]\nmissing = "{missing}"\n{extra}',
    )


@pytest.fixture(scope="module")
def results_missing_one(tmp_path_factory, shared_data) -> Path:
    """GDRNPP's real results without its estimate of the cracker box in scene 54."""
    src = shared_data / "pose_results" / "gdrnppso_ycbv-test.csv"
    lines = src.read_text().splitlines()
    kept = [ln for ln in lines if not ln.startswith("54,1,2,")]
    assert len(kept) == len(lines) - 1
    out = tmp_path_factory.mktemp("results") / "gdrnppso_ycbv-test.csv"
    out.write_text("\n".join(kept) + "\n")
    return out


@pytest.mark.parametrize("missing", ["fail", "skip"])
def test_a_missed_instance_counts_as_zero_or_is_skipped(
    missing, tmp_path, shared_data, results_missing_one, capsys
):
    from graspbench_core.cli import main as cli_main
    from graspbench_core.config import load_config
    from graspbench_core.figures import s_est_table
    from graspbench_core.runner import run_experiment
    from graspbench_core.store import ResultsStore

    cfg = load_config(
        _experiment(tmp_path, shared_data, missing=missing, results=results_missing_one)
    )
    assert cfg.missing == missing
    summary = run_experiment(cfg, executor="serial")
    assert summary.missed_instances == 1 and not summary.tasks_failed
    store = ResultsStore.open(cfg.store, read_only=True)
    rows = store.read(categorical=False)
    missed = rows[(rows.scene_id == 54) & (rows.obj_id == 2)]
    table = s_est_table(rows)
    if missing == "skip":
        assert missed.empty
        assert set(table.scene_id) == {50, 59}
    else:
        gt, est = missed[missed.stage == "gt"], missed[missed.stage == "est"]
        assert len(gt) > 0 and (~missed.detected).all()
        ok = set(gt.grasp_id[gt.outcome == "success"])
        assert ok, "G_gt of the missed instance is empty: pick another instance"
        assert set(est.grasp_id) == ok and (est.outcome == "missed").all()
        assert est.te_mm.isna().all() and (est.n_steps == 0).all()
        assert table.loc[table.scene_id == 54, "s_est"].tolist() == [0.0]
    plan = {(p["estimator"], p["condition"]): p for p in store.planned_instances()}
    assert plan[("gdrnppso", "gt->gt")] | {} == {
        "estimator": "gdrnppso", "condition": "gt->gt", "n_instances": 3,
        "n_detected": 2, "n_missed": 1, "missing": missing,
    }  # fmt: skip
    capsys.readouterr()
    assert cli_main(["status", str(cfg.store)]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.startswith("gdrnppso") and "franka" in ln)
    assert line.split()[3:6] == ["3", "2", "1"] and f"({missing})" in line
    assert cli_main(["status", str(cfg.store), "--json"]) == 0
    status = json.loads(capsys.readouterr().out)
    (counts,) = status["instances"]
    assert (counts["n_detected"], counts["n_missed"], counts["missing"]) == (2, 1, missing)
    (overall,) = [r for r in status["s_est"] if r["gripper"] == "all"]
    assert overall["n_instances"] == (3 if missing == "fail" else 2)


@pytest.mark.parametrize(
    ("extra", "key", "message"),
    [
        ('[evaluation]\nmissing = "maybe"\n', "evaluation.missing", "expected 'fail'"),
        ("[trial]\nobject_mass = -0.2\n", "trial.object_mass", "positive mass"),
        ('[trial]\nobject_mass = "heavy"\n', "trial.object_mass", "'ycb'"),
        ('[trial]\nsuccess_rule = "still"\n', "trial.success_rule", "'lifted'"),
        ('[trial]\nprotocol = "slow"\n', "trial.protocol", "'fast'"),
        ("[sampling]\ncollision_free = 1\n", "sampling.collision_free", "true or false"),
    ],
)
def test_bad_protocol_values_are_refused_naming_file_line_and_key(
    extra, key, message, tmp_path, shared_data
):
    from graspbench_core.config import ConfigError, load_config

    path = tmp_path / "bad.toml"
    good = _experiment(
        tmp_path,
        shared_data,
        missing="fail",
        results=shared_data / "pose_results" / "gdrnppso_ycbv-test.csv",
    )
    text = good.read_text()
    # drop the tables the case redefines, then append the bad one
    table = extra.split("]")[0] + "]"
    if table in text:
        head, _, tail = text.partition(table)
        tail = tail.split("\n[", 1)
        text = head + ("[" + tail[1] if len(tail) > 1 else "")
    path.write_text(text + extra)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    line = path.read_text().splitlines().index(extra.splitlines()[1]) + 1
    assert str(err.value).startswith(f"{path}:{line}: {key}: "), str(err.value)
    assert message in str(err.value)


def test_ycb_mass_reaches_every_task(tmp_path, shared_data):
    from graspbench_core.bop import BopDataset
    from graspbench_core.config import load_config
    from graspbench_core.tasks import plan_library_tasks

    cfg = load_config(
        _experiment(
            tmp_path, shared_data, missing="fail",
            results=shared_data / "pose_results" / "gdrnppso_ycbv-test.csv",
            extra='[trial]\nobject_mass = "ycb"\n',
        )
    )  # fmt: skip
    (task,) = plan_library_tasks(cfg, BopDataset(cfg.dataset_root))
    assert dict(task.trial_overrides)["object_mass_kg"] == pytest.approx(0.411)
    assert cfg.results_changing_settings()["trial"]["object_mass"] == "ycb"


def test_an_object_without_candidates_has_s_gen_zero(tmp_path, shared_data):
    """The WSG 32 (32 mm) cannot open around any part of the cracker box: no candidate, S_gen 0,
    counted in the per-gripper mean instead of dropping the object."""
    from graspbench_core.config import load_config
    from graspbench_core.figures import all_figures, mean_s_gen_table
    from graspbench_core.runner import run_experiment
    from graspbench_core.store import ResultsStore

    path = experiment_toml(
        tmp_path / "lib.toml",
        store=tmp_path / "store",
        objects=(2, 6),
        grippers=("wsg_32",),
        n_candidates=6,
        seed=0,
        conditions=(),
        results=None,
    )
    summary = run_experiment(load_config(path), executor="serial")
    assert not summary.tasks_failed and summary.tasks_run["library"] == 2
    store = ResultsStore.open(tmp_path / "store", read_only=True)
    assert store.libraries_without_candidates() == [("gt", "wsg_32", 2)]
    rows = store.read(categorical=False)
    assert set(rows.obj_id) == {6}
    mean = mean_s_gen_table(rows, no_candidates=store.libraries_without_candidates())
    (row,) = mean.itertuples()
    s_gen_6 = (rows.outcome == "success").mean()
    assert (row.n_objects, row.n_no_candidates) == (2, 1)
    assert row.mean_s_gen == pytest.approx(s_gen_6 / 2)
    figs = {f.name: f for f in all_figures(rows, no_candidates=[("gt", "wsg_32", 2)])}
    assert "count as 0" in figs["gripper_mean_s_gen"].figure.layout.title.text
    assert "paper's candidates" in figs["gripper_s_gen"].figure.layout.title.text


def test_public_api_is_re_exported_lazily():
    import subprocess
    import sys

    import graspbench_core
    from graspbench_core import protocol, trial

    for name in graspbench_core.__all__:
        assert getattr(graspbench_core, name) is not None, name
    assert graspbench_core.run_trial is trial.run_trial
    assert graspbench_core.library_trials is protocol.library_trials
    # importing the package alone does not load the physics engine
    code = "import sys, graspbench_core; print('pybullet' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
