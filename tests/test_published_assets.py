"""The published code's released assets read in their own layout: a small tree written here in
that layout from real data (real YCB-V meshes moved to metres, real estimates renamed)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from graspbench_core.config import ConfigError, load_config
from graspbench_core.meshes import load_object_mesh

from .conftest import POSE_RESULTS, YCBV, experiment_toml

RECON = YCBV / "recon" / "berkeley_poisson"
OBJ = 6


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("GRASPBENCH_CACHE", str(tmp_path / "cache"))


def _write_release(root: Path) -> Path:
    """``root/ycbv``: GT (the BOP model in metres) and one reconstruction method ``Poisson``
    (the real Poisson reconstruction in metres), each with an estimator CSV (real GDRNPP and
    ZS6D rows under the release's names)."""
    ycbv = root / "ycbv"
    for method, src in (("GT", YCBV / "models"), ("Poisson", RECON)):
        meshes = ycbv / method / "meshes"
        meshes.mkdir(parents=True)
        mesh = load_object_mesh(src / f"obj_{OBJ:06d}.ply")  # mm file, metres in memory
        mesh.export(meshes / f"obj_{OBJ:06d}.obj")  # the release stores metres
        (ycbv / method / "pose_estimates").mkdir()
    shutil.copy(
        POSE_RESULTS / "gdrnppso_ycbv-test.csv", ycbv / "GT/pose_estimates/FoundationPose.csv"
    )
    shutil.copy(POSE_RESULTS / "zs6d_ycbv-test.csv", ycbv / "Poisson/pose_estimates/MegaPose.csv")
    return ycbv


def _config(
    tmp_path: Path, ycbv: Path, *, extra: str = "", conditions=("gt->gt",), n: int = 3
) -> Path:
    return experiment_toml(
        tmp_path / "exp.toml",
        store=tmp_path / "store",
        objects=(OBJ,),
        n_candidates=n,
        results=None,
        conditions=conditions,
        extra=f'[published_assets]\nroot = "{ycbv}"\n{extra}',
    )


def test_every_method_is_a_mesh_source_and_every_csv_an_estimator(tmp_path) -> None:
    ycbv = _write_release(tmp_path / "assets")
    cfg = load_config(_config(tmp_path, ycbv, conditions=("gt->gt", "gt->recon", "recon->recon")))
    assert [m.name for m in cfg.mesh_sources] == ["gt", "Poisson"]  # GT/meshes: not a source
    assert [(e.name, e.mesh) for e in cfg.estimators] == [
        ("FoundationPose", "gt"),
        ("MegaPose-Poisson", "Poisson"),
    ]
    assert {(e.condition, e.estimator) for e in cfg.evaluations()} == {
        ("gt->gt", "FoundationPose"),
        ("gt->recon", "MegaPose-Poisson"),
        ("recon->recon", "MegaPose-Poisson"),
    }
    # the reconstruction's metre mesh, read back through the mm mesh source: the same surface
    converted = load_object_mesh(cfg.mesh_path("Poisson", OBJ))
    original = load_object_mesh(RECON / f"obj_{OBJ:06d}.ply")
    assert converted.faces.shape == original.faces.shape
    assert np.abs(converted.vertices - original.vertices).max() < 1e-7  # metres
    # made once: a second load reuses the converted folder
    again = load_config(_config(tmp_path, ycbv))
    assert again.mesh_path("Poisson", OBJ) == cfg.mesh_path("Poisson", OBJ)


def test_methods_and_estimators_can_be_chosen(tmp_path) -> None:
    ycbv = _write_release(tmp_path / "assets")
    cfg = load_config(_config(tmp_path, ycbv, extra='methods = ["GT"]\n'))
    assert [m.name for m in cfg.mesh_sources] == ["gt"]
    assert [e.name for e in cfg.estimators] == ["FoundationPose"]
    with pytest.raises(ConfigError, match=r"no pose_estimates/PoseCNN\.csv"):
        load_config(_config(tmp_path, ycbv, extra='estimators = ["PoseCNN"]\n'))
    with pytest.raises(ConfigError, match=r"no folder VolSDF/ \(found: GT, Poisson\)"):
        load_config(_config(tmp_path, ycbv, extra='methods = ["VolSDF"]\n'))


def test_a_missing_mesh_or_a_bad_csv_is_named(tmp_path) -> None:
    ycbv = _write_release(tmp_path / "assets")
    (ycbv / f"Poisson/meshes/obj_{OBJ:06d}.obj").unlink()
    with pytest.raises(ConfigError, match=rf"Poisson/meshes/obj_{OBJ:06d}\.obj: missing"):
        load_config(_config(tmp_path, ycbv))
    ycbv = _write_release(tmp_path / "assets2")
    (ycbv / "GT/pose_estimates/FoundationPose.csv").write_text("obj,R,t\n1,2,3\n")
    with pytest.raises(ConfigError, match=r"FoundationPose\.csv:1: header 'obj,R,t'"):
        load_config(_config(tmp_path, ycbv))


@pytest.mark.slow  # a small run of the three conditions
def test_the_papers_three_conditions_run_from_one_config(tmp_path) -> None:
    from graspbench_core.runner import run_experiment
    from graspbench_core.store import ResultsStore

    ycbv = _write_release(tmp_path / "assets")
    conditions = ("gt->gt", "gt->recon", "recon->recon")
    cfg = load_config(_config(tmp_path, ycbv, conditions=conditions, n=16))
    summary = run_experiment(cfg, executor="serial")
    assert not summary.tasks_failed
    rows = ResultsStore.open(cfg.store, read_only=True).read(categorical=False)
    evaluated = rows[rows["stage"].isin(["gt", "est"])]
    assert set(evaluated["condition"]) == {"gt->gt", "gt->recon", "recon->recon"}, rows.groupby(
        ["stage", "condition"], dropna=False
    ).size()
    lib = rows[rows["stage"] == "library"]
    assert set(lib["mesh_source"]) == {"gt", "Poisson"}


def test_the_table_takes_the_documented_keys(tmp_path) -> None:
    from graspbench_core.config_reference import reference

    table = next(t for t in reference() if t.name == "published_assets")
    ycbv = _write_release(tmp_path / "assets")
    with pytest.raises(ConfigError, match=r"known: root, methods, estimators|expected one of") as e:
        load_config(_config(tmp_path, ycbv, extra="colour = 1\n"))
    assert e.value.key == "published_assets.colour"
    assert {k.name for k in table.keys} == {"root", "methods", "estimators"}
    assert table.commented and not table.required
    with pytest.raises(ConfigError, match=r"published_assets\.root"):
        load_config(_config(tmp_path, tmp_path / "nowhere"))


def test_the_inspector_opens_such_an_experiment(tmp_path) -> None:
    from app.model.data import InspectorData

    ycbv = _write_release(tmp_path / "assets")
    conditions = ("gt->gt", "gt->recon", "recon->recon")
    cfg = load_config(_config(tmp_path, ycbv, conditions=conditions))
    data = InspectorData.from_config(cfg)
    assert not [p for p in data.problems if "Poisson" in p or "published" in p], data.problems
    assert data.estimators == ["FoundationPose", "MegaPose-Poisson"]
    assert sorted(data.conditions("MegaPose-Poisson")) == ["Poisson->Poisson", "gt->Poisson"]
    assert data.mesh_sources() == ["gt", "Poisson"]
