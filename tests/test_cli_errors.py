"""Every CLI error is one line naming the file: malformed inputs a user can pass (issue 16,
items 7 and 9), on the real slice and the real gripper models."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from graspbench_core.cli import main

MESH = "obj_000002.ply"


def _one_line_error(capsys, *names: str) -> str:
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert "Traceback" not in captured.err, captured.err
    assert len(err.splitlines()) == 1, err
    assert err.startswith("graspbench "), err
    for name in names:
        assert name in err, (name, err)
    return err


@pytest.fixture
def broken_franka(tmp_path: Path, grippers_dir: Path) -> Path:
    """A gripper folder whose franka/model.urdf is cut off mid-element (its meshes linked)."""
    folder = tmp_path / "grippers" / "franka"
    folder.mkdir(parents=True)
    src = grippers_dir / "franka"
    for p in src.iterdir():
        if p.name != "model.urdf":
            os.symlink(p, folder / p.name)
    text = (src / "model.urdf").read_text()
    (folder / "model.urdf").write_text(text[: len(text) // 2])
    return folder.parent


@pytest.fixture(scope="module")
def grasps_npz(tmp_path_factory, ycbv_dir: Path, grippers_dir: Path) -> Path:
    out = tmp_path_factory.mktemp("grasps") / "g.npz"
    mesh = ycbv_dir / "models" / MESH
    argv = ["sample", "--mesh", str(mesh), "--gripper", "franka", "-n", "4"]
    assert main([*argv, "--grippers", str(grippers_dir), "--out", str(out)]) == 0
    return out


def test_sample_with_a_malformed_urdf(broken_franka: Path, ycbv_dir: Path, tmp_path, capsys):
    mesh = ycbv_dir / "models" / MESH
    argv = ["sample", "--mesh", str(mesh), "--gripper", "franka", "--grippers", str(broken_franka)]
    assert main([*argv, "--out", str(tmp_path / "g.npz")]) == 1
    _one_line_error(capsys, str(broken_franka / "franka" / "model.urdf"))
    assert not (tmp_path / "g.npz").exists()


def test_trial_with_a_malformed_urdf(broken_franka: Path, ycbv_dir: Path, grasps_npz, capsys):
    mesh = ycbv_dir / "models" / MESH
    argv = ["trial", "--mesh", str(mesh), "--gripper", "franka", "--grippers", str(broken_franka)]
    assert main([*argv, "--grasps", str(grasps_npz), "--grasp-id", "0"]) == 1
    _one_line_error(capsys, str(broken_franka / "franka" / "model.urdf"))


@pytest.mark.parametrize("where", [0.1, 0.5, 0.9, "truncate"])
def test_trial_with_a_corrupt_npz(
    ycbv_dir: Path, grippers_dir: Path, grasps_npz: Path, tmp_path: Path, capsys, where
):
    data = bytearray(grasps_npz.read_bytes())
    if where == "truncate":
        data = data[: len(data) // 3]
    else:
        data[int(len(data) * where)] ^= 0x55
    bad = tmp_path / "bad.npz"
    bad.write_bytes(bytes(data))
    mesh = ycbv_dir / "models" / MESH
    argv = ["trial", "--mesh", str(mesh), "--gripper", "franka", "--grippers", str(grippers_dir)]
    rc = main([*argv, "--grasps", str(bad), "--grasp-id", "0"])
    if rc == 0:  # a flip in bytes nobody reads (zip padding) may be harmless
        assert where != "truncate"
        return
    assert rc == 1
    _one_line_error(capsys, str(bad))
