"""The benchmarks' table functions on tiny hand-made inputs."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"bench_{name}", BENCHMARKS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _pair(gripper: str, fast: list[str], ref: list[str], shifted: list[str] | None) -> dict:
    out = {"obj": 2, "gripper": gripper, "n": len(ref), "fast": {"outcomes": fast}}
    out["reference"] = {"outcomes": ref}
    if shifted is not None:
        out["perturbed"] = {"outcomes": shifted}
    return out


def test_trial_throughput_reports_agreement_against_the_floor(capsys) -> None:
    tt = _load("trial_throughput")
    s, f = "success", "slipped"
    results = [
        # franka: fast agrees on 3 of 4, the reference with itself on 3 of 4 -> difference 0
        _pair("franka", [s, s, f, f], [s, s, f, s], [s, s, f, f]),
        # wsg_50: fast 2 of 4, reference 4 of 4 -> 50 points below the floor
        _pair("wsg_50", [s, f, f, s], [s, s, f, f], [s, s, f, f]),
        {"obj": 2, "gripper": "wsg_32", "skipped": "no candidates"},
    ]
    rows = tt.agreement_table(results)
    assert [r["group"] for r in rows] == ["franka", "wsg_50", "all"]
    assert all(set(tt.FLOOR_COLUMNS) == set(r) for r in rows)
    franka, wsg, total = rows
    assert franka["fast_vs_ref"] == 0.75 and franka["ref_vs_shifted_ref"] == 0.75
    assert franka["difference"] == 0.0 and franka["within_1_point"] is True
    assert wsg["difference"] == pytest.approx(-0.5) and wsg["within_1_point"] is False
    assert total["n"] == 8 and total["fast_vs_ref"] == 5 / 8
    assert total["ref_vs_shifted_ref"] == 7 / 8
    tt.print_agreement_table(rows, 1e-6)
    text = capsys.readouterr().out
    assert "ref vs shifted" in text and "-50.0 pt" in text and "NO" in text


def test_trial_throughput_table_without_the_floor() -> None:
    tt = _load("trial_throughput")
    [franka, total] = tt.agreement_table([_pair("franka", ["success"], ["success"], None)])
    assert franka["fast_vs_ref"] == 1.0 and math.isnan(franka["ref_vs_shifted_ref"])
    assert franka["within_1_point"] is None and total["group"] == "all"


def test_trial_profile_splits_a_real_trial_and_restores_pybullet(capsys, monkeypatch, tmp_path):
    """The profiled run gives the plain run's outcomes, its buckets add up to less than its
    wall time, pybullet is unwrapped afterwards, and the report names the target."""
    import pybullet as pb

    monkeypatch.setenv("GRASPBENCH_CACHE", str(tmp_path / "gbcache"))
    tp = _load("trial_profile")
    step = pb.stepSimulation
    r = tp.profile_pair(6, "franka", 6, tp.DATA / "grippers" / "burg_toolkit")
    assert pb.stepSimulation is step
    assert r["n"] == 6 and r["same_outcomes"] == 6
    p = r["profiled"]
    assert p["step"] > 0 and sum(p.get(b, 0.0) for b in tp.BUCKETS) < p["wall"]
    assert p["closest_penetration"] > 0  # every trial checks its approach
    tp.report([r])
    out = capsys.readouterr().out
    assert "franka" in out and "trials/s/core (target 20" in out


def test_wsg_creep_measures_the_close_and_its_second_half() -> None:
    """The object's motion over the close and its second half, from frames."""
    import numpy as np

    from graspbench_core.trial_recording import TrialFrame

    wc = _load("wsg_creep")

    def frame(t: float, phase: str, x_m: float, q: float) -> TrialFrame:
        T = np.eye(4)
        T[0, 3] = x_m
        return TrialFrame(t, phase, np.eye(4), np.array([q]), T)

    frames = [frame(0.0, "approach", 0.0, 0.05), frame(0.1, "close", 0.0, 0.05)]
    frames += [frame(0.1 + k * 0.5, "close", 0.002 + 0.001 * (k >= 3), 0.03) for k in range(1, 5)]
    whole, late, jaw = wc.creep_mm(frames, 2.0)
    assert whole == pytest.approx(3.0) and late == pytest.approx(1.0) and jaw == 0.0


def test_contact_variants_summary_counts_floors_agreement_and_robust_grasps() -> None:
    """``contact_variants.summary`` on a hand-made pair (4 grasps)."""
    cv = _load("contact_variants")
    s, f = "success", "slipped"
    pair = {
        "obj": 6,
        "gripper": "franka",
        "n": 4,
        "cpu": {"today": 2.0, "rest_hold": 1.0},
        # today: grasp 3 flips under the 1 um shift -> floor 3 of 4
        "today": {"outcomes": [s, s, f, f], "shifted": [s, s, f, s]},
        # the variant: every grasp reproducible, grasp 1 no longer a success
        "rest_hold": {"outcomes": [s, f, f, f], "shifted": [s, f, f, f]},
        "robust": [0, 1],
    }
    skipped = {"obj": 2, "gripper": "wsg_32", "skipped": "no candidates"}
    rows = cv.summary([pair, skipped], ["rest_hold"])
    assert [r["group"] for r in rows] == ["franka", "all"]
    row = rows[0]
    assert row["n"] == 4 and row["variant"] == "rest_hold"
    assert row["floor_today"] == pytest.approx(0.75) and row["floor_variant"] == 1.0
    assert row["floor_gain"] == pytest.approx(0.25)
    assert row["agree_with_today"] == pytest.approx(0.75)  # grasp 1 changed
    assert row["robust"] == 2 and row["robust_kept"] == pytest.approx(0.5)
    assert row["cpu_ratio"] == pytest.approx(2.0)
    assert rows[1] == {**row, "group": "all"}
