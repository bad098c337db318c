"""The experiment runner end to end on the real YCB-V slice, real grippers and real estimates.

Small on purpose: one object, one gripper, a few candidates, so every executor and the
kill-and-resume path run in the suite.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from graspbench_core.config import load_config
from graspbench_core.runner import run_experiment
from graspbench_core.store import ResultsStore

from .conftest import experiment_toml

KEYS = ["task_id", "stage", "grasp_id"]
# Wall times differ between runs; everything else must be identical.
VOLATILE = ["wall_time_s"]


def _config(
    tmp_path: Path, shared: Path, *, store: str = "store", n: int = 12, objects=(2,)
) -> Path:
    return experiment_toml(
        tmp_path / f"{store}.toml", store=tmp_path / store, n_candidates=n, objects=objects
    )


def _rows(store_path: Path) -> pd.DataFrame:
    df = ResultsStore.open(store_path, read_only=True).read(categorical=False)
    return df.drop(columns=VOLATILE).sort_values(KEYS).reset_index(drop=True)


@pytest.fixture(scope="module")
def serial_store(tmp_path_factory, shared_data: Path) -> Path:
    tmp = tmp_path_factory.mktemp("serial")
    cfg = load_config(_config(tmp, shared_data))
    summary = run_experiment(cfg, executor="serial")
    assert summary.tasks_run["library"] == 1
    assert summary.tasks_run["eval"] >= 1
    assert not summary.tasks_failed
    return cfg.store


def test_rows_link_library_gt_and_est(serial_store: Path, shared_data: Path) -> None:
    df = _rows(serial_store)
    lib = df[df.stage == "library"]
    assert len(lib) == 12 and sorted(lib.grasp_id) == list(range(12))
    successes = set(lib.grasp_id[lib.outcome == "success"])
    for (_, _, _), grp in df[df.stage != "library"].groupby(["scene_id", "im_id", "inst"]):
        gt = grp[grp.stage == "gt"]
        est = grp[grp.stage == "est"]
        # Exactly the library's successes run at the true pose ...
        assert set(gt.grasp_id) == successes
        # ... and exactly those that succeeded there run at the estimate.
        assert set(est.grasp_id) == set(gt.grasp_id[gt.outcome == "success"])
        assert (grp.condition == "gt->gt").all() and (grp.estimator == "gdrnppso").all()
        assert grp.te_mm.nunique() == 1 and np.isfinite(grp.te_mm).all()
    assert (lib.scene_id == -1).all() and lib.te_mm.isna().all()
    assert set(df.outcome) <= {"success", "slipped", "no_contact", "collision", "error"}


def test_rerun_is_a_no_op(serial_store: Path, shared_data: Path) -> None:
    before = _rows(serial_store)
    cfg = load_config(serial_store.parent / "store.toml")
    summary = run_experiment(cfg, executor="serial")
    assert summary.trials == 0 and summary.tasks_run == {"library": 0, "eval": 0}
    pd.testing.assert_frame_equal(_rows(serial_store), before)


@pytest.mark.slow  # worker processes and local Ray
def test_process_and_ray_executors_give_identical_stores(
    serial_store: Path, tmp_path: Path, shared_data: Path
) -> None:
    reference = _rows(serial_store)
    cfg = load_config(_config(tmp_path, shared_data, store="proc"))
    run_experiment(cfg, executor="process", workers=2)
    pd.testing.assert_frame_equal(_rows(cfg.store), reference)
    pytest.importorskip("ray")
    cfg = load_config(_config(tmp_path, shared_data, store="ray"))
    # as `graspbench run` asks (inside the store): far too long for Ray's socket paths, so the
    # runner falls back to a short folder of its own
    long_dir = cfg.store / ("ray-temp-" + "x" * 80)
    run_experiment(cfg, executor="ray", workers=2, ray_temp_dir=long_dir)
    pd.testing.assert_frame_equal(_rows(cfg.store), reference)


def test_task_parts_do_not_change_the_rows(
    serial_store: Path, tmp_path: Path, shared_data: Path
) -> None:
    """Tasks split into parts of 3 trials, spread over 2 workers, store the rows of whole tasks."""
    cfg = load_config(_config(tmp_path, shared_data, store="parts"))
    summary = run_experiment(cfg, executor="process", workers=2, chunk_trials=3)
    assert summary.tasks_run["library"] == 1 and not summary.tasks_failed
    pd.testing.assert_frame_equal(_rows(cfg.store), _rows(serial_store))
    with pytest.raises(ValueError, match="chunk_trials"):
        run_experiment(cfg, executor="serial", chunk_trials=0)


def test_changed_seed_refuses_to_mix(serial_store: Path, tmp_path: Path, shared_data: Path) -> None:
    text = (serial_store.parent / "store.toml").read_text().replace("seed = 3", "seed = 4")
    other = tmp_path / "other.toml"
    other.write_text(text)
    with pytest.raises(ValueError, match=r"seed|settings|config"):
        run_experiment(load_config(other), executor="serial")


@pytest.mark.slow  # a killed multi-process run
def test_sigkill_midway_then_resume_gives_the_same_rows(
    serial_store: Path, tmp_path: Path, shared_data: Path
) -> None:
    """A run killed with SIGKILL after its first committed task resumes to identical rows."""
    cfg_path = _config(tmp_path, shared_data, store="killed")
    store = tmp_path / "killed"
    cmd = [
        sys.executable,
        "-m",
        "graspbench_core.cli",
        "run",
        str(cfg_path),
        "--executor",
        "serial",
    ]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=os.environ.copy()
    )
    deadline = time.monotonic() + 120
    tasks_dir = store / "tasks"
    while time.monotonic() < deadline:
        if tasks_dir.is_dir() and any(p.suffix == ".parquet" for p in tasks_dir.iterdir()):
            break
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    partial = ResultsStore.open(store, read_only=True)
    n_done = len(partial.done_tasks())
    assert n_done >= 1
    rc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert rc.returncode == 0, rc.stdout + rc.stderr
    assert "skipped" in rc.stdout
    pd.testing.assert_frame_equal(_rows(store), _rows(serial_store))


def test_bad_config_fails_before_work(tmp_path: Path, shared_data: Path) -> None:
    cfg = _config(tmp_path, shared_data)
    cfg.write_text(cfg.read_text().replace('grippers = ["franka"]', 'grippers = ["frank"]'))
    with pytest.raises(ValueError, match="grippers"):
        load_config(cfg)
    assert not (tmp_path / "store").exists()


def test_a_complete_store_starts_no_worker(
    serial_store: Path, shared_data: Path, monkeypatch
) -> None:
    """Rerunning a finished experiment with --workers 3 starts no process."""
    from .executor_tasks import record_spawned_workers

    started = record_spawned_workers(monkeypatch)
    cfg = load_config(serial_store.parent / "store.toml")
    summary = run_experiment(cfg, executor="process", workers=3)
    assert summary.trials == 0 and summary.tasks_skipped["library"] == 1
    assert started == []


class _StopAfterFirstEvalError(Exception):
    pass


def _stop_at_first_eval(ev) -> None:
    if ev.stage == "eval" and ev.tasks_done >= 1:
        raise _StopAfterFirstEvalError


def _nan_in(path: Path) -> None:
    """Rewrite a candidate file with one NaN (a well-formed .npz, its checksum now wrong)."""
    arrays = dict(np.load(path))
    arrays["T_o2g"][0, 0, 3] = np.nan
    np.savez(path, **arrays)


def _flip_byte(path: Path, where: float = 0.5) -> None:
    data = bytearray(path.read_bytes())
    data[int(len(data) * where)] ^= 0x10
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("damage", [_nan_in, _flip_byte], ids=["nan", "byte_flip"])
def test_a_damaged_candidate_file_is_moved_aside_and_sampled_again(
    serial_store: Path, tmp_path: Path, shared_data: Path, caplog, damage
) -> None:
    """The library is done, the evaluations are not, its cached candidate file
    is damaged: the rerun names it, moves it aside, samples it again and loses nothing."""
    cfg = load_config(_config(tmp_path, shared_data, store="damaged"))
    with pytest.raises(_StopAfterFirstEvalError):
        run_experiment(cfg, executor="serial", progress=_stop_at_first_eval)
    [npz] = (cfg.store / "grasps").rglob("*.npz")
    damage(npz)
    with caplog.at_level("WARNING", logger="graspbench_core.grasps"):
        summary = run_experiment(cfg, executor="serial")
    assert not summary.tasks_failed, summary.tasks_failed
    assert summary.tasks_run["eval"] >= 1
    assert str(npz) in caplog.text
    assert npz.is_file() and npz.with_name(npz.name + ".corrupt").is_file()
    pd.testing.assert_frame_equal(_rows(cfg.store), _rows(serial_store))


def test_a_nan_in_a_cached_set_before_its_library_ran_does_not_abort_the_run(
    serial_store: Path, tmp_path: Path, shared_data: Path
) -> None:
    from graspbench_core.bop import BopDataset
    from graspbench_core.config import config_hash
    from graspbench_core.task_execution import sample_task_grasps
    from graspbench_core.tasks import plan_library_tasks

    cfg = load_config(_config(tmp_path, shared_data, store="nan_lib"))
    ResultsStore.open(cfg.store, config_hash=config_hash(cfg), settings=cfg.store_settings())
    [task] = plan_library_tasks(cfg, BopDataset(cfg.dataset_root, split=cfg.split))
    sample_task_grasps(task)
    _nan_in(Path(task.grasps_path))
    summary = run_experiment(cfg, executor="serial")
    assert not summary.tasks_failed and summary.tasks_run["library"] == 1
    pd.testing.assert_frame_equal(_rows(cfg.store), _rows(serial_store))


def test_a_run_refused_by_the_lock_changes_nothing_in_the_store(tmp_path: Path) -> None:
    """While run A holds the store, ``run C --force`` (C = A with other candidates) is refused
    by the lock and leaves store.json as it was; afterwards ``run C`` without ``--force`` is
    still refused, naming the changed setting (nothing presented C's results as complete)."""
    from graspbench_core.config import config_hash
    from graspbench_core.store import StoreConfigMismatchError, StoreInUseError

    a = load_config(_config(tmp_path, tmp_path, n=20))
    text = (tmp_path / "store.toml").read_text().replace("n_candidates = 20", "n_candidates = 25")
    (tmp_path / "c.toml").write_text(text)
    c = load_config(tmp_path / "c.toml")
    assert c.store == a.store and config_hash(c) != config_hash(a)
    held = ResultsStore.open(a.store, config_hash=config_hash(a), settings=a.store_settings())
    (a.store / ".tmp-otherhost-1-dead").write_text("an unfinished write of another host")
    before = {p.name: p.read_bytes() for p in a.store.iterdir() if p.is_file()}
    with held.run_lock():
        with pytest.raises(StoreInUseError, match="in use by another graspbench run"):
            run_experiment(c, executor="serial", allow_mixed=True)
        after = {p.name: p.read_bytes() for p in a.store.iterdir() if p.is_file()}
        assert {k: v for k, v in after.items() if k != "run.lock"} == {
            k: v for k, v in before.items() if k != "run.lock"
        }
    assert json.loads((a.store / "store.json").read_text())["config_hashes"] == [config_hash(a)]
    with pytest.raises(StoreConfigMismatchError, match=r"sampling\.n_candidates: 20 -> 25"):
        run_experiment(c, executor="serial")
