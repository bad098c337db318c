"""``benchmarks/reconstructions.py``'s tables: on hand-made points and on a tiny real run."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def _load(name: str):
    if str(BENCHMARKS) not in sys.path:  # the benchmark imports its sibling ycbv_slice
        sys.path.insert(0, str(BENCHMARKS))
    spec = importlib.util.spec_from_file_location(f"bench_{name}", BENCHMARKS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up while defined
    spec.loader.exec_module(module)
    return module


def test_spearman_interval_on_hand_made_points() -> None:
    rc = _load("reconstructions")
    x = np.arange(6.0)
    assert rc.spearman_ci(x, x**3)[:3] == (pytest.approx(1.0),) * 3
    rho, lo, hi, p = rc.spearman_ci(x, -x)
    assert rho == pytest.approx(-1.0) and lo == pytest.approx(-1.0) and hi == pytest.approx(-1.0)
    assert p < 0.01
    assert all(np.isnan(rc.spearman_ci(x, np.ones(6))))  # a constant drop: undefined
    assert all(np.isnan(rc.spearman_ci(x[:2], x[:2])))  # two points: undefined
    y = np.array([0.1, 0.4, 0.2, 0.5, 0.3, 0.6])
    rho, lo, hi, _ = rc.spearman_ci(x, y, seed=3)
    # ranks of y 1 4 2 5 3 6: sum d^2 = 10, rho = 1 - 6 * 10 / (6 * 35) = 5 / 7
    assert -1.0 <= lo <= rho <= hi <= 1.0 and rho == pytest.approx(5 / 7)
    assert rc.spearman_ci(x, y, seed=3) == rc.spearman_ci(x, y, seed=3)


def test_reconstruction_tables_on_a_tiny_real_run(tmp_path, monkeypatch) -> None:
    """4 objects x franka x 6 candidates on the GT meshes and the real Poisson reconstructions
    (about 10 s, V-HACD included): both readings from their own rows, the registration's
    errors, bounded correlations."""
    monkeypatch.setenv("GRASPBENCH_CACHE", str(tmp_path / "gbcache"))
    rc = _load("reconstructions")
    objects = [6, 10, 18, 21]
    config = rc.write_config(
        tmp_path / "recon.toml",
        objects=objects,
        grippers=["franka"],
        n_candidates=6,
        store=tmp_path / "store",
    )
    rows, empty, summary = rc.run(config, executor="serial", workers=None)
    assert not summary.tasks_failed and not empty
    t = rc.build_tables(rows, empty)

    # both readings, each from its own stage's rows, linked by grasp id
    recon = rows[rows["mesh_source"] == rc.RECON]
    lib, on_gt = (recon[recon["stage"] == s] for s in ("library", "library_on_gt"))
    assert len(lib) == len(on_gt) == 6 * len(objects)
    for _, pair in t.pairs.iterrows():
        mine = lib[lib["obj_id"] == pair.obj_id]
        theirs = on_gt[on_gt["obj_id"] == pair.obj_id]
        assert sorted(mine["grasp_id"]) == sorted(theirs["grasp_id"])
        assert pair.recon == pytest.approx((mine["outcome"] == "success").mean())
        assert pair.recon_on_gt == pytest.approx((theirs["outcome"] == "success").mean())
    text = rc.format_tables(t)
    assert "recon (sim on recon)" in text and "recon -> GT object" in text
    for _, g in t.grippers.iterrows():
        for col, _ in rc.READINGS:
            assert 0.0 <= g[f"{col}_lo"] <= g[col] <= g[f"{col}_hi"] <= 1.0

    # the transfer share: recon successes whose candidate also succeeds on the GT object
    ok = lib.loc[lib["outcome"] == "success", ["obj_id", "grasp_id"]]
    held = ok.merge(on_gt, on=["obj_id", "grasp_id"])["outcome"].eq("success").mean()
    assert t.transfer.set_index("gripper").loc["all", "held"] == pytest.approx(held)
    assert int(t.transitions.loc["total", "total"]) == len(lib)

    # per-object errors are registration.json's
    reg = json.loads(rc.REGISTRATION.read_text(encoding="utf-8"))
    assert list(t.objects["obj_id"]) == objects
    for _, o in t.objects.iterrows():
        entry = reg[str(o.obj_id)]
        assert o["name"] == entry["ycb"] and bool(o.watertight) == entry["watertight"]
        for m in rc.ERROR_MEASURES:
            assert o[m] == entry[m]

    # correlations: defined ones are in [-1, 1] with the estimate inside its interval
    assert len(t.correlations) == len(rc.DROPS) * len(rc.ERROR_MEASURES)
    finite = [c for c in t.correlations if np.isfinite(c.rho)]
    assert finite, t.correlations
    for c in finite:
        assert c.n == len(objects) and -1.0 <= c.lo <= c.rho <= c.hi <= 1.0
