"""Results store: atomic task files, resume after SIGKILL, config guard, failures, progress.

All rows here are SYNTHETIC TEST INPUT (``graspbench_core.synthetic_rows``), not simulated results.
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
import pyarrow.parquet as pq
import pytest

from graspbench_core.results_schema import (
    CATEGORICAL_COLUMNS,
    COLUMNS,
    to_table,
)
from graspbench_core.store import (
    ResultsStore,
    StoreConfigMismatchError,
    eval_task_id,
    library_task_id,
    task_kind,
)
from graspbench_core.synthetic_rows import synthetic_rows
from graspbench_core.vocabulary import OUTCOMES, STAGES

ROW_KEY = ["task_id", "stage", "grasp_id"]


def _sorted(df: pd.DataFrame) -> pd.DataFrame:
    out = df.copy()
    for c in out.columns.intersection(CATEGORICAL_COLUMNS):
        out[c] = out[c].astype(str)
    return out.sort_values(ROW_KEY, kind="stable").reset_index(drop=True)


def _write_all(store: ResultsStore, rows: pd.DataFrame) -> None:
    for task_id, part in rows.groupby("task_id", sort=True):
        store.write_task(str(task_id), part)


@pytest.fixture(scope="module")
def rows() -> pd.DataFrame:
    return synthetic_rows(seed=3)


def test_roundtrip_keeps_every_row_and_dtype(tmp_path: Path, rows: pd.DataFrame) -> None:
    store = ResultsStore.open(tmp_path / "s", config_hash="abc")
    _write_all(store, rows)
    assert store.done_tasks() == set(rows.task_id)
    assert all(store.is_done(t) for t in set(rows.task_id))
    assert not store.is_done("library/gt/franka/999")
    back = store.read()
    for c in CATEGORICAL_COLUMNS:
        assert isinstance(back[c].dtype, pd.CategoricalDtype), c
    pd.testing.assert_frame_equal(_sorted(back), _sorted(rows), check_dtype=False)
    raw = store.read(categorical=False)
    assert list(raw.columns) == list(COLUMNS)
    assert raw["obj_id"].dtype == np.int32 and raw["seed"].dtype == np.int64
    assert list(store.read(["stage", "grasp_id"]).columns) == ["stage", "grasp_id"]
    with pytest.raises(ValueError, match="unknown results column"):
        store.read(["stage", "nope"])
    with pytest.raises(ValueError, match=r"unknown results column\(s\) \['obj'\]"):
        store.read(where={"obj": 1})
    sub = store.read(where={"stage": ["gt", "est"], "obj_id": 2, "gripper": "franka"})
    want = rows[rows.stage.isin(["gt", "est"]) & (rows.obj_id == 2) & (rows.gripper == "franka")]
    assert len(want) > 0
    pd.testing.assert_frame_equal(_sorted(sub), _sorted(want), check_dtype=False)
    store.compact()
    sub = store.read(["grasp_id"], where={"stage": "library", "obj_id": 3})
    assert len(sub) == int(((rows.stage == "library") & (rows.obj_id == 3)).sum())


def test_task_ids_with_any_characters_roundtrip(tmp_path: Path, rows: pd.DataFrame) -> None:
    store = ResultsStore.open(tmp_path / "s", config_hash="abc")
    odd = "eval/gt->recon/my est%2F/x y/.."
    part = rows[rows.task_id == rows.task_id.iloc[0]].assign(task_id=odd)
    store.write_task(odd, part)
    assert store.done_tasks() == {odd}
    assert task_kind(odd) == "eval"
    assert set(store.read()["task_id"]) == {odd}
    with pytest.raises(ValueError, match="max 180"):
        store.is_done("x" * 181)


def test_canonical_task_ids() -> None:
    assert library_task_id(mesh_source="gt", gripper="franka", obj_id=5) == "library/gt/franka/5"
    tid = eval_task_id(
        condition="gt->gt", estimator="e", gripper="wsg_50", scene_id=48, im_id=1, obj_id=2, inst=0
    )
    assert tid == "eval/gt->gt/e/wsg_50/48/1/2/0"
    assert task_kind(tid) == "eval"


def test_write_task_guards(tmp_path: Path, rows: pd.DataFrame) -> None:
    store = ResultsStore.open(tmp_path / "s", config_hash="abc")
    tid = rows.task_id.iloc[0]
    part = rows[rows.task_id == tid]
    with pytest.raises(ValueError, match="must carry its task's id"):
        store.write_task("library/other", part)
    assert store.done_tasks() == set()
    store.write_task(tid, part)
    with pytest.raises(ValueError, match="already done"):
        store.write_task(tid, part)
    store.write_task(tid, part.iloc[:0], if_exists="skip")
    assert len(store.read()) == len(part)
    store.write_task(tid, part, if_exists="replace")
    assert len(store.read()) == len(part)  # replaced, never duplicated
    store.write_task("eval/empty", part.iloc[:0])  # a finished task may have no rows
    assert store.is_done("eval/empty") and len(store.read()) == len(part)


@pytest.mark.parametrize(
    ("column", "value", "message"),
    [
        ("outcome", "dropped", "'outcome'.*'dropped'.*one of"),
        ("stage", "lib", "'stage'.*'lib'"),
        ("gripper_model_source", "fake", "'gripper_model_source'"),
        ("phase", "done", "'phase'.*'done'.*'spawn', 'approach', 'close', 'lift', 'hold'"),
        ("condition", "gt->gt", "'condition' \\(stage=library/library_on_gt\\)"),
        ("scene_id", 3, "'scene_id' \\(stage=library/library_on_gt\\).*-1"),
        ("te_mm", 1.0, "'te_mm' \\(stage=library/library_on_gt\\).*NaN"),
        ("grasp_id", -2, "'grasp_id'.*>= 0"),
        ("obj_id", 1.5, "'obj_id'.*cannot be stored as int32"),
    ],
)
def test_schema_refuses_bad_library_rows(
    rows: pd.DataFrame, column: str, value: object, message: str
) -> None:
    lib = rows[rows.stage == "library"].head(5).copy()
    lib[column] = lib[column].astype(object)
    lib.loc[lib.index[2], column] = value
    with pytest.raises(ValueError, match=message):
        to_table(lib)


def test_schema_refuses_bad_instance_rows(rows: pd.DataFrame) -> None:
    est = rows[rows.condition == "gt->recon"].head(4).copy()
    to_table(est)
    with pytest.raises(ValueError, match=r"'est_mesh' \(condition=gt->recon\).*not gt"):
        to_table(est.assign(est_mesh="gt"))
    with pytest.raises(ValueError, match="'mesh_source' \\(condition=gt->recon\\)"):
        to_table(est.assign(mesh_source="recon_a"))
    rr = rows[rows.condition == "recon->recon"].head(4)
    with pytest.raises(ValueError, match="'mesh_source' \\(condition=recon->recon\\)"):
        to_table(rr.assign(mesh_source="gt"))
    with pytest.raises(ValueError, match="'estimator' \\(gt/est\\)"):
        to_table(est.assign(estimator=""))
    with pytest.raises(ValueError, match="'inst' \\(gt/est\\)"):
        to_table(est.assign(inst=-1))
    with pytest.raises(ValueError, match="'error_reason'"):
        to_table(est.assign(outcome="error", error_reason=""))
    with pytest.raises(ValueError, match=r"missing column\(s\) \['phase'\]"):
        to_table(est.drop(columns=["phase"]))
    with pytest.raises(ValueError, match=r"unknown column\(s\) \['extra'\]"):
        to_table(est.assign(extra=1))
    with pytest.raises(ValueError, match="'phase' has 1 null"):
        to_table(est.assign(phase=["hold", None, "lift", "lift"]))
    nan_width = to_table(est.assign(width_m=[0.1, None, 0.1, 0.1])).column("width_m").to_numpy()
    assert np.isnan(nan_width[1]) and nan_width[0] == 0.1


def test_config_hash_guard(tmp_path: Path) -> None:
    path = tmp_path / "s"
    ResultsStore.open(path, config_hash="h1", settings={"sampling": {"seed": 1}})
    ResultsStore.open(path, config_hash="h1")  # same config: fine
    with pytest.raises(StoreConfigMismatchError, match=r"h1.*h2.*sampling\.seed: 1 -> 2.*--force"):
        ResultsStore.open(path, config_hash="h2", settings={"sampling": {"seed": 2}})
    store = ResultsStore.open(path, config_hash="h2", allow_mixed=True)
    assert store.config_hashes == ("h1",)  # admitted, written once the run holds the store
    with pytest.raises(RuntimeError, match="inside run_lock"):
        store.write_task("t", synthetic_rows(seed=1).iloc[:0].assign(task_id="t"))
    with store.run_lock():
        assert store.config_hashes == ("h1", "h2")
    assert ResultsStore.open(path, config_hash="h2").config_hashes == ("h1", "h2")
    assert json.loads((path / "store.json").read_text())["config_hashes"] == ["h1", "h2"]


def test_open_errors(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="folder does not exist"):
        ResultsStore.open(tmp_path / "missing")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "notes.txt").write_text("x")
    with pytest.raises(ValueError, match=r"not empty and has no store\.json"):
        ResultsStore.open(tmp_path / "junk", config_hash="h")
    with pytest.raises(FileNotFoundError, match=r"has no store\.json"):
        ResultsStore.open(tmp_path / "junk")
    ResultsStore.open(tmp_path / "s", config_hash="h")
    ro = ResultsStore.open(tmp_path / "s")
    assert ro.read_only
    with pytest.raises(PermissionError, match="read-only"):
        ro.record_failure("eval/x", "boom")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "store.json").write_text('{"format": "other", "version": 1}')
    with pytest.raises(ValueError, match="format is 'other'"):
        ResultsStore.open(tmp_path / "bad")


def test_failures_are_recorded_and_cleared_by_success(tmp_path: Path, rows: pd.DataFrame) -> None:
    store = ResultsStore.open(tmp_path / "s", config_hash="h")
    tid = rows.task_id.iloc[0]
    try:
        raise RuntimeError("physics exploded")
    except RuntimeError as exc:
        store.record_failure(tid, exc)
    store.record_failure(tid, "worker died (retry)")
    store.record_failure("eval/other/1", "ValueError: bad mesh")
    with open(store.root / "failures.jsonl", "a") as fh:
        fh.write('{"task_id": "eval/torn", "err')  # a writer killed mid-line
    failures = store.failures()
    assert set(failures) == {tid, "eval/other/1"}
    assert failures[tid].attempts == 2 and failures[tid].error == "worker died (retry)"
    assert store.failures(include_done=True)[tid].attempts == 2
    assert store.progress().tasks_failed == {"library": 1, "eval": 1}
    store.write_task(tid, rows[rows.task_id == tid])
    assert set(store.failures()) == {"eval/other/1"}
    assert "RuntimeError: physics exploded" in (store.root / "failures.jsonl").read_text()


def test_progress_counts_match_rows(tmp_path: Path, rows: pd.DataFrame) -> None:
    store = ResultsStore.open(tmp_path / "s", config_hash="h")
    all_ids = sorted(set(rows.task_id))
    store.write_plan([*all_ids, "eval/never/run"])
    done_ids = all_ids[::2]
    part = rows[rows.task_id.isin(done_ids)]
    _write_all(store, part)
    prog = store.progress()
    assert prog.n_rows == len(part)
    kinds = pd.Series([t.split("/")[0] for t in done_ids]).value_counts().to_dict()
    assert prog.tasks_done == kinds
    planned = pd.Series([t.split("/")[0] for t in all_ids]).value_counts().to_dict()
    planned["eval"] += 1
    assert prog.tasks_planned == planned
    files = sorted(store.tasks_dir.glob("t_*"))
    now = time.time()
    for i, p in enumerate(files):  # commits spread evenly over the last 300 s
        t = now - 300.0 + 300.0 * i / (len(files) - 1)
        os.utime(p, (t, t))
    assert store.recent_task_rate(window_s=600.0) == pytest.approx(len(files) / 300.0, rel=1e-2)
    ages = [300.0 - 300.0 * i / (len(files) - 1) for i in range(len(files))]
    recent = [a for a in ages if a <= 150.0]  # measured over the oldest recent commit's age
    assert store.recent_task_rate(window_s=150.0) == pytest.approx(
        len(recent) / max(recent), rel=1e-2
    )
    for p in files:
        os.utime(p, (now - 3600, now - 3600))
    assert store.recent_task_rate(window_s=600.0) == 0.0
    assert [s.stage for s in prog.stages] == list(STAGES)
    for s in prog.stages:
        sub = part[part.stage == s.stage]
        assert s.n_rows == len(sub)
        assert s.outcome_counts == {o: int((sub.outcome == o).sum()) for o in OUTCOMES}


def test_half_written_files_are_never_read(tmp_path: Path, rows: pd.DataFrame) -> None:
    store = ResultsStore.open(tmp_path / "s", config_hash="h")
    tid = rows.task_id.iloc[0]
    store.write_task(tid, rows[rows.task_id == tid])
    good = store.task_path(tid).read_bytes()
    # A temp file of a writer that died (pid 2**22 + 1 is above Linux's pid_max default) and one of
    # a live writer (this process): both half-written, neither may be read.
    dead = store.tasks_dir / f".tmp-{os.uname().nodename}-{2**22 + 1}-aaaa"
    live = store.tasks_dir / f".tmp-{os.uname().nodename}-{os.getpid()}-bbbb"
    dead.write_bytes(good[: len(good) // 2])
    live.write_bytes(good[: len(good) // 3])
    assert len(store.read()) == int((rows.task_id == tid).sum())
    assert store.done_tasks() == {tid}
    ResultsStore.open(tmp_path / "s", config_hash="h")  # cleans temp files of dead writers
    assert not dead.exists() and live.exists()


_WRITER = r"""
import sys, time
from graspbench_core.synthetic_rows import synthetic_rows
from graspbench_core.store import ResultsStore

path, delay = sys.argv[1], float(sys.argv[2])
rows = synthetic_rows(seed=11, obj_ids=(1, 2, 3, 4), n_candidates=3000, instances_per_obj=1)
store = ResultsStore.open(path, config_hash="kill-test")
print("ready", flush=True)
for task_id, part in rows.groupby("task_id", sort=True):
    if store.is_done(task_id):
        continue
    store.write_task(task_id, part, if_exists="replace")
    time.sleep(delay)
print("finished", flush=True)
"""


def _run_writer(path: Path, *, delay: float, kill_after_s: float | None) -> int:
    proc = subprocess.Popen(
        [sys.executable, "-c", _WRITER, str(path), str(delay)],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "ready"
    if kill_after_s is not None:
        time.sleep(kill_after_s)
        proc.send_signal(signal.SIGKILL)
    rc = proc.wait(timeout=120)
    proc.stdout.close()
    return rc


@pytest.mark.slow
def test_sigkill_midway_then_resume_gives_the_uninterrupted_rows(tmp_path: Path) -> None:
    reference = synthetic_rows(
        seed=11, obj_ids=(1, 2, 3, 4), n_candidates=3000, instances_per_obj=1
    )
    n_tasks = reference.task_id.nunique()
    expected_per_task = reference.groupby("task_id").size()
    path = tmp_path / "killed"
    kills = 0
    for kill_after_s in (0.05, 0.13, 0.29):
        rc = _run_writer(path, delay=0.0, kill_after_s=kill_after_s)
        done = ResultsStore.open(path).done_tasks()
        if rc == -signal.SIGKILL:
            kills += 1
            assert len(done) < n_tasks
        # whatever is committed is complete and readable, file by file
        for task_id in done:
            table = pq.read_table(ResultsStore.open(path).task_path(task_id))
            assert table.num_rows == expected_per_task[task_id]
        partial = ResultsStore.open(path).read()
        assert not partial.duplicated(ROW_KEY).any()
        assert set(partial.task_id) == done
    assert kills >= 2, "the writer finished before it could be killed; make the tasks bigger"
    assert _run_writer(path, delay=0.0, kill_after_s=None) == 0  # resume to the end
    store = ResultsStore.open(path, config_hash="kill-test")
    assert store.done_tasks() == set(reference.task_id)
    assert not list(store.tasks_dir.glob(".tmp-*")), "dead writers' temp files must be cleaned"
    pd.testing.assert_frame_equal(_sorted(store.read()), _sorted(reference), check_dtype=False)


@pytest.mark.slow
def test_two_concurrent_writers_never_duplicate(tmp_path: Path) -> None:
    path = tmp_path / "shared"
    ResultsStore.open(path, config_hash="kill-test")
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _WRITER, str(path), "0"], stdout=subprocess.PIPE, text=True
        )
        for _ in range(2)
    ]
    for proc in procs:
        out, _ = proc.communicate(timeout=120)
        assert proc.returncode == 0 and "finished" in out
    reference = synthetic_rows(
        seed=11, obj_ids=(1, 2, 3, 4), n_candidates=3000, instances_per_obj=1
    )
    back = ResultsStore.open(path).read()
    assert not back.duplicated(ROW_KEY).any()
    pd.testing.assert_frame_equal(_sorted(back), _sorted(reference), check_dtype=False)


def test_compaction_keeps_rows_and_done_tasks(tmp_path: Path, rows: pd.DataFrame) -> None:
    store = ResultsStore.open(tmp_path / "s", config_hash="h")
    ids = sorted(set(rows.task_id))
    first, later = ids[: len(ids) // 2], ids[len(ids) // 2 :]
    _write_all(store, rows[rows.task_id.isin(first)])
    store.write_task("eval/empty", rows.iloc[:0])
    assert store.compact() == len(first) + 1
    assert not list(store.tasks_dir.glob("t_*"))
    assert len(list(store.segments_dir.glob("s_*.parquet"))) == 1
    assert store.done_tasks() == {*first, "eval/empty"}
    assert store.is_done(first[0]) and store.is_done("eval/empty")
    assert ResultsStore.open(tmp_path / "s").is_done(first[0])  # a fresh handle sees segments
    with pytest.raises(ValueError, match="compacted into a segment"):
        store.write_task(first[0], rows[rows.task_id == first[0]], if_exists="replace")
    store.write_task(first[0], rows.iloc[:0], if_exists="skip")
    _write_all(store, rows[rows.task_id.isin(later)])
    assert store.compact(min_tasks=len(later) + 1) == 0  # too few loose files: untouched
    mixed = store.read()  # a segment plus loose files
    pd.testing.assert_frame_equal(_sorted(mixed), _sorted(rows), check_dtype=False)
    assert store.compact() == len(later)
    assert len(list(store.segments_dir.glob("s_*.parquet"))) == 2
    pd.testing.assert_frame_equal(_sorted(store.read()), _sorted(rows), check_dtype=False)
    assert store.progress().n_rows == len(rows)


def test_killed_compaction_leftovers_are_never_read_twice(
    tmp_path: Path, rows: pd.DataFrame
) -> None:
    store = ResultsStore.open(tmp_path / "s", config_hash="h")
    _write_all(store, rows)
    saved = {p.name: p.read_bytes() for p in store.tasks_dir.glob("t_*")}
    store.compact()
    # as if the compactor was killed after committing the segment, before deleting task files
    for name, data in saved.items():
        (store.tasks_dir / name).write_bytes(data)
    back = store.read()
    assert len(back) == len(rows) and not back.duplicated(ROW_KEY).any()
    assert store.compact() == 0  # the leftovers are deleted, not merged again
    assert not list(store.tasks_dir.glob("t_*"))
    pd.testing.assert_frame_equal(_sorted(store.read()), _sorted(rows), check_dtype=False)


def test_only_one_compactor_at_a_time(tmp_path: Path, rows: pd.DataFrame) -> None:
    import fcntl

    store = ResultsStore.open(tmp_path / "s", config_hash="h")
    _write_all(store, rows)
    with open(store.root / "compact.lock", "a+b") as lock:
        fcntl.flock(lock.fileno(), fcntl.LOCK_EX)
        assert store.compact() == 0
        assert len(list(store.tasks_dir.glob("t_*"))) == rows.task_id.nunique()
    assert store.compact() == rows.task_id.nunique()


_COMPACTOR = r"""
import sys
from graspbench_core.store import ResultsStore
print("ready", flush=True)
print(ResultsStore.open(sys.argv[1], config_hash="kill-test").compact(max_rows_per_segment=8000))
"""


@pytest.mark.slow
def test_sigkill_during_compaction_loses_and_duplicates_nothing(tmp_path: Path) -> None:
    reference = synthetic_rows(
        seed=11, obj_ids=(1, 2, 3, 4), n_candidates=3000, instances_per_obj=1
    )
    path = tmp_path / "s"
    store = ResultsStore.open(path, config_hash="kill-test")
    _write_all(store, reference)
    midway = 0  # kills that left some tasks compacted and some loose
    for _ in range(3):
        before = set(store.segments_dir.glob("s_*"))
        proc = subprocess.Popen(
            [sys.executable, "-c", _COMPACTOR, str(path)], stdout=subprocess.PIPE, text=True
        )
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        # kill the moment the compactor has committed a new segment while tasks are still
        # loose (a fixed delay missed that window on a fast machine)
        end = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < end:
            new_segment = bool(set(store.segments_dir.glob("s_*")) - before)
            if new_segment and any(store.tasks_dir.glob("t_*")):
                break
            time.sleep(0.0005)
        proc.send_signal(signal.SIGKILL)
        rc = proc.wait(timeout=60)
        proc.stdout.close()
        n_loose = len(list(store.tasks_dir.glob("t_*")))
        n_segments = len(list(store.segments_dir.glob("s_*")))
        midway += rc == -signal.SIGKILL and n_loose > 0 and n_segments > 0
        back = ResultsStore.open(path).read()
        assert not back.duplicated(ROW_KEY).any()
        pd.testing.assert_frame_equal(_sorted(back), _sorted(reference), check_dtype=False)
    assert midway >= 1, "no kill landed mid-compaction"
    ResultsStore.open(path, config_hash="kill-test").compact(min_tasks=1)
    final = ResultsStore.open(path)
    assert final.done_tasks() == set(reference.task_id)
    pd.testing.assert_frame_equal(_sorted(final.read()), _sorted(reference), check_dtype=False)


@pytest.mark.slow
def test_reads_during_a_compaction_always_see_every_row(tmp_path: Path) -> None:
    reference = synthetic_rows(
        seed=11, obj_ids=(1, 2, 3, 4), n_candidates=3000, instances_per_obj=1
    )
    path = tmp_path / "s"
    store = ResultsStore.open(path, config_hash="kill-test")
    _write_all(store, reference)
    proc = subprocess.Popen(
        [sys.executable, "-c", _COMPACTOR, str(path)], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    reads = 0
    mixed = 0  # reads that saw both segments and loose task files
    while proc.poll() is None:
        reader = ResultsStore.open(path)
        n_loose = len(list(reader.tasks_dir.glob("t_*")))
        back = reader.read(["task_id", "stage", "grasp_id"])
        assert len(back) == len(reference) and not back.duplicated(ROW_KEY).any()
        reads += 1
        mixed += n_loose > 0 and reader.segments_dir.is_dir() and any(reader.segments_dir.iterdir())
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0 and int(out.strip()) == reference.task_id.nunique()
    assert reads >= 3 and mixed >= 1, (reads, mixed)
