"""The demo's answer, computed once: the demo experiment's ``gt->gt`` part run in the background.

`graspbench demo` opens the demo experiment (its TOML), whose outcomes nobody has computed on a
fresh machine: every chart would be empty until many selections were evaluated by hand. At the
first start :class:`DemoResults` runs the experiment reduced to what fits in a few minutes on 2
cores (the GT meshes, condition ``gt->gt``, every object, gripper and instance; the same
candidates and trial settings, so the same rows as a full ``graspbench run`` of the TOML) with
the batch runner into a results store under the per-user cache. The inspector reads that store
beside its own results cache (:meth:`app.model.data.InspectorData.known_rows`), so after the
first start
every chart is full when a page opens; while the run goes on, the charts say how far along it is.
A killed server resumes the run at the next start (the store keeps every finished task).
"""

from __future__ import annotations

import dataclasses
import logging
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from graspbench_core.config import ExperimentConfig, config_hash

__all__ = ["DemoResults", "demo_results_store", "reduced_experiment"]

log = logging.getLogger(__name__)

REFRESH_S = 5.0
"""How often (s) the inspector re-reads the store while the run adds tasks."""


def demo_results_store(cfg: ExperimentConfig) -> Path:
    """Where the demo experiment's background results live: keyed by the dataset and the
    experiment's results-changing settings (another seed or trial setting: another store)."""
    from graspbench_core.cache import cache_dir

    return cache_dir("demo-results") / f"{cfg.dataset_root.name}-{config_hash(cfg)}"


def reduced_experiment(cfg: ExperimentConfig, store: Path) -> ExperimentConfig:
    """``cfg`` reduced to its ``gt->gt`` evaluations on the GT meshes (the estimators that
    estimated against the GT mesh), into ``store``: the same sampling and trial settings, so
    every row is the full experiment's row."""
    return dataclasses.replace(
        cfg,
        mesh_sources=tuple(m for m in cfg.mesh_sources if m.name == "gt"),
        estimators=tuple(e for e in cfg.estimators if e.mesh == "gt"),
        conditions=("gt->gt",),
        store=store,
    )


class DemoResults:
    """The background run of the reduced demo experiment and what the pages are told of it.

    ``on_rows()`` is called (from the run's thread) whenever the store holds new rows.
    """

    def __init__(
        self,
        cfg: ExperimentConfig,
        *,
        workers: int = 2,
        on_rows: Callable[[], None] = lambda: None,
    ) -> None:
        self.store_path = demo_results_store(cfg)
        self.cfg = reduced_experiment(cfg, self.store_path)
        self.workers = workers
        self.on_rows = on_rows
        self.done = threading.Event()
        self.error = ""
        self.tasks_done = 0
        self.tasks_total = 0
        self.stage = ""
        self._rows: Any = None
        self._lock = threading.Lock()
        self._read_at = 0.0
        self._thread: threading.Thread | None = None

    # ---- what the pages read -----------------------------------------------------------------
    def rows(self) -> Any:
        """The store's rows (None before any task is stored)."""
        with self._lock:
            return self._rows

    def describe(self) -> str:
        """One line for the charts: how far the background run is."""
        if self.error:
            return f"demo results: the background run failed ({self.error})"
        if self.done.is_set():
            return f"demo results: complete ({self.tasks_total} tasks, `gt->gt`)"
        if self.stage == "another server's":
            return (
                "demo results: another inspector server computes them; the charts fill as they land"
            )
        if not self.tasks_total:
            return "demo results: the background run is starting (`gt->gt`, every instance)"
        return (
            f"demo results: computing in the background, {self.stage} stage, "
            f"{self.tasks_done} of {self.tasks_total} tasks (the charts fill as they land)"
        )

    # ---- the run -----------------------------------------------------------------------------
    def start(self) -> threading.Thread:
        """Read what the store holds, then run what is missing in a background thread."""
        self._thread = threading.Thread(target=self._run, name="demo-results", daemon=True)
        self._thread.start()
        return self._thread

    def _refresh(self, *, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._read_at < REFRESH_S:
            return
        self._read_at = now
        from graspbench_core.store import ResultsStore

        try:
            rows = ResultsStore.open(self.store_path, read_only=True).read(categorical=False)
        except (FileNotFoundError, ValueError, OSError) as exc:
            log.debug("demo results store not readable yet: %s", exc)
            return
        with self._lock:
            changed = self._rows is None or len(rows) != len(self._rows)
            self._rows = rows if len(rows) else None
        if changed and len(rows):
            self.on_rows()

    def _progress(self, event: Any) -> None:
        self.stage, self.tasks_done, self.tasks_total = (
            event.stage,
            event.tasks_done,
            event.tasks_total,
        )
        self._refresh()

    def _run(self) -> None:
        from graspbench_core.runner import run_experiment
        from graspbench_core.store import StoreInUseError

        t0 = time.perf_counter()
        self._refresh(force=True)
        try:
            _lower_priority()
            while True:
                try:
                    summary = run_experiment(
                        self.cfg, executor="process", workers=self.workers, progress=self._progress
                    )
                    break
                except StoreInUseError:  # another inspector runs it: show its rows, then resume
                    self.stage = "another server's"
                    self.on_rows()
                    time.sleep(REFRESH_S)
                    self._refresh(force=True)
            self.stage = "done"
            self.tasks_total = sum(summary.tasks_run.values()) + sum(summary.tasks_skipped.values())
            self.tasks_done = self.tasks_total
            log.info(
                "demo results: %d trials in %.0f s into %s",
                summary.trials,
                time.perf_counter() - t0,
                self.store_path,
            )
        except Exception as exc:  # the inspector works without them
            self.error = str(exc) or type(exc).__name__
            log.warning("demo results: background run failed: %s", self.error)
        finally:
            self._refresh(force=True)
            self.done.set()
            self.on_rows()


def _lower_priority() -> None:
    """Lower this thread's CPU priority (``nice`` + 10; on Linux a thread's own, inherited by the
    worker processes it starts): a click's live trial on the inspector's workers goes first."""
    try:
        os.nice(10)
    except OSError:
        log.debug("could not lower the demo run's CPU priority")
