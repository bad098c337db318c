"""The gt stage run once per (instance, gripper, library) and shared.

On the real slice with three estimators (GDRNPP, ZS6D and a second reading of GDRNPP's file),
the shared run must store exactly the rows of the unshared one (wall times apart), also when it
was stopped after its first evaluation task and resumed (the gt rows then come from the store).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from graspbench_core.config import load_config
from graspbench_core.runner import run_experiment
from graspbench_core.store import ResultsStore
from graspbench_core.tasks import gt_share_key, plan_eval_tasks

from .conftest import POSE_RESULTS, experiment_toml

KEYS = ["task_id", "stage", "grasp_id"]
VOLATILE = ["wall_time_s"]
ESTIMATORS = f"""
[[estimators]]
name = "zs6d"
mesh = "gt"
results = "{POSE_RESULTS / "zs6d_ycbv-test.csv"}"

[[estimators]]
name = "gdrnpp_again"
mesh = "gt"
results = "{POSE_RESULTS / "gdrnppso_ycbv-test.csv"}"
"""


def _config(tmp_path: Path, store: str) -> Path:
    return experiment_toml(
        tmp_path / f"{store}.toml",
        store=tmp_path / store,
        n_candidates=12,
        objects=(6,),
        extra=ESTIMATORS,
    )


def _rows(store: Path) -> pd.DataFrame:
    df = ResultsStore.open(store, read_only=True).read(categorical=False)
    return df.drop(columns=VOLATILE).sort_values(KEYS).reset_index(drop=True)


class _StopError(Exception):
    pass


def _stop_after_first_eval(ev) -> None:
    if ev.stage == "eval" and ev.tasks_done >= 1:
        raise _StopError


@pytest.fixture(scope="module")
def unshared(tmp_path_factory) -> tuple[Path, object]:
    tmp = tmp_path_factory.mktemp("unshared")
    cfg = load_config(_config(tmp, "store"))
    summary = run_experiment(cfg, executor="serial", share_gt=False)
    assert not summary.tasks_failed
    return cfg.store, summary


def test_shared_gt_stores_the_unshared_rows(unshared, tmp_path: Path) -> None:
    store, before = unshared
    cfg = load_config(_config(tmp_path, "shared"))
    summary = run_experiment(cfg, executor="serial")
    expected = _rows(store)
    assert set(expected.estimator) == {"", "gdrnppso", "zs6d", "gdrnpp_again"}
    pd.testing.assert_frame_equal(_rows(cfg.store), expected)
    # the same rows stored, from fewer trials: every gt run once instead of once per estimator
    n_gt = int((expected.stage == "gt").sum())
    assert summary.trials_stored == before.trials_stored == len(expected)
    assert before.trials - summary.trials == n_gt - n_gt // 3
    assert (
        ResultsStore.open(cfg.store, read_only=True).planned_tasks()
        == ResultsStore.open(store, read_only=True).planned_tasks()
    )


def test_resumed_shared_run_reads_the_gt_rows_from_the_store(unshared, tmp_path: Path) -> None:
    store, _ = unshared
    cfg = load_config(_config(tmp_path, "resumed"))
    with pytest.raises(_StopError):
        run_experiment(cfg, executor="serial", progress=_stop_after_first_eval)
    done = ResultsStore.open(cfg.store, read_only=True).done_tasks()
    assert sum(t.startswith("eval/") for t in done) == 1
    summary = run_experiment(cfg, executor="process", workers=2, chunk_trials=3)
    assert not summary.tasks_failed
    pd.testing.assert_frame_equal(_rows(cfg.store), _rows(store))


def test_the_share_key_ignores_only_the_estimate(unshared) -> None:
    """Tasks of one instance and gripper share a key across estimators, never across
    instances."""
    from graspbench_core.bop import BopDataset
    from graspbench_core.tasks import library_successes

    store, _ = unshared
    cfg = load_config(store.parent / "store.toml")
    tasks, _ = plan_eval_tasks(
        cfg,
        BopDataset(cfg.dataset_root, split=cfg.split),
        library_successes(ResultsStore.open(store, read_only=True)),
    )
    groups: dict[object, set[str]] = {}
    for t in tasks:
        groups.setdefault(gt_share_key(t), set()).add(t.estimator)
    instances = {(t.scene_id, t.im_id, t.inst) for t in tasks}
    assert len(groups) == len(instances)
    assert all(g == {"gdrnppso", "zs6d", "gdrnpp_again"} for g in groups.values())
