"""Every CLI error is one line naming the file: malformed inputs a user can pass, on the real
slice and the real gripper models."""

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


# ------------------------------------------------------------- the store's files


@pytest.fixture(scope="module")
def built_store(tmp_path_factory) -> Path:
    """A small finished experiment on the real slice (config beside its store)."""
    from graspbench_core.config import load_config
    from graspbench_core.runner import run_experiment

    from .conftest import experiment_toml

    tmp = tmp_path_factory.mktemp("built")
    cfg = load_config(experiment_toml(tmp / "e.toml", store=tmp / "store", n_candidates=4))
    summary = run_experiment(cfg, executor="serial")
    assert not summary.tasks_failed
    return tmp


@pytest.fixture
def store_copy(built_store: Path, tmp_path: Path) -> Path:
    import shutil

    from .conftest import experiment_toml

    shutil.copytree(built_store / "store", tmp_path / "store")
    experiment_toml(tmp_path / "e.toml", store=tmp_path / "store", n_candidates=4)
    return tmp_path


def test_a_damaged_segment_is_named(store_copy: Path, capsys) -> None:
    store = store_copy / "store"
    [segment] = (store / "segments").glob("*.parquet")
    data = bytearray(segment.read_bytes())
    data[len(data) // 2] ^= 0xFF
    data[-6] ^= 0xFF  # the footer too: its length field (a flip inside its metadata may be benign)
    segment.write_bytes(bytes(data))
    assert main(["status", str(store)]) == 1
    _one_line_error(capsys, str(segment), "damaged results file")


@pytest.mark.parametrize("text", ['{"tasks": [', '{"tasks": 3}', "[1, 2]", '{"x": 1}'])
def test_a_bad_plan_is_named(store_copy: Path, capsys, text: str) -> None:
    store = store_copy / "store"
    (store / "plan.json").write_text(text)
    assert main(["status", str(store)]) == 1
    _one_line_error(capsys, str(store / "plan.json"))


def test_a_non_utf8_config_is_named(store_copy: Path, capsys) -> None:
    cfg = store_copy / "e.toml"
    cfg.write_bytes(cfg.read_bytes().replace(b"[sampling]", b"[sampling] # \xff\xfe"))
    assert main(["run", str(cfg), "--executor", "serial"]) == 1
    _one_line_error(capsys, str(cfg), "not UTF-8")


_HOLD_LOCK = """
import sys, time
from graspbench_core.store import ResultsStore
store = ResultsStore.open(sys.argv[1], config_hash=ResultsStore.open(sys.argv[1],
    read_only=True).config_hashes[-1])
with store.run_lock():
    print("locked", flush=True)
    time.sleep(600)
"""


def test_a_second_run_on_the_same_store_refuses_and_a_dead_holder_frees_it(
    store_copy: Path, capsys
) -> None:
    import signal
    import subprocess
    import sys

    store = store_copy / "store"
    holder = subprocess.Popen(
        [sys.executable, "-c", _HOLD_LOCK, str(store)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert main(["run", str(store_copy / "e.toml"), "--executor", "serial"]) == 1
        err = _one_line_error(capsys, str(store), f"pid {holder.pid}")
        assert "in use by another graspbench run" in err
    finally:
        holder.send_signal(signal.SIGKILL)  # dies holding the lock: no clean-up runs
        holder.wait()
    assert main(["run", str(store_copy / "e.toml"), "--executor", "serial"]) == 0


# ------------------------------------------------------------------ output paths


def test_trial_record_into_a_missing_folder_is_created_first(
    ycbv_dir: Path, grippers_dir: Path, grasps_npz: Path, tmp_path: Path, capsys
) -> None:
    record = tmp_path / "new" / "deeper" / "rec.json"
    mesh = ycbv_dir / "models" / MESH
    argv = ["trial", "--mesh", str(mesh), "--gripper", "franka", "--grippers", str(grippers_dir)]
    assert (
        main([*argv, "--grasps", str(grasps_npz), "--grasp-id", "0", "--record", str(record)]) == 0
    )
    assert record.is_file() and record.stat().st_size > 0


def test_trial_record_into_an_impossible_folder_fails_before_the_trial(
    ycbv_dir: Path, grippers_dir: Path, grasps_npz: Path, tmp_path: Path, capsys, monkeypatch
) -> None:
    import graspbench_core.trial

    def no_trial(*args, **kwargs):
        raise AssertionError("the trial ran before the --record path was checked")

    monkeypatch.setattr(graspbench_core.trial, "run_trial", no_trial)
    (tmp_path / "a_file").write_text("x")
    record = tmp_path / "a_file" / "rec.json"
    mesh = ycbv_dir / "models" / MESH
    argv = ["trial", "--mesh", str(mesh), "--gripper", "franka", "--grippers", str(grippers_dir)]
    assert (
        main([*argv, "--grasps", str(grasps_npz), "--grasp-id", "0", "--record", str(record)]) == 1
    )
    _one_line_error(capsys, str(record))


def test_sample_out_an_existing_folder_writes_inside_it(
    ycbv_dir: Path, grippers_dir: Path, tmp_path: Path, capsys
) -> None:
    from graspbench_core.grasps import load_grasps

    out_dir = tmp_path / "sets"
    out_dir.mkdir()
    mesh = ycbv_dir / "models" / MESH
    argv = ["sample", "--mesh", str(mesh), "--gripper", "franka", "-n", "3"]
    assert main([*argv, "--grippers", str(grippers_dir), "--out", str(out_dir)]) == 0
    written = out_dir / "obj_000002_franka.npz"
    assert f"wrote {written}" in capsys.readouterr().out
    assert len(load_grasps(written)) == 3
    assert not (tmp_path / "sets.npz").exists()


def test_serve_refuses_a_bad_experiment_file_as_run_does(tmp_path: Path, capsys) -> None:
    """``serve CONFIG`` checks the experiment file before any server starts, with the same
    ``file:line: key: what`` message as ``run``."""
    from .conftest import experiment_toml

    cfg = experiment_toml(tmp_path / "e.toml", store=tmp_path / "store")
    cfg.write_text(cfg.read_text().replace("n_candidates = 12", "n_candidates = -4"))
    assert main(["run", str(cfg), "--executor", "serial"]) == 1
    run_err = _one_line_error(capsys, str(cfg), "n_candidates")
    assert main(["serve", str(cfg), "--port", "0"]) == 1
    serve_err = _one_line_error(capsys, str(cfg), "n_candidates")
    assert serve_err.split(":", 1)[1] == run_err.split(":", 1)[1]
    assert main(["serve", str(cfg), "--dataset", str(tmp_path)]) == 1
    _one_line_error(capsys, "--dataset", "cannot be combined")


def test_an_output_that_is_an_input_is_refused_and_the_input_kept(
    ycbv_dir: Path, grippers_dir: Path, grasps_npz: Path, tmp_path: Path, capsys
) -> None:
    """``pose-errors --out X --results X`` (and the like) would overwrite the input: refused,
    naming both options, with the input byte for byte as it was (also through a symlink)."""
    from .conftest import POSE_RESULTS

    results = tmp_path / "gdrnppso_ycbv-test.csv"
    results.write_bytes((POSE_RESULTS / "gdrnppso_ycbv-test.csv").read_bytes())
    before = results.read_bytes()
    link = tmp_path / "link.csv"
    link.symlink_to(results)
    for out in (results, link):
        argv = ["pose-errors", "--dataset", str(ycbv_dir), "--results", str(results)]
        assert main([*argv, "--out", str(out)]) == 1
        _one_line_error(capsys, "--out", "--results input")
        assert results.read_bytes() == before
    # sample --out onto its own mesh, trial --record onto its grasps
    mesh = tmp_path / MESH
    mesh.write_bytes((ycbv_dir / "models" / MESH).read_bytes())
    argv = ["sample", "--mesh", str(mesh), "--gripper", "franka", "--grippers", str(grippers_dir)]
    assert main([*argv, "--out", str(mesh)]) == 1
    _one_line_error(capsys, "--out", "--mesh input")
    assert mesh.read_bytes() == (ycbv_dir / "models" / MESH).read_bytes()
    grasps = grasps_npz.read_bytes()
    argv = ["trial", "--mesh", str(mesh), "--gripper", "franka", "--grippers", str(grippers_dir)]
    argv += ["--grasps", str(grasps_npz), "--grasp-id", "0"]
    assert main([*argv, "--record", str(grasps_npz)]) == 1
    _one_line_error(capsys, "--record", "--grasps input")
    assert grasps_npz.read_bytes() == grasps


def _ply_with_a_nan_vertex(tmp_path: Path, ycbv_dir: Path) -> Path:
    """The real obj 2 mesh as ASCII PLY with one coordinate of vertex 7 replaced by nan."""
    import trimesh

    mesh = trimesh.load(ycbv_dir / "models" / MESH, force="mesh", process=False)
    text = mesh.export(file_type="ply", encoding="ascii")
    text = text.decode() if isinstance(text, bytes) else text
    head, body = text.split("end_header\n", 1)
    rows = body.split("\n")
    values = rows[7].split()
    values[1] = "nan"
    rows[7] = " ".join(values)
    out = tmp_path / "nan_vertex.ply"
    out.write_text(head + "end_header\n" + "\n".join(rows))
    return out


def test_a_mesh_with_a_nan_vertex_is_refused_before_sampling_and_trials(
    ycbv_dir: Path, grippers_dir: Path, grasps_npz: Path, tmp_path: Path, capsys
) -> None:
    """Processing would drop the vertex and its faces (a hole) without a word: refused when
    read, naming the file and the vertex; in memory, by the sampler and the trial too."""
    import numpy as np

    from graspbench_core import get_gripper, run_trial, sample_antipodal_grasps
    from graspbench_core.meshes import load_object_mesh

    bad = _ply_with_a_nan_vertex(tmp_path, ycbv_dir)
    argv = ["sample", "--mesh", str(bad), "--gripper", "franka", "--grippers", str(grippers_dir)]
    assert main([*argv, "--out", str(tmp_path / "g.npz")]) == 1
    _one_line_error(capsys, str(bad), "vertex 7 of", "expected finite coordinates")
    assert not (tmp_path / "g.npz").exists()
    argv = ["trial", "--mesh", str(bad), "--gripper", "franka", "--grippers", str(grippers_dir)]
    assert main([*argv, "--grasps", str(grasps_npz), "--grasp-id", "0"]) == 1
    _one_line_error(capsys, str(bad), "vertex 7 of")
    good = load_object_mesh(ycbv_dir / "models" / MESH)
    broken = good.copy()
    broken.vertices[3] = [np.nan, 0.0, 0.0]
    spec = get_gripper("franka", grippers_dir=grippers_dir)
    with pytest.raises(ValueError, match=r"vertex 3 of .* expected finite coordinates"):
        sample_antipodal_grasps(broken, spec, n_candidates=4)
    with pytest.raises(ValueError, match="vertex 3 of"):
        run_trial(spec, broken, np.eye(4), np.eye(4), 0.04)


@pytest.mark.parametrize(
    ("setting", "value", "expected"),
    [
        ("gravity_m_s2", "9.81", "expected a negative number"),
        ("gravity_m_s2", "nan", "expected a negative number"),
        ("time_step_s", "10.0", r"expected a physics step of 1e-05 to 0\.02 s"),
        ("time_step_s", "1e-9", r"expected a physics step of 1e-05 to 0\.02 s"),
    ],
)
def test_physically_impossible_trial_settings_are_refused_at_load(
    tmp_path: Path, setting: str, value: str, expected: str
) -> None:
    from graspbench_core.config import ConfigError, load_config

    from .conftest import experiment_toml

    path = experiment_toml(
        tmp_path / "exp.toml", store=tmp_path / "s", extra=f"[trial]\n{setting} = {value}\n"
    )
    with pytest.raises(ConfigError, match=expected) as err:
        load_config(path)
    assert err.value.key == f"trial.{setting}" and "exp.toml:" in str(err.value)


def test_one_row_in_metres_among_millimetres_is_named_by_line(
    ycbv_dir: Path, tmp_path: Path, capsys
) -> None:
    """The real GDRNPP file with the t of its line 3 in metres: the file's median stays
    plausible, so only the row against its GT instance shows it; pose-errors and run refuse
    naming the line, data check reports it."""
    from graspbench_core.config import load_config
    from graspbench_core.runner import run_experiment

    from .conftest import POSE_RESULTS, experiment_toml

    lines = (POSE_RESULTS / "gdrnppso_ycbv-test.csv").read_text().splitlines()
    cols = lines[2].split(",")
    cols[5] = " ".join(f"{float(x) / 1000:.6f}" for x in cols[5].split())
    lines[2] = ",".join(cols)
    results = tmp_path / "gdrnppso_ycbv-test.csv"
    results.write_text("\n".join(lines) + "\n")
    where = f"{results} line 3: t is"
    argv = ["pose-errors", "--dataset", str(ycbv_dir), "--results", str(results)]
    assert main([*argv, "--out", str(tmp_path / "errors.csv")]) == 1
    err = _one_line_error(capsys, where, "looks like metres", "multiply by 1000")
    assert "object 6" in err and not (tmp_path / "errors.csv").exists()
    assert main(["data", "check", str(ycbv_dir), "--no-meshes", "--results", str(results)]) == 1
    assert where in capsys.readouterr().out
    cfg = load_config(
        experiment_toml(tmp_path / "exp.toml", store=tmp_path / "s", objects=(6,), results=results)
    )
    with pytest.raises(ValueError, match=rf"{results} line 3: t is .* looks like metres"):
        run_experiment(cfg, executor="serial")
