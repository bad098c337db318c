"""Replays as videos and the tolerance sweep from the command line, on real data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from graspbench_core.cli import main


@pytest.fixture(scope="module")
def tuna_grasps(tmp_path_factory, ycbv_dir: Path, grippers_dir: Path) -> tuple[Path, list[str]]:
    out = tmp_path_factory.mktemp("grasps") / "g.npz"
    base = ["--mesh", str(ycbv_dir / "models" / "obj_000006.ply"), "--gripper", "franka"]
    base += ["--grippers", str(grippers_dir)]
    assert main(["sample", *base, "-n", "12", "--out", str(out)]) == 0
    return out, base


def test_trial_video_is_a_decodable_mp4_of_the_replay(tuna_grasps, tmp_path, capsys) -> None:
    import av

    grasps, base = tuna_grasps
    out = tmp_path / "t.mp4"
    for k in range(12):  # a grasp that gets past the approach (a collision has 1-3 frames)
        argv = ["trial", *base, "--grasps", str(grasps), "--grasp-id", str(k)]
        argv += ["--pose-error", "4 0 0 0 0 3"]
        assert main([*argv, "--json"]) == 0
        if json.loads(capsys.readouterr().out.strip().splitlines()[-1])["n_steps"] > 50:
            break
    assert main([*argv, "--video", str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    with av.open(str(out)) as video:
        frames = [f.to_image() for f in video.decode(video=0)]
    assert len(frames) > 5, result
    px = np.asarray(frames[-1]).reshape(-1, 3).astype(int)
    red = (px[:, 0] > 150) & (px[:, 1] < 90) & (px[:, 2] < 90)  # the estimate / gripper
    green = (abs(px[:, 1] - 170) < 45) & (px[:, 0] < 90)  # the GT object
    assert red.sum() > 200 and green.sum() > 200, (red.sum(), green.sum())
    gif = tmp_path / "t.gif"
    assert main([*argv, "--video", str(gif)]) == 0
    from PIL import Image

    assert Image.open(gif).n_frames > 5
    assert main([*argv, "--video", str(tmp_path / "t.avi")]) == 1
    assert "expected a .mp4 or .gif" in capsys.readouterr().err


def test_tolerance_command_prints_the_sweep(tuna_grasps, capsys) -> None:
    grasps, base = tuna_grasps
    argv = ["tolerance", *base, "--grasps", str(grasps), "--grasp-id", "0", "--json"]
    assert main([*argv, "--axis", "tx", "--amplitude", "60", "--steps", "4"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["t_mm"] == pytest.approx([0.0, 20.0, 40.0, 60.0])
    assert len(out["outcomes"]) == 4 and out["summary"]
    assert main([*argv]) == 1  # neither --pose-error nor --axis
    assert "--pose-error" in capsys.readouterr().err
