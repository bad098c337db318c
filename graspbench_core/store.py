"""The results store: append-only Parquet, one file per finished task, safe against SIGKILL.

Layout of a store folder::

    STORE/
      store.json              metadata: format, version, config hash(es), results-changing settings
      plan.json               optional: every task id the runner planned (for progress / ETA)
      tasks/t_<task>.parquet  one file per finished task; its presence is the commit marker
      tasks/.tmp-*            files being written (never read; stale ones are removed on open)
      segments/s_<id>.parquet compacted task files (:meth:`ResultsStore.compact`); the task ids a
                              segment holds are in its Parquet metadata
      failures.jsonl          append-only log of failed task attempts (fsynced line by line)
      run.lock                held (flock) by the one ``graspbench run`` writing the store

Crash safety. A task file is written to a unique temp name in ``tasks/``, flushed and fsynced,
then ``os.replace``d onto its final name and the folder is fsynced. Readers list only final names,
so a half-written file is never read; a task is either entirely in the store or not at all. A rerun
asks :meth:`ResultsStore.is_done` and skips finished tasks, and writing the same task twice replaces
its single file, so no row is ever duplicated. Several processes (workers on one machine or on a
shared file system) may write different tasks at once.

Compaction. Thousands of small files are slow to read (~3 ms each), so the runner calls
:meth:`ResultsStore.compact` now and then (one compactor at a time, guarded by a file lock): it
merges loose task files into one segment (committed the same way), then deletes them. A task file
whose id a segment already holds is never read, so a compaction killed between the two steps
duplicates nothing, and the next compaction deletes the leftovers.

Task ids. Any string up to 180 characters (it becomes the file name, percent-encoded). The part
before the first ``/`` is the task *kind* used by :meth:`ResultsStore.progress` (``library`` or
``eval``); :func:`library_task_id` and :func:`eval_task_id` build the canonical ids.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import socket
import time
import traceback
import uuid
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal
from urllib.parse import quote, unquote

import pandas as pd
import pyarrow as pa
import pyarrow.dataset as pads
import pyarrow.parquet as pq

from .atomic import atomic_write, fsync_folder
from .results_schema import CATEGORICAL_COLUMNS, COLUMNS, SCHEMA, to_table
from .store_settings import StoreSettings
from .vocabulary import OUTCOMES, STAGES

__all__ = [
    "STORE_FORMAT",
    "STORE_VERSION",
    "DamagedStoreFileError",
    "ResultsStore",
    "StageProgress",
    "StoreConfigMismatchError",
    "StoreInUseError",
    "StoreProgress",
    "TaskFailure",
    "eval_task_id",
    "library_task_id",
    "parse_library_task_id",
    "task_kind",
]

log = logging.getLogger(__name__)

STORE_FORMAT = "graspbench-results"
STORE_VERSION = 3
"""2: rows carry reason, slip_mm / slip_deg, detected, collision_free, object_mass_kg; stages
library_on_gt; outcome missed. 3: rows carry ``robust`` (the library's knife-edge check)."""
_META = "store.json"
_PLAN = "plan.json"
_FAILURES = "failures.jsonl"
_TASKS = "tasks"
_SEGMENTS = "segments"
_SEG_PREFIX = "s_"
_LOCK = "compact.lock"
_RUN_LOCK = "run.lock"
_META_TASK_IDS = b"graspbench.task_ids"
_PREFIX = "t_"
_SUFFIX = ".parquet"
_TMP_PREFIX = ".tmp-"
_MAX_TASK_ID = 180
_STALE_TMP_S = 24 * 3600.0
_SAFE_CHARS = "-_=+,@"


_DICT_SCHEMA = pa.schema(
    [
        pa.field(f.name, pa.dictionary(pa.int32(), f.type), nullable=False)
        if f.name in CATEGORICAL_COLUMNS
        else f
        for f in SCHEMA
    ]
)


class StoreConfigMismatchError(ValueError):
    """Opening an existing store with a config whose results-changing parts differ."""


def library_task_id(*, mesh_source: str, gripper: str, obj_id: int) -> str:
    """Canonical id of the task that builds the grasp library of one (mesh, gripper, object)."""
    return f"library/{mesh_source}/{gripper}/{int(obj_id)}"


def eval_task_id(
    *,
    condition: str,
    estimator: str,
    gripper: str,
    scene_id: int,
    im_id: int,
    obj_id: int,
    inst: int,
) -> str:
    """Canonical id of the task that runs one instance's gt and est trials."""
    return (
        f"eval/{condition}/{estimator}/{gripper}/"
        f"{int(scene_id)}/{int(im_id)}/{int(obj_id)}/{int(inst)}"
    )


def parse_library_task_id(task_id: str) -> tuple[str, str, int]:
    """``(mesh_source, gripper, obj_id)`` of a :func:`library_task_id`."""
    kind, mesh_source, gripper, obj_id = task_id.split("/")
    if kind != "library":
        raise ValueError(f"task id {task_id!r} is not a library task id")
    return mesh_source, gripper, int(obj_id)


def task_kind(task_id: str) -> str:
    """The part of ``task_id`` before its first ``/`` (the whole id when it has none)."""
    return task_id.split("/", 1)[0]


def _task_filename(task_id: str) -> str:
    if not isinstance(task_id, str) or not task_id:
        raise ValueError(f"task id must be a non-empty string, got {task_id!r}")
    if len(task_id) > _MAX_TASK_ID:
        raise ValueError(f"task id {task_id[:40]!r}... is {len(task_id)} chars; max {_MAX_TASK_ID}")
    return _PREFIX + quote(task_id, safe=_SAFE_CHARS) + _SUFFIX


def _task_id_from_filename(name: str) -> str:
    return unquote(name[len(_PREFIX) : -len(_SUFFIX)])


def _tmp_name() -> str:
    return f"{_TMP_PREFIX}{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex}"


def _atomic_write_text(path: Path, text: str) -> None:
    data = text.encode("utf-8")
    tmp = path.parent / _tmp_name()  # the store's own temp naming: _clean_temp knows it
    atomic_write(path, lambda fh: fh.write(data), tmp_path=tmp, fsync_dir=True)


@dataclass(frozen=True)
class TaskFailure:
    """The latest recorded failure of a task that is not (yet) done."""

    task_id: str
    error: str
    """One-line error message (``ExceptionType: message``)."""
    attempts: int
    """How many failed attempts are recorded for this task."""
    time_utc: str
    detail: str = ""
    """Traceback or worker log excerpt, when given."""


@dataclass(frozen=True)
class StageProgress:
    """Rows and outcome counts of one stage."""

    stage: str
    n_rows: int
    outcome_counts: dict[str, int] = field(default_factory=dict)
    """Count per outcome in :data:`~graspbench_core.results_schema.OUTCOMES` order (all keys)."""


@dataclass(frozen=True)
class StoreProgress:
    """What :meth:`ResultsStore.progress` reports."""

    tasks_done: dict[str, int]
    """Finished tasks per task kind (``library``, ``eval``, ...)."""
    tasks_failed: dict[str, int]
    """Tasks per kind whose latest attempt failed and that are not done."""
    tasks_planned: dict[str, int] | None
    """Planned tasks per kind when the runner saved a plan, else None."""
    stages: tuple[StageProgress, ...]
    """One entry per stage in :data:`STAGES` order."""
    n_rows: int


class ResultsStore:
    """A results store folder. Create or open one with :meth:`open`."""

    def __init__(self, root: Path, meta: dict[str, Any], *, read_only: bool) -> None:
        self.root = root
        self.tasks_dir = root / _TASKS
        self.segments_dir = root / _SEGMENTS
        self._segment_tasks: dict[str, frozenset[str]] = {}
        self._meta = meta
        self.read_only = read_only
        self._pending_hash: tuple[str, dict[str, Any]] | None = None
        """A config hash admitted by ``allow_mixed`` and not yet in store.json: written by
        :meth:`run_lock` once the lock is held (a refused run changes nothing)."""

    # -- opening -----------------------------------------------------------------------------

    @classmethod
    def open(
        cls,
        path: str | Path,
        *,
        config_hash: str | None = None,
        settings: StoreSettings | Mapping[str, Any] | None = None,
        allow_mixed: bool = False,
        read_only: bool = False,
        clean_temp: bool = True,
    ) -> ResultsStore:
        """Open the store at ``path``, creating it when it does not exist.

        ``config_hash`` (see :func:`graspbench_core.config.config_hash`) identifies the
        results-changing settings; ``settings`` (a :class:`StoreSettings`, or its JSON form) is
        saved beside it, so a mismatch can be explained and a re-run uses them
        (:attr:`settings`). Opening an existing store with a different hash raises
        :class:`StoreConfigMismatchError` unless ``allow_mixed`` (the new hash is then added to
        the store's list). ``read_only=True`` (or no ``config_hash``) opens an existing store for
        reading: a missing store raises ``FileNotFoundError`` and writes raise ``PermissionError``.
        """
        root = Path(path)
        meta_path = root / _META
        if config_hash is None:
            read_only = True
        if not meta_path.is_file():
            if read_only:
                what = "folder has no store.json" if root.is_dir() else "folder does not exist"
                raise FileNotFoundError(f"results store {root}: not a results store ({what})")
            if root.exists() and not root.is_dir():
                raise ValueError(f"results store {root}: exists and is not a folder")
            if root.is_dir() and any(p.name != _TASKS for p in root.iterdir()):
                raise ValueError(
                    f"results store {root}: folder exists, is not empty and has no store.json; "
                    "refusing to turn it into a store"
                )
            (root / _TASKS).mkdir(parents=True, exist_ok=True)
            meta = {
                "format": STORE_FORMAT,
                "version": STORE_VERSION,
                "config_hashes": [config_hash],
                "settings": {config_hash: _settings_json(settings)},
                "created_utc": _utc_now(),
                "columns": {name: str(typ) for name, typ in COLUMNS.items()},
            }
            if not cls._create_meta(meta_path, meta):
                log.debug("store %s was created concurrently; opening it", root)
        meta = cls._read_meta(meta_path)
        store = cls(root, meta, read_only=read_only)
        if config_hash is not None:
            store._check_config(config_hash, settings, allow_mixed=allow_mixed)
        if not read_only and clean_temp:
            store._clean_temp()
        return store

    @staticmethod
    def _create_meta(meta_path: Path, meta: dict[str, Any]) -> bool:
        """Create store.json atomically; False when another process created it first."""
        tmp = meta_path.parent / _tmp_name()
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(meta, fh, indent=2, sort_keys=True)
            fh.flush()
            os.fsync(fh.fileno())
        try:
            os.link(tmp, meta_path)  # fails if it exists: first creator wins
            created = True
        except FileExistsError:
            created = False
        finally:
            tmp.unlink(missing_ok=True)
        fsync_folder(meta_path.parent)
        return created

    @staticmethod
    def _read_meta(meta_path: Path) -> dict[str, Any]:
        meta = _read_json(meta_path, "results store metadata")
        if meta.get("format") != STORE_FORMAT:
            raise ValueError(
                f"results store {meta_path}: format is {meta.get('format')!r}, "
                f"expected {STORE_FORMAT!r}"
            )
        if meta.get("version") != STORE_VERSION:
            why = (
                " (made before the library's knife-edge check and its 'robust' column: run "
                "the experiment into a new store)"
                if meta.get("version") == 2
                else ""
            )
            raise ValueError(
                f"results store {meta_path}: version {meta.get('version')!r}; this graspbench "
                f"reads version {STORE_VERSION}{why}"
            )
        return meta

    def _check_config(
        self,
        config_hash: str,
        settings: StoreSettings | Mapping[str, Any] | None,
        *,
        allow_mixed: bool,
    ) -> None:
        hashes = list(self._meta["config_hashes"])
        if config_hash in hashes:
            return
        if not allow_mixed:
            old = hashes[-1]
            old_settings = self._meta.get("settings", {}).get(old, {})
            diff = _describe_diff(old_settings, _settings_json(settings))
            raise StoreConfigMismatchError(
                f"results store {self.root} was written with config hash {old} but this config "
                f"hashes to {config_hash}{diff}. Its results would not be comparable: use a new "
                "output store, or pass --force (allow_mixed=True) to mix them deliberately"
            )
        if not self.read_only:
            self._pending_hash = (config_hash, _settings_json(settings))

    def _record_pending_hash(self) -> None:
        """Add the admitted config hash to store.json (under the run lock: see :meth:`open`)."""
        if self._pending_hash is None:
            return
        config_hash, settings = self._pending_hash
        self._meta = self._read_meta(self.root / _META)  # another run may have changed it
        hashes = list(self._meta["config_hashes"])
        if config_hash not in hashes:
            log.warning(
                "mixing config hash %s into store %s (had %s)", config_hash, self.root, hashes
            )
            meta = dict(self._meta)
            meta["config_hashes"] = [*hashes, config_hash]
            meta["settings"] = {**meta.get("settings", {}), config_hash: settings}
            _atomic_write_text(self.root / _META, json.dumps(meta, indent=2, sort_keys=True))
            self._meta = meta
        self._pending_hash = None

    def _clean_temp(self) -> None:
        host = socket.gethostname()
        now = time.time()
        for folder in (self.root, self.tasks_dir, self.segments_dir):
            for tmp in folder.glob(_TMP_PREFIX + "*"):
                parts = tmp.name[len(_TMP_PREFIX) :].rsplit("-", 2)
                dead = False
                if len(parts) == 3 and parts[0] == host and parts[1].isdigit():
                    dead = not _pid_alive(int(parts[1]))
                try:
                    stale = now - tmp.stat().st_mtime > _STALE_TMP_S
                except FileNotFoundError:
                    continue
                if dead or stale:
                    log.info("removing unfinished temp file %s", tmp)
                    tmp.unlink(missing_ok=True)

    # -- metadata ----------------------------------------------------------------------------

    @property
    def config_hashes(self) -> tuple[str, ...]:
        """Every config hash this store holds results of (more than one only if mixed)."""
        return tuple(self._meta["config_hashes"])

    @property
    def metadata(self) -> dict[str, Any]:
        """A copy of store.json."""
        return json.loads(json.dumps(self._meta))

    @property
    def settings(self) -> StoreSettings | None:
        """The settings the store was first run with (its first config hash's): what a re-run
        of a stored trial uses. None when store.json has none (a store written without them).
        Raises ``ValueError`` naming store.json and the field when they are malformed."""
        return self.settings_of(self.config_hashes[0]) if self.config_hashes else None

    def settings_of(self, config_hash: str) -> StoreSettings | None:
        """The settings saved with ``config_hash`` (None when none were saved)."""
        data = (self._meta.get("settings") or {}).get(config_hash)
        if not data:
            return None
        return StoreSettings.from_json(data, where=f"{self.root / _META}: settings[{config_hash}]")

    def _writable(self) -> None:
        if self.read_only:
            raise PermissionError(f"results store {self.root} was opened read-only")

    # -- tasks -------------------------------------------------------------------------------

    def task_path(self, task_id: str) -> Path:
        """The file a finished task lives in."""
        return self.tasks_dir / _task_filename(task_id)

    def is_done(self, task_id: str) -> bool:
        """True when ``task_id``'s rows are committed (in a task file or a segment)."""
        if self.task_path(task_id).is_file():
            return True
        return any(task_id in ids for ids in self._segments().values())

    def _task_files(self) -> list[Path]:
        return sorted(self.tasks_dir.glob(_PREFIX + "*" + _SUFFIX))

    def _segments(self) -> dict[str, frozenset[str]]:
        """Segment file name -> the task ids it holds (footers read once and cached)."""
        if not self.segments_dir.is_dir():
            return {}
        names = sorted(p.name for p in self.segments_dir.glob(_SEG_PREFIX + "*" + _SUFFIX))
        cache = self._segment_tasks
        for name in names:
            if name not in cache:
                path = self.segments_dir / name
                try:
                    meta = pq.read_schema(path).metadata or {}
                    ids = json.loads(meta[_META_TASK_IDS].decode("utf-8"))
                except FileNotFoundError:  # compacted away meanwhile
                    continue
                except (pa.ArrowException, OSError, KeyError, ValueError) as exc:
                    raise _damaged(path, exc) from exc
                if not isinstance(ids, list) or not all(isinstance(t, str) for t in ids):
                    raise _damaged(path, ValueError("its task id list is not a list of strings"))
                cache[name] = frozenset(ids)
        for name in set(cache) - set(names):
            del cache[name]
        return {name: cache[name] for name in names if name in cache}

    def _committed_files(self) -> tuple[list[Path], set[str]]:
        """Files to read (segments, then loose task files no segment holds) and all task ids.

        Loose files are listed *before* segments: a compaction commits its segment before it
        deletes the task files, so every task is in one of the two listings.
        """
        all_loose = self._task_files()
        segments = self._segments()
        covered: set[str] = set().union(*segments.values()) if segments else set()
        loose = [p for p in all_loose if _task_id_from_filename(p.name) not in covered]
        files = [self.segments_dir / name for name in segments] + loose
        return files, covered | {_task_id_from_filename(p.name) for p in loose}

    def done_tasks(self) -> set[str]:
        """The ids of every finished task."""
        return self._committed_files()[1]

    def libraries_without_candidates(self) -> list[tuple[str, str, int]]:
        """``(mesh_source, gripper, obj_id)`` of every finished library task with no rows: the
        sampler found no candidate, so ``S_gen = 0`` (PROTOCOL.md)."""
        done = {t for t in self.done_tasks() if task_kind(t) == "library"}
        if not done:
            return []
        with_rows = set(self.read_table(["task_id"]).column("task_id").unique().to_pylist())
        return sorted(parse_library_task_id(t) for t in done - with_rows)

    def write_task(
        self,
        task_id: str,
        rows: pd.DataFrame | pa.Table,
        *,
        if_exists: Literal["error", "replace", "skip"] = "error",
    ) -> Path:
        """Commit all rows of one finished task atomically and return its file.

        Every row must have ``task_id`` equal to ``task_id`` and match the schema
        (:func:`graspbench_core.results_schema.to_table`). A task with zero rows is valid (it
        finished and produced no trials, e.g. no grasp succeeded at the true pose). When the task
        is already done: ``"error"`` raises ``ValueError``, ``"skip"`` keeps the old file,
        ``"replace"`` replaces it atomically (never both: rows are not duplicated).
        """
        self._writable()
        if self._pending_hash is not None:
            raise RuntimeError(
                f"results store {self.root}: a config hash admitted with allow_mixed is written "
                "under the run lock: write tasks inside run_lock()"
            )
        final = self.task_path(task_id)
        if not final.exists() and self.is_done(task_id):  # held by a segment
            if if_exists == "skip":
                return final
            raise ValueError(
                f"results store {self.root}: task {task_id!r} is already done and compacted "
                "into a segment; it cannot be replaced"
            )
        if final.exists():
            if if_exists == "skip":
                return final
            if if_exists == "error":
                raise ValueError(f"results store {self.root}: task {task_id!r} is already done")
        table = to_table(rows)
        if table.num_rows:
            ids = table.column("task_id").unique().to_pylist()
            if ids != [task_id]:
                raise ValueError(
                    f"results rows for task {task_id!r} have task_id values {ids[:5]}; every row "
                    "must carry its task's id"
                )
        table = table.replace_schema_metadata(
            {
                "graspbench.task_id": task_id,
                "graspbench.written_utc": _utc_now(),
                "graspbench.config_hash": self._meta["config_hashes"][-1],
            }
        )
        atomic_write(
            final,
            lambda fh: pq.write_table(table, fh, compression="zstd"),
            tmp_path=self.tasks_dir / _tmp_name(),
            fsync_dir=True,
        )
        log.debug("committed task %s (%d rows)", task_id, table.num_rows)
        return final

    def record_failure(
        self, task_id: str, error: BaseException | str, *, detail: str | None = None
    ) -> None:
        """Append a failed attempt of ``task_id`` to ``failures.jsonl`` (fsynced).

        ``error`` may be the exception itself (its traceback becomes the detail) or a message.
        """
        self._writable()
        _task_filename(task_id)  # validates the id
        if isinstance(error, BaseException):
            message = f"{type(error).__name__}: {error}"
            if detail is None:
                detail = "".join(traceback.format_exception(error))
        else:
            message = str(error)
        record = {
            "task_id": task_id,
            "error": message.splitlines()[0] if message else "",
            "detail": (detail or "")[-4000:],
            "time_utc": _utc_now(),
            "pid": os.getpid(),
            "host": socket.gethostname(),
        }
        line = (json.dumps(record, sort_keys=True) + "\n").encode("utf-8")
        path = self.root / _FAILURES
        try:
            fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            try:
                os.write(fd, line)
                os.fsync(fd)
            finally:
                os.close(fd)
        except OSError as exc:  # ENOSPC ...: say which file
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
        log.warning("task %s failed: %s", task_id, record["error"])

    def failures(self, *, include_done: bool = False) -> dict[str, TaskFailure]:
        """Latest failure per task id (by default only of tasks that are not done since).

        A torn last line (the writer was killed mid-write) is skipped with a warning.
        """
        path = self.root / _FAILURES
        if not path.is_file():
            return {}
        counts: dict[str, int] = {}
        latest: dict[str, dict[str, Any]] = {}
        for lineno, raw in enumerate(path.read_bytes().splitlines(), 1):
            if not raw.strip():
                continue
            try:
                rec = json.loads(raw.decode("utf-8"))
                task_id = rec["task_id"]
                if not isinstance(task_id, str):
                    raise TypeError(task_id)
            except (UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError):
                log.warning("%s:%d: unreadable failure record skipped", path, lineno)
                continue
            counts[task_id] = counts.get(task_id, 0) + 1
            latest[task_id] = rec
        done = set() if include_done else self.done_tasks()
        return {
            tid: TaskFailure(
                task_id=tid,
                error=str(rec.get("error", "")),
                attempts=counts[tid],
                time_utc=str(rec.get("time_utc", "")),
                detail=str(rec.get("detail", "")),
            )
            for tid, rec in latest.items()
            if tid not in done
        }

    # -- the writer's lock --------------------------------------------------------------------

    @contextlib.contextmanager
    def run_lock(self) -> Iterator[None]:
        """Hold the store's run lock for the body, or raise :class:`StoreInUseError`.

        One ``graspbench run`` at a time per store: an ``fcntl.flock`` on ``run.lock``, which
        the kernel releases when its holder exits however it exits (SIGKILL included), so a
        stale lock cannot outlive a dead run. The holder's pid, host and start time are written
        into the file for the message the next run shows. Once it is held, the run's first
        writes happen: dead writers' temp files go, and a config hash admitted with
        ``allow_mixed`` is added to store.json (a run the lock refuses changes nothing).
        """
        self._writable()
        path = self.root / _RUN_LOCK
        fh = open(path, "a+")  # noqa: SIM115 - held for the body
        try:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                fh.seek(0)
                holder = fh.read().strip() or "another process"
                raise StoreInUseError(
                    f"results store {self.root} is in use by another graspbench run ({holder}; "
                    f"lock {path}); wait for it to finish, or use another store"
                ) from None
            fh.seek(0)
            fh.truncate()
            fh.write(f"pid {os.getpid()} on {socket.gethostname()} since {_utc_now()}\n")
            fh.flush()
            try:
                # the first writes of a run, now that it holds the store
                self._clean_temp()
                self._record_pending_hash()
                yield
            finally:
                fh.seek(0)
                fh.truncate()
                fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
        finally:
            fh.close()

    # -- plan --------------------------------------------------------------------------------

    def write_plan(
        self,
        task_ids: Iterable[str],
        *,
        instances: Sequence[Mapping[str, Any]] = (),
        gripper_choice: Sequence[Mapping[str, Any]] = (),
    ) -> None:
        """Save the runner's full task list (replacing any earlier plan) for progress reports.

        ``instances``: one record per (condition, estimator) with the GT instance counts of the
        plan (``n_instances``, ``n_detected``, ``n_missed``, ``missing``), which rows alone
        cannot tell (a skipped missed instance has none). ``gripper_choice``: with
        ``[evaluation] gripper = "best"``, the gripper each (mesh source, object) is evaluated
        with and why (:func:`~graspbench_core.gripper_study.choose_best_grippers`).
        """
        self._writable()
        ids = sorted(set(task_ids))
        for tid in ids:
            _task_filename(tid)
        plan = {
            "tasks": ids,
            "instances": [dict(r) for r in instances],
            "gripper_choice": [dict(r) for r in gripper_choice],
        }
        _atomic_write_text(self.root / _PLAN, json.dumps(plan))

    def _plan(self) -> dict[str, Any] | None:
        """plan.json checked (``tasks``: a list of strings, ``instances``: a list of objects);
        None without one. A damaged plan raises ``ValueError`` naming it and the fix."""
        path = self.root / _PLAN
        if not path.is_file():
            return None
        plan = _read_json(path, "the runner's plan")
        tasks, instances = plan.get("tasks"), plan.get("instances", [])
        if not isinstance(tasks, list) or not all(isinstance(t, str) for t in tasks):
            raise ValueError(f"{path}: 'tasks' must be a list of task ids; {_PLAN_FIX}")
        if not isinstance(instances, list) or not all(isinstance(r, dict) for r in instances):
            raise ValueError(f"{path}: 'instances' must be a list of objects; {_PLAN_FIX}")
        return plan

    def planned_gripper_choice(self) -> list[dict[str, Any]]:
        """The plan's ``gripper_choice`` records (empty without a plan or a best-gripper run)."""
        plan = self._plan()
        choice = (plan or {}).get("gripper_choice", [])
        return [dict(r) for r in choice if isinstance(r, dict)] if isinstance(choice, list) else []

    def planned_instances(self) -> list[dict[str, Any]]:
        """The plan's instance counts per (condition, estimator); [] without a plan."""
        plan = self._plan()
        return [] if plan is None else list(plan.get("instances", []))

    def planned_tasks(self) -> list[str] | None:
        """The saved plan, or None when the runner saved none."""
        plan = self._plan()
        return None if plan is None else list(plan["tasks"])

    # -- reading -----------------------------------------------------------------------------

    def read_table(
        self,
        columns: Sequence[str] | None = None,
        *,
        where: Mapping[str, object] | None = None,
        dictionary: bool = False,
    ) -> pa.Table:
        """Every committed row as an Arrow table (only ``columns`` when given).

        ``where`` keeps the rows whose column equals the value, or is one of the values when a
        list / tuple / set is given (all conditions must hold), e.g.
        ``{"stage": ["gt", "est"], "obj_id": 5}``; row groups are skipped where possible.
        ``dictionary`` reads the categorical string columns as Arrow dictionary arrays.
        """
        named = [*(columns or []), *(where or {})]
        unknown = [c for c in named if c not in COLUMNS]
        if unknown:
            raise ValueError(f"unknown results column(s) {unknown}; known: {list(COLUMNS)}")
        expr = None
        for name, value in (where or {}).items():
            if isinstance(value, list | tuple | set | frozenset):
                term = pads.field(name).isin(list(value))
            else:
                term = pads.field(name) == value
            expr = term if expr is None else expr & term
        schema = _DICT_SCHEMA if dictionary else SCHEMA
        fmt = pads.ParquetFileFormat(
            read_options=pads.ParquetReadOptions(
                dictionary_columns=list(CATEGORICAL_COLUMNS) if dictionary else None
            )
        )
        for attempt in range(5):
            files = [str(p) for p in self._committed_files()[0]]
            if not files:
                table = schema.empty_table()
                return table.select(list(columns)) if columns is not None else table
            try:
                dataset = pads.dataset(files, schema=schema, format=fmt)
                table = dataset.to_table(
                    columns=list(columns) if columns is not None else None, filter=expr
                )
            except (OSError, pa.ArrowException) as exc:
                # a concurrent compaction (or replace) removed a listed file: list again
                if attempt < 4 and not all(Path(f).exists() for f in files):
                    log.debug("store %s changed while reading; retrying", self.root)
                    continue
                raise _first_damaged(files, schema, exc) from exc
            return table.unify_dictionaries() if dictionary else table
        raise AssertionError("unreachable")  # pragma: no cover

    def read(
        self,
        columns: Sequence[str] | None = None,
        *,
        where: Mapping[str, object] | None = None,
        categorical: bool = True,
    ) -> pd.DataFrame:
        """Every committed row as a DataFrame (segments first, then loose task files).

        ``where``: row filter, see :meth:`read_table`. ``categorical`` reads the low-cardinality
        string columns
        (:data:`~graspbench_core.results_schema.CATEGORICAL_COLUMNS`) as pandas ``category``.
        """
        return self.read_table(columns, where=where, dictionary=categorical).to_pandas()

    def compact(self, *, min_tasks: int = 2, max_rows_per_segment: int = 4_000_000) -> int:
        """Merge loose task files into segments; return how many task files were merged.

        Safe to call while workers write new tasks (they are merged next time). Returns 0 without
        waiting when another process is compacting. Rows and task ids are unchanged: only the
        files they live in. Does nothing when fewer than ``min_tasks`` task files are loose.
        """
        self._writable()
        self.segments_dir.mkdir(exist_ok=True)
        with open(self.root / _LOCK, "a+b") as lock:
            try:
                fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                log.info("store %s: another process is compacting; skipped", self.root)
                return 0
            try:
                return self._compact_locked(min_tasks, max_rows_per_segment)
            finally:
                fcntl.flock(lock.fileno(), fcntl.LOCK_UN)

    def _compact_locked(self, min_tasks: int, max_rows: int) -> int:
        segments = self._segments()
        covered: set[str] = set().union(*segments.values()) if segments else set()
        loose = self._task_files()
        leftovers = [p for p in loose if _task_id_from_filename(p.name) in covered]
        for p in leftovers:  # a compaction was killed after committing its segment
            p.unlink(missing_ok=True)
        todo = [p for p in loose if _task_id_from_filename(p.name) not in covered]
        if len(todo) < min_tasks:
            if leftovers:
                fsync_folder(self.tasks_dir)
            return 0
        merged = 0
        batch: list[tuple[str, Path, pa.Table]] = []
        n_rows = 0
        for i, path in enumerate(todo):
            try:
                table = pq.read_table(path, schema=SCHEMA)
            except FileNotFoundError:  # replaced or removed meanwhile
                continue
            except (pa.ArrowException, OSError) as exc:
                raise _damaged(path, exc) from exc
            batch.append((_task_id_from_filename(path.name), path, table))
            n_rows += table.num_rows
            if n_rows >= max_rows or i == len(todo) - 1:
                merged += self._write_segment(batch)
                batch, n_rows = [], 0
        if batch:
            merged += self._write_segment(batch)
        log.info("store %s: compacted %d task files", self.root, merged)
        return merged

    def _write_segment(self, batch: list[tuple[str, Path, pa.Table]]) -> int:
        table = pa.concat_tables([t.replace_schema_metadata(None) for _, _, t in batch])
        ids = [tid for tid, _, _ in batch]
        table = table.replace_schema_metadata({_META_TASK_IDS: json.dumps(ids).encode("utf-8")})
        name = f"{_SEG_PREFIX}{time.strftime('%Y%m%dT%H%M%S', time.gmtime())}-{uuid.uuid4().hex}"
        final = self.segments_dir / (name + _SUFFIX)
        atomic_write(
            final,
            lambda fh: pq.write_table(table, fh, compression="zstd", row_group_size=1 << 20),
            tmp_path=self.segments_dir / _tmp_name(),
            fsync_dir=True,
        )
        for _, path, _ in batch:
            path.unlink(missing_ok=True)
        fsync_folder(self.tasks_dir)
        return len(batch)

    def recent_task_rate(self, *, window_s: float = 600.0) -> float:
        """Tasks committed per second over the last ``window_s`` seconds (from file times).

        The span is the window, or less when the oldest recent commit is younger (a run that
        started 1 min ago is measured over that minute). Counts loose task files only (a
        compaction resets it); 0.0 when none is recent.
        """
        now = time.time()
        ages = []
        for p in self._task_files():
            try:
                age = now - p.stat().st_mtime
            except FileNotFoundError:
                continue
            if age <= window_s:
                ages.append(age)
        if not ages:
            return 0.0
        return len(ages) / max(min(max(ages), window_s), 1.0)

    def progress(self) -> StoreProgress:
        """Tasks done / failed per kind, rows and outcome counts per stage."""
        done = self.done_tasks()
        failed = self.failures()
        plan = self.planned_tasks()
        tasks_done = _count_kinds(done)
        tasks_failed = _count_kinds(failed)
        planned = _count_kinds(plan) if plan is not None else None
        table = self.read_table(["stage", "outcome"])
        counts: dict[tuple[str, str], int] = {}
        if table.num_rows:
            grouped = table.group_by(["stage", "outcome"]).aggregate([([], "count_all")])
            for stage, outcome, n in zip(
                grouped.column("stage").to_pylist(),
                grouped.column("outcome").to_pylist(),
                grouped.column("count_all").to_pylist(),
                strict=True,
            ):
                counts[(stage, outcome)] = int(n)
        stages = tuple(
            StageProgress(
                stage=stage,
                n_rows=sum(n for (s, _), n in counts.items() if s == stage),
                outcome_counts={o: counts.get((stage, o), 0) for o in OUTCOMES},
            )
            for stage in STAGES
        )
        return StoreProgress(
            tasks_done=tasks_done,
            tasks_failed=tasks_failed,
            tasks_planned=planned,
            stages=stages,
            n_rows=table.num_rows,
        )


def _count_kinds(task_ids: Iterable[str]) -> dict[str, int]:
    out: dict[str, int] = {}
    for tid in task_ids:
        kind = task_kind(tid)
        out[kind] = out.get(kind, 0) + 1
    return out


def _settings_json(settings: StoreSettings | Mapping[str, Any] | None) -> dict[str, Any]:
    if isinstance(settings, StoreSettings):
        return settings.to_json()
    return dict(settings or {})


def _describe_diff(old: Mapping[str, Any], new: Mapping[str, Any]) -> str:
    flat_old, flat_new = _flatten(old), _flatten(new)
    keys = sorted(set(flat_old) | set(flat_new))
    diffs = [
        f"{k}: {flat_old.get(k, '<unset>')!r} -> {flat_new.get(k, '<unset>')!r}"
        for k in keys
        if flat_old.get(k, "<unset>") != flat_new.get(k, "<unset>")
    ]
    return f" ({'; '.join(diffs)})" if diffs else ""


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


_PLAN_FIX = "delete it and rerun `graspbench run` (it is rewritten from the config)"


def _read_json(path: Path, what: str) -> dict[str, Any]:
    """A JSON object file of the store; anything else raises ``ValueError`` naming it."""
    try:
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: {what} is not valid JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path}: {what} must be a JSON object, got {type(data).__name__}")
    return data


class DamagedStoreFileError(ValueError):
    """A results file of the store (task file or segment) that cannot be read."""


def _damaged(path: Path, exc: BaseException) -> DamagedStoreFileError:
    return DamagedStoreFileError(
        f"{path}: damaged results file ({type(exc).__name__}: {exc}); move it out of the store "
        "and rerun `graspbench run` to compute its tasks again"
    )


def _first_damaged(files: Sequence[str], schema: pa.Schema, exc: BaseException) -> Exception:
    """The error naming the first unreadable file of ``files`` (``exc`` itself if none is)."""
    for f in files:
        try:
            pq.read_table(f, schema=schema)
        except (pa.ArrowException, OSError) as file_exc:
            return _damaged(Path(f), file_exc)
    return exc if isinstance(exc, Exception) else RuntimeError(str(exc))


class StoreInUseError(OSError):
    """Another process runs an experiment into this store (:meth:`ResultsStore.run_lock`)."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _utc_now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
