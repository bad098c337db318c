"""Experiment config: loading the real YCB-V slice, and every bad input named by file, line, key."""

from __future__ import annotations

import dataclasses
import os
import re
from pathlib import Path

import pytest

from graspbench_core.config import (
    ConfigError,
    Evaluation,
    ExperimentConfig,
    config_hash,
    load_config,
)
from graspbench_core.store import ResultsStore, StoreConfigMismatchError

POSE_RESULTS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "pose_results"
OBJECTS = (1, 5, 12)

TEMPLATE = """\
# experiment config used by the tests
objects = {objects}
grippers = ["franka", "robotiq_2f_85"]

[dataset]
root = "data"
split = "test"

[mesh_sources]
gt = "models"
recon_a = "recon/recon_a"

[[estimators]]
name = "gdrnpp"
mesh = "gt"
results = "{gdrnpp}"

[[estimators]]
name = "zs6d"
mesh = "recon_a"
results = "{zs6d}"

[sampling]
n_candidates = 200
seed = {seed}

[trial]
time_step_s = 0.004166
solver_iterations = 50

[output]
store = "out/store"
"""
CONDITIONS_LINE = 'conditions = ["gt->gt", "gt->recon", "recon->recon"]\n'


@pytest.fixture(autouse=True)
def known_trial_settings(monkeypatch: pytest.MonkeyPatch) -> None:
    """Pin the trial setting names the config accepts (the trial module may change them)."""
    monkeypatch.setattr(
        "graspbench_core.config._known_trial_settings",
        lambda: {"time_step_s": 1 / 240, "solver_iterations": 100, "lift_height_m": 0.15},
    )


@pytest.fixture
def workdir(tmp_path: Path, ycbv_dir: Path) -> Path:
    """A config folder: ``data`` links to the real YCB-V slice, ``recon/recon_a`` holds links to
    three of its GT meshes standing in for a reconstruction (links, never copies)."""
    os.symlink(ycbv_dir, tmp_path / "data")
    recon = tmp_path / "recon" / "recon_a"
    recon.mkdir(parents=True)
    for obj in OBJECTS:
        os.symlink(ycbv_dir / "models" / f"obj_{obj:06d}.ply", recon / f"obj_{obj:06d}.ply")
    return tmp_path


def write(
    workdir: Path, *, seed: int = 0, objects: tuple[int, ...] = OBJECTS, **edits: str
) -> Path:
    text = TEMPLATE.format(
        objects=list(objects),
        seed=seed,
        gdrnpp=POSE_RESULTS / "gdrnppso_ycbv-test.csv",
        zs6d=POSE_RESULTS / "zs6d_ycbv-test.csv",
    )
    text = text.replace("[dataset]\n", "[dataset]\n" + CONDITIONS_LINE)
    for old, new in edits.items():
        old = old.replace("__", " ")
        assert old in text, old
        text = text.replace(old, new)
    path = workdir / "experiment.toml"
    path.write_text(text)
    return path


def line_of(path: Path, needle: str) -> int:
    for i, line in enumerate(path.read_text().splitlines(), 1):
        if needle in line:
            return i
    raise AssertionError(needle)


def test_loads_the_real_slice(workdir: Path, ycbv_dir: Path) -> None:
    cfg = load_config(write(workdir))
    assert isinstance(cfg, ExperimentConfig)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.seed = 3  # type: ignore[misc]
    assert cfg.dataset_root == (workdir / "data").resolve() == ycbv_dir.resolve()
    assert cfg.split_dir.is_dir() and cfg.objects == OBJECTS
    assert cfg.grippers == ("franka", "robotiq_2f_85")
    assert [m.name for m in cfg.mesh_sources] == ["gt", "recon_a"]
    # "models" is not in the config folder: it is found in the dataset root (second rule)
    assert cfg.mesh_source("gt").folder == (ycbv_dir / "models").resolve()
    assert cfg.mesh_source("recon_a").folder == (workdir / "recon" / "recon_a").resolve()
    assert cfg.mesh_path("recon_a", 5).name == "obj_000005.ply"
    assert [e.name for e in cfg.estimators] == ["gdrnpp", "zs6d"]
    assert cfg.estimators[1].results == (POSE_RESULTS / "zs6d_ycbv-test.csv").resolve()
    assert cfg.evaluations() == (
        Evaluation("gt->gt", "gdrnpp", planned_on="gt", est_mesh="gt"),
        Evaluation("gt->recon", "zs6d", planned_on="gt", est_mesh="recon_a"),
        Evaluation("recon->recon", "zs6d", planned_on="recon_a", est_mesh="recon_a"),
    )
    assert (cfg.n_candidates, cfg.seed) == (200, 0)
    assert cfg.trial_overrides == (("solver_iterations", 50), ("time_step_s", 0.004166))
    assert isinstance(cfg.trial_overrides[0][1], int)
    assert cfg.store == (workdir / "out" / "store").resolve()
    with pytest.raises(KeyError, match="unknown mesh source 'nerf'"):
        cfg.mesh_source("nerf")


def test_objects_may_live_in_the_dataset_table(workdir: Path) -> None:
    top = load_config(write(workdir))
    moved = write(
        workdir,
        **{
            "objects = [1, 5, 12]\n": "",
            'split = "test"\n': 'split = "test"\nobjects = [1, 5, 12]\n',
        },
    )
    assert load_config(moved) == top


def test_config_hash_covers_results_changing_settings_only(workdir: Path) -> None:
    base = config_hash(load_config(write(workdir)))
    assert re.fullmatch(r"[0-9a-f]{16}", base)
    assert config_hash(load_config(write(workdir))) == base
    assert config_hash(load_config(write(workdir, objects=(1, 5)))) == base  # adds/drops tasks
    assert config_hash(load_config(write(workdir, seed=1))) != base
    changed = write(workdir, **{"solver_iterations = 50": "solver_iterations = 100"})
    assert config_hash(load_config(changed)) != base
    fewer = write(workdir, **{"n_candidates = 200": "n_candidates = 100"})
    assert config_hash(load_config(fewer)) != base


def test_store_refuses_a_config_with_another_seed(workdir: Path) -> None:
    cfg = load_config(write(workdir))
    ResultsStore.open(cfg.store, config_hash=config_hash(cfg), settings=cfg.store_settings())
    other = load_config(write(workdir, seed=7))
    with pytest.raises(StoreConfigMismatchError, match=r"sampling\.seed: 0 -> 7"):
        ResultsStore.open(
            other.store, config_hash=config_hash(other), settings=other.store_settings()
        )


@pytest.mark.parametrize(
    ("edits", "key", "line_needle", "message"),
    [
        (
            {'"robotiq_2f_85"]': '"robotiq_2f_58"]'},
            "grippers",
            "grippers =",
            "unknown gripper 'robotiq_2f_58'",
        ),
        (
            {"zs6d_ycbv-test.csv": "missing.csv"},
            "estimators[1].results",
            "missing.csv",
            "does not exist",
        ),
        (
            {"gdrnppso_ycbv-test.csv": "LICENSE-gdrnppso-GPL3"},
            "estimators[0].results",
            "LICENSE",
            "not a BOP results CSV header",
        ),
        (
            {'mesh = "recon_a"': 'mesh = "nerf"'},
            "estimators[1].mesh",
            'mesh = "nerf"',
            "not a mesh source",
        ),
        (
            {'"gt->recon", ': '"gt->recon", "gt->nerf", '},
            "dataset.conditions",
            "conditions =",
            "unknown condition 'gt->nerf'",
        ),
        (
            {'split = "test"': 'split = "val"'},
            "dataset.split",
            "split =",
            "split folder .* does not exist",
        ),
        (
            {'root = "data"': 'root = "nowhere"'},
            "dataset.root",
            "root =",
            "dataset root .* does not exist",
        ),
        (
            {'recon_a = "recon/recon_a"': 'recon_a = "recon/none"'},
            "mesh_sources.recon_a",
            "recon_a = ",
            "mesh folder not found",
        ),
        (
            {"n_candidates = 200": "n_candidate = 200"},
            "sampling.n_candidate",
            "n_candidate =",
            "unknown key; expected one of n_candidates, seed",
        ),
        ({"seed = 0": 'seed = "zero"'}, "sampling.seed", "seed =", "expected an integer"),
        (
            {"n_candidates = 200": "n_candidates = 0"},
            "sampling.n_candidates",
            "n_candidates =",
            ">= 1",
        ),
        (
            {"solver_iterations = 50": "solver_iterations = [50]"},
            "trial.solver_iterations",
            "solver_iterations",
            "expected a number",
        ),
        (
            {"objects = [1, 5, 12]": "objects = [1, 1]"},
            "objects",
            "objects =",
            r"listed twice: \[1\]",
        ),
        (
            {"objects = [1, 5, 12]": 'objects = ["obj_1"]'},
            "objects",
            "objects =",
            "expected object ids",
        ),
        (
            {'name = "zs6d"': 'name = "gdrnpp"'},
            "estimators[1].name",
            "[[estimators]]",
            "listed twice",
        ),
        ({'store = "out/store"': 'stor = "out/store"'}, "output.stor", "stor =", "unknown key"),
        ({"[output]": "[outputs]"}, "outputs", "[outputs]", "unknown key"),
        (
            {"solver_iterations = 50": "solver_iterations = 50.5"},
            "trial.solver_iterations",
            "solver_iterations",
            r"expected a int \(default 100\), got 50\.5",
        ),
        (
            {"solver_iterations = 50": "solver_iters = 50"},
            "trial.solver_iters",
            "solver_iters",
            "unknown trial setting; known: lift_height_m, solver_iterations, time_step_s",
        ),
    ],
)
def test_bad_config_names_file_line_and_key(
    workdir: Path, edits: dict[str, str], key: str, line_needle: str, message: str
) -> None:
    path = write(workdir, **edits)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    text = str(err.value)
    assert err.value.key == key, text
    assert re.search(message, text), text
    expected_line = line_of(path, line_needle)
    if key == "estimators[1].name":  # the name line inside the second [[estimators]] table
        lines = path.read_text().splitlines()
        headers = [i for i, line in enumerate(lines, 1) if line == "[[estimators]]"]
        expected_line = headers[1] + 1
        assert lines[expected_line - 1] == 'name = "gdrnpp"'
    assert err.value.line == expected_line, text
    assert text.startswith(f"{path}:{expected_line}: {key}: ")


def test_object_missing_from_a_reconstruction(workdir: Path) -> None:
    path = write(workdir, objects=(1, 5, 12, 20))
    with pytest.raises(ConfigError, match=r"mesh_sources\.recon_a: .*object\(s\) \[20\]"):
        load_config(path)


def test_conditions_need_a_matching_estimator(workdir: Path) -> None:
    path = write(workdir, **{'mesh = "recon_a"': 'mesh = "gt"'})
    with pytest.raises(ConfigError, match="condition 'gt->recon' needs an estimator with a recon"):
        load_config(path)


def test_gt_meshes_need_models_info(workdir: Path, ycbv_dir: Path) -> None:
    bare = workdir / "bare"
    bare.mkdir()
    for obj in OBJECTS:
        os.symlink(ycbv_dir / "models" / f"obj_{obj:06d}.ply", bare / f"obj_{obj:06d}.ply")
    path = write(workdir, **{'gt = "models"': 'gt = "bare"'})
    with pytest.raises(ConfigError, match=r"mesh_sources\.gt: .*no models_info\.json"):
        load_config(path)


def test_syntax_error_and_missing_file(workdir: Path) -> None:
    path = write(workdir, **{"seed = 0": "seed = = 0"})
    with pytest.raises(ConfigError, match=r"not valid TOML: .*line \d+"):
        load_config(path)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_config(workdir / "nope.toml")
    path = write(workdir, **{"[output]\n": "", 'store = "out/store"\n': ""})
    with pytest.raises(ConfigError, match="output: missing table"):
        load_config(path)


def test_gripper_asset_folder(workdir: Path, grippers_dir: Path) -> None:
    header = 'grippers = ["franka", "robotiq_2f_85"]\n'
    cfg = load_config(write(workdir, **{header: header + f'gripper_assets = "{grippers_dir}"\n'}))
    assert cfg.gripper_assets == grippers_dir.resolve()
    path = write(workdir, **{header: header + 'gripper_assets = "no_such_dir"\n'})
    with pytest.raises(
        ConfigError, match=r"gripper_assets: gripper asset folder .* does not exist"
    ):
        load_config(path)


def test_trial_settings_are_checked_against_the_real_trial_module(
    workdir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.undo()  # the real graspbench_core.trial_settings.TrialSettings
    from graspbench_core import config as config_module

    known = config_module._known_trial_settings()
    if known is None:
        pytest.skip("graspbench_core.trial_settings.TrialSettings is not available")
    assert "solver_iterations" in known and "time_step_s" in known
    cfg = load_config(write(workdir, **{"solver_iterations = 50": "lift_height_m = 1"}))
    height = dict(cfg.trial_overrides).get("lift_height_m")
    if isinstance(known.get("lift_height_m"), float):
        assert height == 1.0 and isinstance(height, float)  # int promoted to the float setting


def test_library_only_experiment(workdir: Path) -> None:
    cfg = load_config(write(workdir, **{CONDITIONS_LINE: "conditions = []\n"}))
    assert cfg.conditions == () and cfg.evaluations() == ()
    assert [m.name for m in cfg.mesh_sources] == ["gt", "recon_a"]  # S_gen on both


@pytest.mark.parametrize(
    ("edit", "key", "message"),
    [
        ("time_step_s = 0", "trial.time_step_s", "expected a positive number, got 0.0"),
        ("time_step_s = nan", "trial.time_step_s", "expected a positive number, got nan"),
        ("time_step_s = inf", "trial.time_step_s", "expected a positive number, got inf"),
        ("hold_time_s = -1", "trial.hold_time_s", "expected a number >= 0"),
        ('protocol = "slow"', "trial.protocol", "expected one of 'fast', 'reference'"),
        ("solver_iterations = 0", "trial.solver_iterations", "integer >= 1"),
        (
            "solver_iterations = 100000000000000000000",
            "trial.solver_iterations",
            "expected an integer in 0 .. 2,147,483,647",
        ),
        ("object_mass_kg = -0.2", "trial.object_mass_kg", "positive number"),
    ],
)
def test_bad_trial_values_fail_at_load_naming_file_line_and_key(
    workdir: Path, monkeypatch: pytest.MonkeyPatch, edit: str, key: str, message: str
) -> None:
    """With the real TrialSettings, before any store exists."""
    monkeypatch.undo()
    path = write(workdir, **{"time_step_s = 0.004166\nsolver_iterations = 50": edit})
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert err.value.key == key and message in str(err.value), str(err.value)
    name = edit.split(" =")[0]
    assert str(err.value).startswith(f"{path}:{line_of(path, name)}: {key}: ")
    assert not (workdir / "out").exists()


@pytest.mark.parametrize("value", ["1e20", "100000000000000000000", "1000001"])
def test_n_candidates_is_bounded(workdir: Path, value: str) -> None:
    path = write(workdir, **{"n_candidates = 200": f"n_candidates = {value}"})
    with pytest.raises(ConfigError, match=r"sampling\.n_candidates: expected an integer") as err:
        load_config(path)
    assert err.value.line == line_of(path, "n_candidates =")


def test_a_non_utf8_config_names_the_file_and_line(workdir: Path) -> None:
    path = write(workdir)
    lines = path.read_bytes().split(b"\n")
    lines[3] = lines[3] + b" # caf\xe9"
    path.write_bytes(b"\n".join(lines))
    with pytest.raises(ConfigError, match=r"not UTF-8 text") as err:
        load_config(path)
    assert str(err.value).startswith(f"{path}:4: (encoding): ")
