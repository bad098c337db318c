"""Shared fixtures: paths to the real test data in ``../shared/data`` (never copied here)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO_ROOT.parent / "shared" / "data"
YCBV = SHARED_DATA / "ycbv"
GRIPPERS_DIR = SHARED_DATA / "grippers" / "burg_toolkit"
POSE_RESULTS = SHARED_DATA / "pose_results"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.fail(f"real test data not found at {SHARED_DATA}")
    return SHARED_DATA


@pytest.fixture(scope="session")
def ycbv_dir(shared_data: Path) -> Path:
    return YCBV


@pytest.fixture(scope="session")
def grippers_dir(shared_data: Path) -> Path:
    return GRIPPERS_DIR


@pytest.fixture(scope="session")
def ycbv_dataset(ycbv_dir: Path):
    """The real YCB-V slice as a BopDataset (meshes load once per test session)."""
    from graspbench_core.bop import BopDataset

    return BopDataset(ycbv_dir)


@pytest.fixture(scope="session")
def ycbv_instances(ycbv_dataset):
    """The 55 real GT instances of the slice."""
    return ycbv_dataset.instances()


def experiment_toml(
    path: Path,
    *,
    store: Path,
    objects=(2,),
    grippers=("franka",),
    n_candidates: int = 12,
    seed: int = 3,
    conditions=("gt->gt",),
    results: Path | None = POSE_RESULTS / "gdrnppso_ycbv-test.csv",
    sampling_extra: str = "",
    extra: str = "",
) -> Path:
    """Write an experiment config on the real slice (GT meshes, real grippers; one GDRNPP-like
    estimator reading ``results`` unless None) and return its path."""
    estimator = (
        f'[[estimators]]\nname = "gdrnppso"\nmesh = "gt"\nresults = "{results}"\n'
        if results is not None
        else ""
    )
    path.write_text(
        f"""
objects = {list(objects)}
grippers = {json.dumps(list(grippers))}
gripper_assets = "{GRIPPERS_DIR}"
conditions = {json.dumps(list(conditions))}

[dataset]
root = "{YCBV}"
split = "test"

[mesh_sources]
gt = "{YCBV / "models"}"

{estimator}
[sampling]
n_candidates = {n_candidates}
seed = {seed}
{sampling_extra}
{extra}
[output]
store = "{store}"
"""
    )
    return path
