"""The gripper study on a real library run: ranking, best gripper (ties, none, how clearly)
and ``graspbench rank``, each checked against an independent count of the stored rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from graspbench_core.cli import main
from graspbench_core.config import load_config
from graspbench_core.gripper_study import best_gripper_share, best_grippers, gripper_ranking
from graspbench_core.runner import run_experiment
from graspbench_core.store import ResultsStore

from .conftest import experiment_toml

pytestmark = pytest.mark.slow  # a real library run of 2 objects x 2 grippers


@pytest.fixture(scope="module")
def library_store(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("study")
    cfg = load_config(
        experiment_toml(
            tmp / "exp.toml",
            store=tmp / "store",
            objects=(2, 6),
            grippers=("franka", "robotiq_2f_85"),
            n_candidates=10,
            conditions=(),
            results=None,
        )
    )
    run_experiment(cfg, executor="serial")
    return cfg.store


def test_ranking_and_best_gripper_match_the_rows(library_store: Path, tmp_path: Path, capsys):
    rows = ResultsStore.open(library_store, read_only=True).read(categorical=False)
    lib = rows[rows["stage"] == "library"]
    s_gen = lib.groupby(["obj_id", "gripper"])["outcome"].apply(lambda s: (s == "success").mean())
    ranking = gripper_ranking(rows)
    assert len(ranking) == 4
    for r in ranking.itertuples():
        assert r.s_gen == pytest.approx(s_gen[(r.obj_id, r.gripper)])
    # objects ordered by mean S_gen, grippers by S_gen within each
    means = ranking.groupby("obj_id", sort=False)["object_mean_s_gen"].first().to_numpy()
    assert np.all(np.diff(means) <= 0)
    for _, grp in ranking.groupby("obj_id", sort=False):
        assert list(grp["s_gen"]) == sorted(grp["s_gen"], reverse=True)

    best = best_grippers(rows).set_index("obj_id")
    expected_share = {"franka": 0, "robotiq_2f_85": 0, "none": 0}
    for obj in (2, 6):
        s = s_gen[obj]
        top = s.max()
        winners = sorted(g for g, v in s.items() if v == top)
        expect = "none" if top == 0 else " ".join(winners)
        assert sorted(best.loc[obj, "best"].split()) == sorted(expect.split())
        for g in expect.split():
            expected_share[g] += 1
        if best.loc[obj, "clear"]:
            assert len(winners) == 1 and best.loc[obj, "difference_low"] > 0
    share = best_gripper_share(best.reset_index(), ["franka", "robotiq_2f_85"])
    assert dict(zip(share["gripper"], share["n_best"], strict=True)) == expected_share

    out = tmp_path / "rank"
    assert main(["rank", str(library_store), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "## Best gripper per object" in printed and f"wrote {out}.csv" in printed
    written = pd.read_csv(f"{out}.csv")
    pd.testing.assert_frame_equal(written, ranking, check_dtype=False)
    assert Path(f"{out}.md").read_text() in printed


def test_each_object_is_evaluated_with_its_best_gripper(tmp_path: Path, capsys) -> None:
    """``[evaluation] gripper = "best"``: the evaluation rows of each object are its best
    gripper's (highest S_gen on its library, ties by the config's order), the choice is in the
    plan and ``status`` names it."""
    cfg = load_config(
        experiment_toml(
            tmp_path / "exp.toml",
            store=tmp_path / "store",
            objects=(2, 6),
            grippers=("robotiq_2f_85", "franka"),
            n_candidates=10,
            extra='[evaluation]\ngripper = "best"\n',
        )
    )
    assert cfg.evaluation_gripper == "best"
    run_experiment(cfg, executor="serial")
    store = ResultsStore.open(cfg.store, read_only=True)
    rows = store.read(categorical=False)
    lib = rows[rows["stage"] == "library"]
    choice = {c["obj_id"]: c for c in store.planned_gripper_choice()}
    assert set(choice) == {2, 6}
    for obj in (2, 6):
        s = (
            lib[lib.obj_id == obj]
            .groupby("gripper")["outcome"]
            .apply(lambda o: (o == "success").mean())
        )
        top = s.max()
        expected = next(g for g in cfg.grippers if s[g] == top)  # ties: the config's order
        assert choice[obj]["gripper"] == expected and choice[obj]["s_gen"] == pytest.approx(top)
        evaluated = set(rows[(rows.obj_id == obj) & rows.stage.isin(["gt", "est"])].gripper)
        assert evaluated <= {expected}
        if top > 0:
            assert evaluated == {expected}
    assert main(["status", str(cfg.store)]) == 0
    out = capsys.readouterr().out
    assert "evaluated with the best gripper" in out
    for obj, c in choice.items():
        assert f"obj {obj} (gt): {c['gripper']}" in out


def test_grippers_best_means_all_nine_libraries_and_best_evaluation(tmp_path: Path) -> None:
    from graspbench_core.config import ConfigError
    from graspbench_core.grippers import GRIPPER_NAMES

    path = experiment_toml(tmp_path / "exp.toml", store=tmp_path / "s")
    path.write_text(path.read_text().replace('grippers = ["franka"]', 'grippers = "best"'))
    cfg = load_config(path)
    assert cfg.grippers == tuple(GRIPPER_NAMES) and cfg.evaluation_gripper == "best"
    path.write_text(path.read_text() + '\n[evaluation]\ngripper = "everything"\n')
    with pytest.raises(ConfigError, match=r"evaluation\.gripper: expected 'all'"):
        load_config(path)
