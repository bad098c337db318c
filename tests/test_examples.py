"""The numbered scripts in ``examples/`` run on the real data in ``../shared/data`` and print
what they say they print (each one a subprocess, its outputs in a temporary folder).

About 20 s in all on 2 cores: examples 03, 04 and 05 (14 s of it) are marked slow, so the fast
tier runs 01, 02, the package docstring's example and the import check."""

from __future__ import annotations

import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from .conftest import REPO_ROOT, SHARED_DATA, YCBV

EXAMPLES = REPO_ROOT / "examples"
FOUR_OUTCOMES = {"success", "slipped", "no_contact", "collision"}
ERRORS = ["te", "re", "add", "adi", "mssd", "mspd"]


@pytest.fixture(scope="module")
def data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real data not found at {SHARED_DATA}")
    return SHARED_DATA


def _run(script: str, *args: str | Path, cwd: Path) -> str:
    """Run ``examples/<script>`` with this interpreter in ``cwd``; its stdout."""
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, f"{script} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def _field(out: str, name: str) -> str:
    m = re.search(rf"^{name}: (.+)$", out, re.MULTILINE)
    assert m, f"no '{name}:' line in:\n{out}"
    return m.group(1).strip()


def test_examples_are_numbered_and_import_only_the_public_api() -> None:
    import ast

    import graspbench_core

    scripts = sorted(p.name for p in EXAMPLES.glob("*.py"))
    assert scripts == [
        "01_one_trial.py",
        "02_sample_and_save_candidates.py",
        "03_small_experiment.py",
        "04_s_est_per_object.py",
        "05_pose_errors_of_results_csv.py",
    ]
    for name in scripts:
        tree = ast.parse((EXAMPLES / name).read_text(encoding="utf-8"))
        assert ast.get_docstring(tree), name
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("graspbench"):
                assert node.module == "graspbench_core", (name, node.module)
                missing = [a.name for a in node.names if a.name not in graspbench_core.__all__]
                assert missing == [], (name, missing)


def test_the_package_docstring_example_runs(data: Path, tmp_path: Path) -> None:
    """The example at the top of ``graspbench_core/__init__.py``, as written, in a folder that
    holds its ``obj_000002.ply`` (the real YCB-V cracker box)."""
    import graspbench_core

    doc = graspbench_core.__doc__ or ""
    block = doc.split("::\n", 1)[1].split("\n- ", 1)[0]
    code = textwrap.dedent(block)
    assert "load_object_mesh" in code and "run_trial" in code
    (tmp_path / "obj_000002.ply").symlink_to(YCBV / "models" / "obj_000002.ply")
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    outcome = proc.stdout.split()[0]
    assert outcome in FOUR_OUTCOMES, proc.stdout


def test_01_one_trial(data: Path, tmp_path: Path) -> None:
    out = _run("01_one_trial.py", "--data", data, cwd=tmp_path)
    n = int(re.search(r"^sampled (\d+) candidates of franka on obj 6$", out, re.M).group(1))
    assert 0 < n <= 10
    assert _field(out, "outcome") in FOUR_OUTCOMES
    assert _field(out, "reason")
    assert re.search(r"instance scene 4[89]|instance scene 5\d", out)  # a real test image


def test_02_sample_and_save_candidates(data: Path, tmp_path: Path) -> None:
    from graspbench_core import GraspSet

    args = ["--data", data, "--out", tmp_path, "-n", "50"]
    out = _run("02_sample_and_save_candidates.py", *args, cwd=tmp_path)
    path = Path(_field(out, "saved"))
    assert path.parent == tmp_path and path.name == "obj_000006_robotiq_2f_85.npz"
    assert "loaded 50 candidates back, identical: True" in out
    assert "sampled again with seed 0, identical: True" in out
    grasps = GraspSet.load(path)
    assert len(grasps) == 50 and grasps.gripper == "robotiq_2f_85"
    assert grasps.gripper_model_source == "real"
    lo, hi = map(float, re.search(r"^widths ([\d.]+) - ([\d.]+) mm", out, re.M).groups())
    assert lo == pytest.approx(grasps.width_m.min() * 1000, abs=0.05)
    assert hi == pytest.approx(grasps.width_m.max() * 1000, abs=0.05)


@pytest.fixture(scope="module")
def small_experiment(data: Path, tmp_path_factory) -> tuple[Path, str]:
    """Example 03's store (and output), built once for 03's and 04's tests."""
    out_dir = tmp_path_factory.mktemp("small_experiment")
    out = _run("03_small_experiment.py", "--data", data, "--out", out_dir, cwd=out_dir)
    return Path(_field(out, "store")), out


@pytest.mark.slow  # a whole experiment run (with 04, about 6 s)
def test_03_small_experiment(small_experiment: tuple[Path, str]) -> None:
    from graspbench_core import ResultsStore

    store, out = small_experiment
    assert store.is_dir() and store.parent.name.startswith("small_experiment")
    n_rows = int(_field(out, "rows"))
    rows = ResultsStore.open(store, read_only=True).read(categorical=False)
    assert n_rows == len(rows) > 0
    assert set(rows.stage) == {"library", "gt", "est"}
    assert set(rows.obj_id) == {6} and set(rows.gripper) == {"franka"}
    assert (rows[rows.stage == "library"].grasp_id.nunique()) == 10
    assert set(rows.outcome) <= FOUR_OUTCOMES | {"error", "missed"}
    assert "failed: 0" in out
    assert str(REPO_ROOT) not in str(store)


@pytest.mark.slow  # needs example 03's store
def test_04_s_est_per_object(small_experiment: tuple[Path, str], tmp_path: Path) -> None:
    from graspbench_core import ResultsStore

    store, _ = small_experiment
    out = _run("04_s_est_per_object.py", store, cwd=tmp_path)
    line = re.compile(r"^(\S+)\s+(\S+)\s+(\d+|all)\s+(\d+)\s+([\d.]+) \[([\d.]+), ([\d.]+)\]$")
    found = [m.groups() for m in map(line.match, out.splitlines()) if m]
    assert [f[2] for f in found] == ["6", "all"], out
    for estimator, condition, _, n_inst, mean, lo, hi in found:
        assert (estimator, condition) == ("gdrnppso", "gt->gt")
        assert int(n_inst) > 0
        mean, lo, hi = float(mean), float(lo), float(hi)
        assert 0.0 <= lo <= mean <= hi <= 1.0
    # The mean, recomputed here from the raw rows: per instance, the share of its gt successes
    # that also succeed at the estimate (one gripper, so one point per instance).
    rows = ResultsStore.open(store, read_only=True).read(categorical=False)
    ok = rows[rows.outcome == "success"]
    keys = ["scene_id", "im_id", "inst"]
    gt = ok[ok.stage == "gt"].groupby(keys).grasp_id.apply(set)
    est = ok[ok.stage == "est"].groupby(keys).grasp_id.apply(set)
    shares = [len(gt[k] & est.get(k, set())) / len(gt[k]) for k in gt.index if gt[k]]
    assert float(found[0][4]) == pytest.approx(np.mean(shares), abs=5e-4)
    assert int(found[0][3]) == len(shares)


@pytest.mark.slow  # the six errors of all 55 instances, then a check (about 8 s)
def test_05_pose_errors_of_results_csv(data: Path, tmp_path: Path) -> None:
    from graspbench_core import BopDataset, match_estimates, read_results
    from graspbench_core.pose_errors import pose_error_table

    out = _run("05_pose_errors_of_results_csv.py", "--data", data, cwd=tmp_path)
    lines = out.splitlines()
    head = next(
        i for i, ln in enumerate(lines) if ln.split()[:3] == ["obj", "instances", "matched"]
    )
    assert lines[head].split()[3:] == ERRORS
    table = pd.DataFrame(
        [[float(x) for x in ln.split()] for ln in lines[head + 1 :]],
        columns=["obj", "instances", "matched", *ERRORS],
    )
    assert len(table) == 21 and table.instances.sum() == 55  # the slice's 21 objects, 55 GT
    assert (table.matched == table.instances).all()  # GDRNPP detects every instance here
    assert np.isfinite(table[ERRORS].to_numpy()).all() and (table[ERRORS] >= 0).all().all()
    # The library's per-instance table (graspbench pose-errors) gives the same medians; checked
    # on a symmetric can (1), a box (2) and the bowl (13), whose rotation errors are far off.
    dataset = BopDataset(YCBV)
    results = read_results(data / "pose_results" / "gdrnppso_ycbv-test.csv")
    some = [1, 2, 13]
    ref = pose_error_table(dataset, match_estimates(dataset.instances(obj_ids=some), results))
    medians = ref.groupby("obj_id")[ERRORS].median().loc[some]
    printed = table.set_index("obj").loc[some, ERRORS]
    np.testing.assert_allclose(printed.to_numpy(), medians.to_numpy(), atol=0.006)
