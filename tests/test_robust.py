"""Knife-edge grasps flagged in the library stage (``robust = False``).

A library success is run again shifted along its closing axis and turned about its approach
axis (``TrialSettings.robust_shift_m`` / ``robust_turn_deg``); a grasp whose outcome changes is
not robust. On the real mug (YCB-V obj 14) the Franka hand has such a grasp among 60 sampled
candidates, the WSG 32 one among 40 of a runner's candidate set. The flag must be exactly what
the perturbed trials give, deterministic, carried to the gt and est rows of that grasp, and
read by robust S_est.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from graspbench_core.config import load_config
from graspbench_core.grasps import GraspSet
from graspbench_core.grippers import get_gripper
from graspbench_core.meshes import load_object_mesh
from graspbench_core.metrics import robust_share_table, s_est_readings, s_est_table
from graspbench_core.protocol import perturbed_poses, settings_hash
from graspbench_core.runner import run_experiment
from graspbench_core.sampling import sample_antipodal_grasps
from graspbench_core.stages import build_library, check_robustness
from graspbench_core.store import ResultsStore
from graspbench_core.trial import run_trial
from graspbench_core.trial_settings import TrialSettings

from .conftest import experiment_toml


@pytest.fixture(scope="module")
def mug_franka(ycbv_dir: Path, grippers_dir: Path):
    mesh = load_object_mesh(ycbv_dir / "models" / "obj_000014.ply")
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    grasps = sample_antipodal_grasps(mesh, spec, n_candidates=60, seed=0, mesh_units="m")
    return mesh, spec, grasps


def test_perturbed_poses_shift_along_x_and_turn_about_z() -> None:
    T = np.eye(4)
    T[:3, :3] = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    T[:3, 3] = (0.1, 0.2, 0.3)
    shifted, turned = perturbed_poses(T, shift_m=1e-3, turn_deg=1.0)
    np.testing.assert_allclose(shifted[:3, 3] - T[:3, 3], 1e-3 * T[:3, 0], atol=1e-15)
    np.testing.assert_array_equal(shifted[:3, :3], T[:3, :3])
    np.testing.assert_array_equal(turned[:3, 3], T[:3, 3])  # about the TCP
    np.testing.assert_allclose(turned[:3, 2], T[:3, 2], atol=1e-15)  # approach axis kept
    cos = float(turned[:3, 0] @ T[:3, 0])
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))) == pytest.approx(1.0, abs=1e-9)
    assert perturbed_poses(T, shift_m=0.0, turn_deg=0.0) == []


def test_a_knife_edge_grasp_on_the_real_mug_is_flagged(mug_franka) -> None:
    mesh, spec, grasps = mug_franka
    lib = build_library(mesh, spec, grasps)
    assert lib.fragile_ids, "expected a knife-edge grasp among the mug's Franka library"
    assert lib.fragile_ids <= set(lib.library_ids.tolist())
    settings = TrialSettings()
    for i in sorted(lib.fragile_ids):
        assert lib.outcomes[i] == "success"
        again = [
            run_trial(spec, mesh, np.eye(4), T, grasps.width_m[i]).outcome
            for T in perturbed_poses(
                grasps.T_o2g[i], shift_m=settings.robust_shift_m, turn_deg=settings.robust_turn_deg
            )
        ]
        assert any(o != "success" for o in again), (i, again)
    assert set(lib.robust_ids.tolist()) == set(lib.library_ids.tolist()) - lib.fragile_ids


def test_robust_flags_are_deterministic(mug_franka) -> None:
    mesh, spec, grasps = mug_franka
    ids = build_library(mesh, spec, grasps, check_robust=False).library_ids
    first = check_robustness(mesh, spec, grasps, ids)
    assert first and check_robustness(mesh, spec, grasps, ids) == first


def test_the_turn_runs_only_where_the_shift_held_and_flags_the_same_grasps(mug_franka) -> None:
    """The library stage runs the second perturbation only on the grasps the first kept: the
    same knife-edge grasps as both perturbations on every success (check_robustness), fewer
    trials."""
    from graspbench_core.stages import library_stage, run_trials

    mesh, spec, grasps = mug_franka
    settings = TrialSettings()
    lib = build_library(mesh, spec, grasps, check_robust=False)
    everything = check_robustness(mesh, spec, grasps, lib.library_ids)

    def execute(plan):
        return run_trials(plan, spec, {"planning": mesh}, settings)

    stage = library_stage(grasps, execute, settings)
    assert stage.fragile == everything
    n_ok = len(lib.library_ids)
    shifted = stage.check_plan[:n_ok]
    shift_failed = {
        t.grasp_id
        for t, r in zip(shifted, stage.check_results, strict=False)
        if r.outcome != "success"
    }
    assert len(stage.check_plan) == 2 * n_ok - len(shift_failed)  # the turn: where it held
    assert shift_failed, "expected a grasp the shift breaks among the mug's Franka library"


def test_perturbation_sizes_are_settings_in_the_hash() -> None:
    base = TrialSettings()
    assert 0 < base.robust_shift_m < 1e-3 and 0 < base.robust_turn_deg < 1.0
    assert settings_hash(replace(base, robust_shift_m=0.2e-3)) != settings_hash(base)
    assert settings_hash(replace(base, robust_turn_deg=0.2)) != settings_hash(base)
    with pytest.raises(ValueError, match="robust_turn_deg"):
        TrialSettings(robust_turn_deg=-1.0)


def test_runner_stores_the_flags_and_robust_s_est_reads_them(tmp_path: Path) -> None:
    """The runner's library rows carry exactly the check's flags (recomputed here on the stored
    candidate set), the gt and est rows of a grasp carry its library flag, and robust S_est
    counts only the robust grasps."""
    cfg = load_config(
        experiment_toml(
            tmp_path / "x.toml",
            store=tmp_path / "store",
            objects=(14,),
            grippers=("wsg_32",),
            n_candidates=40,
            seed=3,
        )
    )
    assert not run_experiment(cfg, executor="serial").tasks_failed
    rows = ResultsStore.open(cfg.store, read_only=True).read(categorical=False)
    lib = rows[rows.stage == "library"]
    grasps = GraspSet.load(next((cfg.store / "grasps").rglob("*.npz")))
    mesh = load_object_mesh(cfg.mesh_path("gt", 14))
    spec = get_gripper("wsg_32", grippers_dir=cfg.gripper_assets)
    successes = lib.grasp_id[lib.outcome == "success"].to_numpy()
    fragile = check_robustness(mesh, spec, grasps, successes)
    assert fragile, "expected a knife-edge grasp in this library"
    assert set(lib.grasp_id[~lib.robust]) == fragile
    inst = rows[rows.stage.isin(["gt", "est"])]
    assert set(inst.grasp_id[~inst.robust]) <= fragile
    assert (inst.robust == ~inst.grasp_id.isin(fragile)).all()
    # robust S_est: the same as S_est computed on the rows of the robust grasps alone
    robust_rows = inst[inst.robust]
    expected = s_est_table(robust_rows).set_index(["scene_id", "im_id", "inst"])["s_est"]
    got = s_est_table(inst, robust_only=True).set_index(["scene_id", "im_id", "inst"])["s_est"]
    pd.testing.assert_series_equal(got, expected)
    both = s_est_readings(inst)
    assert np.allclose(both.d_s_est, both.s_est_robust - both.s_est, equal_nan=True)
    share = robust_share_table(rows)
    total = share[share.obj_id == "all"].iloc[0]
    assert total.n_fragile == len(fragile) and total.n_library == len(successes)
