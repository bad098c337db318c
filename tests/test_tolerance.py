"""How far one grasp tolerates a pose error, on a real mesh and a real gripper model."""

from __future__ import annotations

import numpy as np
import pytest

from graspbench_core import axis_error, get_gripper, run_trial, tolerance_sweep
from graspbench_core.meshes import load_object_mesh
from graspbench_core.sampling import sample_antipodal_grasps
from graspbench_core.tolerance import error_size, scaled_error


@pytest.fixture(scope="module")
def tuna_grasp(ycbv_dir, grippers_dir):
    """The Franka on the tuna fish can (obj 6): a grasp that holds without an error."""
    mesh = load_object_mesh(ycbv_dir / "models" / "obj_000006.ply")
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    grasps = sample_antipodal_grasps(mesh, spec, n_candidates=12, seed=0)
    for k in range(len(grasps)):
        r = run_trial(spec, mesh, np.eye(4), grasps.T_o2g[k], float(grasps.width_m[k]))
        if r.outcome == "success":
            return mesh, spec, grasps.T_o2g[k], float(grasps.width_m[k])
    pytest.fail("no Franka grasp of the tuna can holds")


def test_scaled_error_keeps_the_direction() -> None:
    E = axis_error("tx", 8.0) @ axis_error("rz", 5.0)
    t, r = error_size(E)
    assert (t, r) == pytest.approx((8.0, 5.0))
    assert error_size(scaled_error(E, 0.5)) == pytest.approx((4.0, 2.5))
    np.testing.assert_allclose(scaled_error(E, 1.0), E, atol=1e-12)
    np.testing.assert_allclose(scaled_error(E, 0.0), np.eye(4), atol=1e-12)
    with pytest.raises(ValueError, match="axis"):
        axis_error("tw", 1.0)


def test_a_sweep_along_x_finds_where_the_grasp_stops_holding(tuna_grasp) -> None:
    """Each trial of the sweep is the trial run at that error (the same outcome), the grasp
    holds at no error, and the summary names the last success and what came after it."""
    mesh, spec, T_o2g, width = tuna_grasp
    sweep = tolerance_sweep(
        spec, mesh, np.eye(4), T_o2g, width, axis_error("tx", 60.0), along="tx", steps=6,
        max_scale=1.0,
    )  # fmt: skip
    assert sweep.scales == pytest.approx((0.0, 0.2, 0.4, 0.6, 0.8, 1.0))
    assert sweep.t_mm == pytest.approx((0.0, 12.0, 24.0, 36.0, 48.0, 60.0))
    assert sweep.outcomes[0] == "success" and sweep.holds_up_to is not None
    for s, outcome in zip(sweep.scales, sweep.outcomes, strict=True):
        E = axis_error("tx", 60.0 * s)
        direct = run_trial(spec, mesh, np.eye(4), E @ T_o2g, width)
        assert direct.outcome == outcome
    # 60 mm across a can of 85 mm: the jaws no longer close on it
    assert sweep.holds_up_to < len(sweep.outcomes) - 1
    k = sweep.holds_up_to
    assert f"holds up to {sweep.t_mm[k]:.1f} mm" in sweep.summary()
    assert f"{sweep.outcomes[k + 1]} at {sweep.t_mm[k + 1]:.1f} mm" in sweep.summary()
    with pytest.raises(ValueError, match="steps"):
        tolerance_sweep(spec, mesh, np.eye(4), T_o2g, width, np.eye(4), steps=1)
