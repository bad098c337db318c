"""BOP pose errors: analytic answers, symmetries, brute-force agreement, the real slice, the CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.spatial import cKDTree

from graspbench_core import transforms as tf
from graspbench_core.cli import main
from graspbench_core.pose_errors import (
    ModelErrorContext,
    add,
    adi,
    compute_pose_errors,
    mspd,
    mssd,
    re,
    te,
)
from graspbench_core.symmetries import symmetry_transforms
from graspbench_core.tolerances import tol

K = np.array([[1066.778, 0.0, 312.9869], [0.0, 1067.487, 241.3109], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def T_c2o_gt() -> np.ndarray:
    R = tf.euler_xyz_deg_to_matrix(20.0, -40.0, 75.0)
    return tf.make_transform(R, [0.02, -0.03, 0.85])


def _ctx(ds, obj_id: int) -> ModelErrorContext:
    return ModelErrorContext(ds.model_points(obj_id), ds.info(obj_id))


def test_pure_translation_of_10_mm(ycbv_dataset, T_c2o_gt) -> None:
    ctx = _ctx(ycbv_dataset, 2)  # cracker box: no symmetry
    T_est = T_c2o_gt.copy()
    T_est[:3, 3] += [0.010, 0.0, 0.0]
    e = compute_pose_errors(T_est, T_c2o_gt, K, ctx)
    assert e.te_mm == pytest.approx(10.0, abs=1e-9)
    assert e.add_mm == pytest.approx(10.0, abs=1e-9)
    assert e.mssd_mm == pytest.approx(10.0, abs=1e-9)
    assert e.re_deg == pytest.approx(0.0, abs=1e-6)
    assert 0.0 < e.adi_mm <= 10.0 + 1e-9
    # A shift of dx along camera x moves every pixel by fx * dx / Z: largest at the nearest point.
    z_mm = (ctx.pts_mm @ T_c2o_gt[:3, :3].T + T_c2o_gt[:3, 3] * 1000)[:, 2]
    assert e.mspd_px == pytest.approx(K[0, 0] * 10.0 / z_mm.min(), rel=1e-9)


def test_rotation_error_in_degrees() -> None:
    R = tf.rotation_about_axis([1, 1, 0], np.radians(30.0))
    assert re(R, np.eye(3)) == pytest.approx(30.0)
    assert re(np.eye(3), R) == pytest.approx(30.0)
    assert te([0, 3, 4], [0, 0, 0]) == pytest.approx(5.0)


def test_discrete_symmetry_gives_zero_mssd_and_large_add(ycbv_dataset, T_c2o_gt) -> None:
    info = ycbv_dataset.info(1)  # master chef can: 180 deg about z
    ctx = _ctx(ycbv_dataset, 1)
    S = info.symmetries_discrete[0]
    T_est = T_c2o_gt @ S
    e = compute_pose_errors(T_est, T_c2o_gt, K, ctx)
    assert e.mssd_mm == pytest.approx(0.0, abs=1e-6)
    assert e.mspd_px == pytest.approx(0.0, abs=1e-6)
    assert e.re_deg == pytest.approx(180.0, abs=1e-3)
    assert e.add_mm > 40.0  # the can's points move by up to its diameter
    assert e.adi_mm < 3.0  # the surfaces nearly coincide (the scan is not perfectly symmetric)


def test_continuous_symmetry_gives_near_zero_mssd(ycbv_dataset, T_c2o_gt) -> None:
    info = ycbv_dataset.info(13)  # bowl: continuous about z
    ctx = _ctx(ycbv_dataset, 13)
    T_est = T_c2o_gt @ tf.make_transform(tf.rotation_about_axis([0, 0, 1], np.radians(37.3)))
    e = compute_pose_errors(T_est, T_c2o_gt, K, ctx)
    radius_mm = info.diameter_mm / 2
    sampling_bound = radius_mm * np.radians(tol.continuous_symmetry_step_deg / 2) * 1.01
    assert e.mssd_mm < sampling_bound
    assert e.add_mm > 30.0
    assert e.re_deg == pytest.approx(37.3, abs=1e-6)
    assert len(symmetry_transforms(info)) == round(360 / tol.continuous_symmetry_step_deg)


def test_symmetry_set_composition_like_bop(ycbv_dataset) -> None:
    info = ycbv_dataset.info(16)
    syms = symmetry_transforms(info)
    assert len(syms) == 8  # identity + 7 discrete
    np.testing.assert_allclose(syms[0], np.eye(4))
    for S in syms:
        tf.check_transform(S)
    # A rotation about an axis through an offset point keeps that point fixed.
    from graspbench_core.bop.models_info import ContinuousSymmetry, ModelInfo

    off = np.array([0.01, 0.02, 0.0])
    m = ModelInfo(
        1, 0.1, np.zeros(3), np.ones(3), np.zeros((0, 4, 4)),
        (ContinuousSymmetry(np.array([0.0, 0, 1]), off),),
    )  # fmt: skip
    for S in symmetry_transforms(m, step_deg=30):
        np.testing.assert_allclose(S[:3, :3] @ off + S[:3, 3], off, atol=1e-12)


def _brute(T_est, T_gt, pts_mm, syms_mm):
    """BOP-style evaluation on every point and every symmetry (the reference)."""
    Re, tem, Rg, tgm = T_est[:3, :3], T_est[:3, 3] * 1000, T_gt[:3, :3], T_gt[:3, 3] * 1000
    est = pts_mm @ Re.T + tem
    d_s, p_s = [], []
    uv_e = est @ K.T
    uv_e = uv_e[:, :2] / uv_e[:, 2:]
    for S in syms_mm:
        gt = (pts_mm @ S[:3, :3].T + S[:3, 3]) @ Rg.T + tgm
        d_s.append(np.linalg.norm(est - gt, axis=1).max())
        uv = gt @ K.T
        p_s.append(np.linalg.norm(uv[:, :2] / uv[:, 2:] - uv_e, axis=1).max())
    return min(d_s), min(p_s)


@pytest.mark.parametrize("obj_id", [1, 13, 16, 2])
def test_fast_mssd_mspd_equal_brute_force(ycbv_dataset, T_c2o_gt, obj_id: int) -> None:
    ctx = _ctx(ycbv_dataset, obj_id)
    rng = np.random.default_rng(obj_id)
    for _ in range(3):
        R = tf.rotation_about_axis(rng.normal(size=3), rng.uniform(0, 0.6))
        T_est = T_c2o_gt @ tf.make_transform(R, rng.normal(size=3) * 0.01)
        ref_mssd, ref_mspd = _brute(T_est, T_c2o_gt, ctx.pts_mm, ctx.syms_mm)
        e = compute_pose_errors(T_est, T_c2o_gt, K, ctx)
        assert e.mssd_mm == pytest.approx(ref_mssd, rel=1e-12)
        assert e.mspd_px == pytest.approx(ref_mspd, rel=1e-12)
        # The public point/symmetry functions agree with the context path.
        args = (T_est[:3, :3], T_est[:3, 3] * 1000, T_c2o_gt[:3, :3], T_c2o_gt[:3, 3] * 1000)
        assert mssd(*args, ctx.pts_mm, ctx.syms_mm) == pytest.approx(ref_mssd, rel=1e-12)
        assert mspd(*args, K, ctx.pts_mm, ctx.syms_mm) == pytest.approx(ref_mspd, rel=1e-12)
        est = ctx.pts_mm @ args[0].T + args[1]
        gt = ctx.pts_mm @ args[2].T + args[3]
        assert add(*args, ctx.pts_mm) == pytest.approx(np.linalg.norm(est - gt, axis=1).mean())
        # ADI as BOP computes it: every GT-posed point to its nearest estimated point, by brute
        # force on a subset, and with BOP's own KD-tree on the estimated points for all points.
        sub = ctx.pts_mm[:500]
        est_sub, gt_sub = sub @ args[0].T + args[1], sub @ args[2].T + args[3]
        d_min = np.sqrt(((gt_sub[:, None, :] - est_sub[None]) ** 2).sum(-1)).min(axis=1)
        assert adi(*args, sub) == pytest.approx(d_min.mean(), rel=1e-12)
        assert adi(*args, sub) <= add(*args, sub) + 1e-9
        assert adi(*args, ctx.pts_mm, tree_model=ctx.tree) == pytest.approx(
            cKDTree(est).query(gt)[0].mean(), rel=1e-9
        )


def test_cli_on_the_real_slice(tmp_path: Path, ycbv_dir: Path, shared_data: Path, capsys) -> None:
    """The issue's command on the real files; Parquet by extension."""
    out = tmp_path / "errors.parquet"
    res = shared_data / "pose_results" / "gdrnppso_ycbv-test.csv"
    rc = main(["pose-errors", "--dataset", str(ycbv_dir), "--results", str(res), "--out", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "matched 55 / 55 instances" in text and "medians:" in text
    df = pd.read_parquet(out)
    assert len(df) == 55
    expected = {
        "scene_id",
        "im_id",
        "obj_id",
        "inst",
        "matched",
        "te",
        "re",
        "add",
        "adi",
        "mssd",
        "mspd",
    }
    assert expected <= set(df.columns)
    assert {f"{c}_rel" for c in ("te", "re", "add", "adi", "mssd", "mspd")} <= set(df.columns)
    np.testing.assert_allclose(df["te_rel"], df["te"] / df["diameter_mm"])
    assert (df["mssd"] >= df["adi"] - 1e-9).all()  # MSSD is a max, ADI a mean of minima
    assert (df["add"] >= df["adi"] - 1e-9).all()
    # GDRNPP on YCB-V is accurate: median translation error of about a centimetre.
    assert 3.0 < df["te"].median() < 20.0


def test_weak_estimator_on_the_real_slice(ycbv_dataset, ycbv_instances, shared_data: Path) -> None:
    from graspbench_core.bop import match_estimates, read_results
    from graspbench_core.pose_errors import pose_error_table

    ests = read_results(shared_data / "pose_results" / "zs6d_ycbv-test.csv")
    df = pose_error_table(ycbv_dataset, match_estimates(ycbv_instances, ests))
    assert len(df) == 55 and df["matched"].all()
    # ZS6D is weak: median translation error ~81 mm per the data README.
    assert df["te"].median() == pytest.approx(81.0, abs=2.0)


def test_cli_bad_input_is_a_clear_error(tmp_path: Path, ycbv_dir: Path, capsys) -> None:
    bad = tmp_path / "x_ycbv-test.csv"
    bad.write_text("scene_id,im_id,obj_id,score,R,t,time\n48,1,1,0.9,1 0 0 0 1 0 0 0,1 2 3,0.1\n")
    rc = main(
        [
            "pose-errors",
            "--dataset",
            str(ycbv_dir),
            "--results",
            str(bad),
            "--out",
            str(tmp_path / "o.csv"),
        ]
    )
    assert rc == 1
    err = capsys.readouterr().err
    assert f"{bad} line 2: R must have 9 space-separated numbers, got 8" in err
    assert not (tmp_path / "o.csv").exists()
    # a slightly sheared R: refused, unless --orthonormalize asks to fix it
    bad.write_text(
        "scene_id,im_id,obj_id,score,R,t,time\n48,1,1,0.9,1 0.02 0 0 1 0 0 0 1,1 2 600,0.1\n"
    )
    argv = ["pose-errors", "--dataset", str(ycbv_dir), "--results", str(bad)]
    assert main([*argv, "--out", str(tmp_path / "o.csv")]) == 1
    assert "rotation is not orthonormal" in capsys.readouterr().err
    assert main([*argv, "--out", str(tmp_path / "o.csv"), "--orthonormalize"]) == 0
    assert (tmp_path / "o.csv").is_file()


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_cli_out_is_atomic_on_a_full_disk(
    tmp_path: Path, ycbv_dir: Path, shared_data: Path, capsys, monkeypatch, suffix: str
) -> None:
    """A disk that fills up mid-write leaves the earlier table in place."""
    import errno

    out = tmp_path / f"errors{suffix}"
    res = shared_data / "pose_results" / "gdrnppso_ycbv-test.csv"
    argv = ["pose-errors", "--dataset", str(ycbv_dir), "--results", str(res), "--out", str(out)]
    assert main(argv) == 0
    before = out.read_bytes()
    writer = "to_csv" if suffix == ".csv" else "to_parquet"
    real = getattr(pd.DataFrame, writer)

    def full_disk(self, target=None, *args, **kwargs):
        """Write the first bytes of the real output to ``target``, then fail like ENOSPC."""
        import io

        buf = io.BytesIO() if writer == "to_parquet" else None
        data = real(self, buf, *args, **kwargs) if buf is not None else real(self, None, **kwargs)
        data = buf.getvalue() if buf is not None else data.encode()
        if target is not None:
            if hasattr(target, "write"):
                target.write(data[:100])
            else:
                Path(target).write_bytes(data[:100])
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(pd.DataFrame, writer, full_disk)
    capsys.readouterr()
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "No space left on device" in err and str(out) in err and len(err.splitlines()) == 1
    assert out.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]  # no temp file left
