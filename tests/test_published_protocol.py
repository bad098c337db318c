"""The published code's trial as an option: ``[trial] protocol = "published_code"`` brings that
code's settings, runs every phase for its full length from the grasp pose, opens the jaws by its
rule and counts one touching finger as contact (real grippers, real YCB-V meshes)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import trimesh

from graspbench_core.config import load_config
from graspbench_core.grippers import GRIPPERS_ENV, get_gripper
from graspbench_core.meshes import load_object_mesh
from graspbench_core.sampling import sample_antipodal_grasps
from graspbench_core.store_settings import StoreSettings
from graspbench_core.transforms import make_transform
from graspbench_core.trial import _Run, run_trial
from graspbench_core.trial_settings import (
    PUBLISHED_OPEN_FACTOR,
    PUBLISHED_OPEN_MIN_FRACTION,
    TrialSettings,
    published_code_settings,
    trial_settings_from,
)

from .conftest import experiment_toml


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("GRASPBENCH_CACHE", str(tmp_path_factory.getbasetemp() / "gbcache"))
    monkeypatch.delenv(GRIPPERS_ENV, raising=False)


def test_the_preset_is_the_published_codes_settings_and_file_keys_override_it() -> None:
    s = trial_settings_from({"protocol": "published_code"})
    assert s == published_code_settings()
    assert (s.approach_distance_m, s.contact_fingers, s.lift_height_m) == (0.0, 1, 0.1)
    assert (s.settle_before_close_s, s.settle_after_close_s, s.gravity_settle_s) == (0.1, 0.2, 0.3)
    assert (s.object_mass_kg, s.object_friction, s.penetration_depth_m) == (0.1, 0.5, 0.001)
    assert s.lift_height_m / s.lift_speed_m_s == pytest.approx(0.19 / 0.3)
    # its benchmark stage: the same trial with the jaws fully open, two fingers, a 0.3 m lift
    stage_c = trial_settings_from(
        {
            "protocol": "published_code",
            "opening": "full",
            "contact_fingers": 2,
            "lift_height_m": 0.3,
        }
    )
    assert stage_c == replace(s, opening="full", contact_fingers=2, lift_height_m=0.3)
    assert trial_settings_from({}) == TrialSettings()  # the default stays the paper's
    with pytest.raises(ValueError, match="contact_fingers: expected 1 or 2"):
        trial_settings_from({"contact_fingers": 3})


def test_an_experiment_file_naming_the_protocol_runs_with_its_settings(tmp_path, shared_data):
    cfg = load_config(
        experiment_toml(
            tmp_path / "exp.toml",
            store=tmp_path / "store",
            objects=(6,),
            grippers=("franka",),
            n_candidates=5,
            extra='[trial]\nprotocol = "published_code"\nhold_time_s = 0.2\n',
        )
    )
    settings = StoreSettings.from_json(cfg.results_changing_settings()).trial_settings(6)
    assert settings == replace(published_code_settings(), hold_time_s=0.2)


def test_the_jaws_open_by_the_published_rule(grippers_dir) -> None:
    spec = get_gripper("robotiq_2f_85", grippers_dir=grippers_dir)
    full = spec.model_max_width_m
    run = _Run.__new__(_Run)  # only the opening rule: no world needed
    run.s, run.g = published_code_settings(), type("G", (), {"spec": spec})()
    assert run.open_width(0.04) == pytest.approx(PUBLISHED_OPEN_FACTOR * 0.04)
    assert run.open_width(0.001) == pytest.approx(PUBLISHED_OPEN_MIN_FRACTION * full)
    assert run.open_width(2 * full) == pytest.approx(full)


def test_a_centred_grasp_runs_every_phase_for_its_full_length(grippers_dir) -> None:
    spec = get_gripper("robotiq_2f_85", grippers_dir=grippers_dir)
    box = trimesh.creation.box(extents=[0.04, 0.05, 0.08])
    grasp = make_transform(np.diag([1.0, -1.0, -1.0]), (0.0, 0.0, 0.0))
    s = published_code_settings()
    r = run_trial(spec, box, np.eye(4), grasp, 0.04, settings=s, record=True)
    assert r.outcome == "success", r
    assert r.protocol == "published_code" and r.phase == "hold"
    assert r.n_steps == s.max_steps
    assert r.recording is not None
    assert list(dict.fromkeys(r.recording.phase)) == ["spawn", "approach", "close", "lift", "hold"]
    # spawned at the grasp pose: the first recorded TCP pose is the target
    assert np.allclose(r.recording.T_w2g[0], grasp, atol=1e-6)


def test_one_touching_finger_is_contact_and_nothing_else_changes(ycbv_dir, grippers_dir) -> None:
    """On real candidates: every grasp that is ``no_contact`` with one finger required is
    ``no_contact`` with two as well (the trials are the same up to that check), and some that
    two fingers call ``no_contact`` go on with one."""
    mesh = load_object_mesh(ycbv_dir / "models" / "obj_000006.ply")
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    grasps = sample_antipodal_grasps(mesh, spec, n_candidates=24, seed=3)
    one = published_code_settings()
    two = replace(one, contact_fingers=2)
    by_rule = {1: [], 2: []}
    for k in range(len(grasps)):
        for n, s in ((1, one), (2, two)):
            r = run_trial(spec, mesh, np.eye(4), grasps.T_o2g[k], grasps.width_m[k], settings=s)
            by_rule[n].append(r.outcome)
    no_contact_1 = {k for k, o in enumerate(by_rule[1]) if o == "no_contact"}
    no_contact_2 = {k for k, o in enumerate(by_rule[2]) if o == "no_contact"}
    assert no_contact_1 <= no_contact_2
    assert len(set(by_rule[1])) >= 2, by_rule[1]  # not one outcome for everything
