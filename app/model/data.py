"""What the inspector shows, loaded once per server and shared by every client (read-only).

:class:`InspectorData` opens a BOP dataset, the estimators' results CSVs, the reconstructions and
the gripper folder, and keeps everything that failed to load as a human-readable *problem* (shown in
the page and logged) instead of failing: a broken CSV line, a missing mesh or an unknown gripper
affects only the items that need it.

Expensive things (instances of an image, object display meshes, grasp candidates, gripper display
geometry) are computed on first use and cached; caches are guarded by one lock per key so two
clients asking for the same thing compute it once.
"""

from __future__ import annotations

import hashlib
import json
import logging
import re
import threading
import time
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import trimesh

from graspbench_core.bop import BopDataset, Estimate, Instance, match_estimates
from graspbench_core.bop.dataset import find_model_file
from graspbench_core.bop.results import parse_results_name, read_results_lenient
from graspbench_core.config import ExperimentConfig
from graspbench_core.demo.reconstructions import METHODS
from graspbench_core.grasps import GraspSet, reuse_problem, store_candidates_path
from graspbench_core.grippers import GRIPPER_NAMES, GripperSpec, get_gripper
from graspbench_core.meshes import decimated, load_object_mesh
from graspbench_core.pose_errors import ModelErrorContext, PoseErrors, compute_pose_errors, te
from graspbench_core.store_settings import StoreSettings
from graspbench_core.vocabulary import condition_of

__all__ = [
    "DISPLAY_MAX_FACES",
    "RECON_METHODS",
    "WHAT_IF",
    "EstimatorSource",
    "InspectorData",
    "decimate_for_display",
    "split_estimator_name",
]

log = logging.getLogger(__name__)

T = TypeVar("T")

WHAT_IF = "what-if (GT + sliders)"
"""Name of the pseudo-estimator whose pose is the GT pose plus the what-if sliders' error."""

RECON_METHODS: tuple[str, ...] = METHODS
"""The paper's reconstruction methods (recognised as the mesh suffix of an estimator name)."""

DISPLAY_MAX_FACES = 4000
"""Object display meshes are decimated to about this many faces (physics keeps the full mesh)."""

DEFAULT_N_CANDIDATES = 120
"""Grasp candidates sampled per (mesh, gripper, object) when no store says otherwise."""


def split_estimator_name(
    method: str, recon_methods: Sequence[str] = RECON_METHODS
) -> tuple[str, str]:
    """``(estimator, reference mesh)`` from a results file's method name.

    The demo dataset names its files ``{estimator}-{mesh}_{dataset}-test.csv`` with ``mesh``
    ``gt`` or a reconstruction method; any other method name is an estimator against the GT mesh.
    """
    for mesh in sorted(recon_methods, key=len, reverse=True):
        if method.endswith(f"-{mesh}") and len(method) > len(mesh) + 1:
            return method[: -len(mesh) - 1], mesh
    if method.endswith("-gt") and len(method) > 3:
        return method[:-3], "gt"
    return method, "gt"


def decimate_for_display(
    mesh: trimesh.Trimesh, max_faces: int = DISPLAY_MAX_FACES
) -> trimesh.Trimesh:
    """A copy of ``mesh`` with at most about ``max_faces`` faces (quadric decimation)."""
    return decimated(mesh, max_faces)


@dataclass(frozen=True)
class EstimatorSource:
    """One results CSV: the estimator's name, the mesh it estimated against, its estimates."""

    name: str
    """Label shown in the page: the file's method name (``gdrnppso``, ``fplike-nerfacto``)."""
    estimator: str
    """Estimator part of the name."""
    est_mesh: str
    """``gt`` or a reconstruction method: the mesh the poses were estimated against."""
    path: Path
    by_image: dict[tuple[int, int], list[Estimate]] = field(repr=False)
    """Estimates grouped by ``(scene_id, im_id)``."""
    n_rows: int = 0


class _KeyedCache:
    """A dict cache with one lock per key: concurrent callers of one key compute it once."""

    def __init__(self) -> None:
        self._values: dict[Hashable, Any] = {}
        self._locks: dict[Hashable, threading.Lock] = {}
        self._guard = threading.Lock()

    def get(self, key: Hashable, compute: Callable[[], T]) -> T:
        if key in self._values:
            return self._values[key]
        with self._guard:
            lock = self._locks.setdefault(key, threading.Lock())
        with lock:
            if key not in self._values:
                self._values[key] = compute()
            return self._values[key]


class InspectorData:
    """Dataset, estimates, reconstructions and grippers of one inspector server.

    Parameters
    ----------
    dataset
        A BOP dataset folder. If it is not one, :attr:`problems` says why and the inspector
        shows an empty scene list.
    results
        BOP results CSVs (``{method}_{dataset}-{split}.csv``). Bad lines are skipped and listed.
    recon
        Folder of reconstructions ``<recon>/<method>/obj_0000NN.{ply,obj}`` (mm, BOP model frame).
    grippers_dir
        burg-toolkit style gripper folder (``<dir>/<name>/model.urdf``); None: embedded defaults.
    store
        A results store folder (``graspbench run``); its rows feed the side panels.
    split
        Dataset split folder name.
    n_candidates, seed
        Grasp candidates sampled per (mesh, gripper, object), and the sampler's seed.
    experiment
        The experiment config (``graspbench serve CONFIG``): its sampling, trial settings,
        grippers, estimators and conditions are the inspector's, so grasp ``k`` is the runner's
        grasp ``k`` and an evaluation gives the rows the runner would store. Build it with
        :meth:`from_config`.
    """

    def __init__(
        self,
        dataset: str | Path,
        *,
        results: Sequence[str | Path] = (),
        recon: str | Path | None = None,
        grippers_dir: str | Path | None = None,
        store: str | Path | None = None,
        split: str = "test",
        n_candidates: int = DEFAULT_N_CANDIDATES,
        seed: int = 0,
        experiment: ExperimentConfig | None = None,
    ) -> None:
        self.experiment = experiment
        self.dataset_root = Path(dataset)
        self.grippers_dir = Path(grippers_dir) if grippers_dir is not None else None
        self.n_candidates = int(n_candidates)
        self.seed = int(seed)
        if experiment is not None:
            self.n_candidates, self.seed = experiment.n_candidates, experiment.seed
        self.problems: list[str] = []
        self._problem_lock = threading.Lock()
        self._cache = _KeyedCache()
        self.dataset: BopDataset | None = None
        try:
            self.dataset = BopDataset(self.dataset_root, split=split)
        except (FileNotFoundError, ValueError) as exc:
            self.add_problem(f"dataset: {exc}")
        self.images: list[tuple[int, int]] = self._list_images()
        self.recon_dirs: dict[str, Path] = (
            self._list_recon(recon)
            if experiment is None
            else {m.name: m.folder for m in experiment.mesh_sources if m.name != "gt"}
        )
        self.sources: dict[str, EstimatorSource] = {}
        """Results files by method name (``fpsynth-nerfacto``)."""
        if experiment is None:
            for path in results:
                self._load_results(Path(path))
        else:  # the experiment's names and meshes, as the runner's rows carry them
            for est in experiment.estimators:
                self._load_results(est.results, estimator=est.name, est_mesh=est.mesh)
        self.store_rows: Any = None
        self.store_settings: StoreSettings | None = None
        """The settings the store was run with (None without a store, or a store without)."""
        self.store_path = Path(store) if store is not None else None
        if self.store_path is not None:
            self._load_store(self.store_path)
            self._check_store_settings()
        self._results_lock = threading.Lock()
        self._cache_store: Any = None
        self._cache_rows: Any = None
        self._row_sources: list[Callable[[], Any]] = []
        self._sources_ready: list[threading.Event] = []
        self._known: Any = None
        """The combined known rows (cache and row sources), rebuilt after a change."""
        self._rows_listeners: list[Callable[[], None]] = []
        self.background_note: Callable[[], str] | None = None
        """Says how far the background run behind a row source is (the demo's results)."""
        self.rows_version = 0
        """Bumped whenever :meth:`record_rows` adds rows (sessions refresh their outcomes)."""
        self.worst = WorstCases(self)

    # ---- problems -------------------------------------------------------------------------
    def add_problem(self, message: str) -> None:
        """Record a problem (shown in every page, logged once)."""
        with self._problem_lock:
            if message in self.problems:
                return
            self.problems.append(message)
        log.warning("%s", message)

    # ---- loading --------------------------------------------------------------------------
    def _list_images(self) -> list[tuple[int, int]]:
        if self.dataset is None:
            return []
        out = []
        for sid in self.dataset.scene_ids():
            try:
                gts = self.dataset.scene_gt(sid)
                cams = self.dataset.scene_camera(sid)
            except (FileNotFoundError, ValueError) as exc:
                self.add_problem(f"scene {sid}: {exc}")
                continue
            for im_id in sorted(gts):
                if im_id in cams:
                    out.append((sid, im_id))
                else:
                    self.add_problem(
                        f"{self.dataset.scene_dir(sid)}/scene_camera.json: no entry for image "
                        f"{im_id} (skipped)"
                    )
        if not out:
            self.add_problem(f"dataset {self.dataset_root}: no images with ground truth found")
        return out

    def _list_recon(self, recon: str | Path | None) -> dict[str, Path]:
        if recon is None:
            return {}
        root = Path(recon)
        if not root.is_dir():
            self.add_problem(f"--recon {root}: folder not found (reconstructions unavailable)")
            return {}
        dirs = {p.name: p for p in sorted(root.iterdir()) if p.is_dir()}
        if not dirs:
            self.add_problem(f"--recon {root}: no <method>/ folders inside")
        return dirs

    @classmethod
    def from_config(
        cls, cfg: ExperimentConfig, *, store: str | Path | None = None
    ) -> InspectorData:
        """The inspector's data for the experiment ``cfg`` (what ``graspbench run`` runs):
        its dataset, estimators (by their config names), reconstructions, grippers, sampling
        and ``[trial]`` settings; ``store``: its results store (or another one, whose differing
        settings are named as a problem)."""
        return cls(
            cfg.dataset_root,
            grippers_dir=cfg.gripper_assets,
            store=store,
            split=cfg.split,
            experiment=cfg,
        )

    def _load_results(
        self, path: Path, *, estimator: str | None = None, est_mesh: str | None = None
    ) -> None:
        try:
            method, _, _ = parse_results_name(path)
        except ValueError as exc:
            if estimator is None:
                self.add_problem(f"results {path}: {exc}")
            method = path.stem
        if estimator is not None:
            method = estimator
        if not path.is_file():
            self.add_problem(f"results {path}: file not found")
            return
        try:
            estimates, problems = read_results_lenient(path)
        except (OSError, ValueError) as exc:
            self.add_problem(f"results {path}: {exc}")
            return
        for p in problems[:20]:
            self.add_problem(f"skipped: {p}")
        if len(problems) > 20:
            self.add_problem(f"results {path}: {len(problems) - 20} more bad lines skipped")
        by_image: dict[tuple[int, int], list[Estimate]] = {}
        for e in estimates:
            by_image.setdefault((e.scene_id, e.im_id), []).append(e)
        if estimator is None or est_mesh is None:
            estimator, est_mesh = split_estimator_name(method, (*RECON_METHODS, *self.recon_dirs))
        if est_mesh != "gt" and est_mesh not in self.recon_dirs:
            self.add_problem(
                f"results {path.name}: estimated against reconstruction {est_mesh!r}, which is not "
                "in --recon (the red object shows the GT mesh instead)"
            )
        name = method
        while name in self.sources or name == WHAT_IF:
            name += "'"
        self.sources[name] = EstimatorSource(
            name=name,
            estimator=estimator,
            est_mesh=est_mesh,
            path=path,
            by_image=by_image,
            n_rows=len(estimates),
        )
        log.debug("results %s: %d estimates (%d bad lines)", path, len(estimates), len(problems))

    def _load_store(self, path: Path) -> None:
        try:
            from graspbench_core.store import ResultsStore

            store = ResultsStore.open(path, read_only=True)
            self.store_rows = store.read()
            self.store_settings = store.settings
        except Exception as exc:  # any failure is shown, the app stays usable
            self.add_problem(f"store {path}: {exc}")
            self.store_rows = None

    @property
    def settings(self) -> StoreSettings:
        """The settings in force (candidates and ``[trial]``): the store's when it has them,
        else the experiment's, else the flags' (``n_candidates``, ``seed``, default trial)."""
        if self.store_settings is not None:
            return self.store_settings
        if self.experiment is not None:
            return self.experiment.store_settings()
        return StoreSettings(n_candidates=self.n_candidates, seed=self.seed)

    def _check_store_settings(self) -> None:
        """With an experiment and a store: name every sampling or ``[trial]`` setting that
        differs (the store's rows are shown, the experiment's settings are not mixed in)."""
        stored = self.store_settings
        if self.experiment is None or stored is None:
            return
        diffs = stored.differences(
            self.experiment.store_settings(), mine="store", theirs=self.experiment.path.name
        )
        if diffs:
            self.add_problem(
                f"store {self.store_path}: its settings differ from the experiment's ("
                + "; ".join(diffs)
                + "): the page shows the store's rows and re-runs trials with the store's settings"
            )

    def settings_summary(self) -> str:
        """Which experiment the page shows: sampling and trial settings, and where they come
        from (the store, the experiment file, or the flags' defaults)."""
        from graspbench_core.protocol import settings_hash

        n, seed = self.sampling()
        origin = (
            f"store `{self.store_path.name}`"
            if self.store_settings is not None and self.store_path is not None
            else f"experiment `{self.experiment.path.name}`"
            if self.experiment is not None
            else "the inspector's defaults (no experiment file: `graspbench serve CONFIG`)"
        )
        overrides = self._trial_overrides()
        trial = ", ".join(f"{k} = {v}" for k, v in sorted(overrides.items())) or "defaults"
        return (
            f"**Experiment** ({origin}): {n} candidates per (mesh, gripper, object), seed "
            f"{seed}, collision_free {str(self.collision_free).lower()}; trial: {trial} "
            f"(settings hash `{settings_hash(self.trial_settings())}`)"
        )

    # ---- the results every page sees --------------------------------------------------------
    def results_cache_path(self) -> Path:
        """Without ``--store``: the shared results cache of this dataset and these settings, a
        results store under the per-user cache (kept across reloads and server restarts)."""
        from graspbench_core.cache import cache_dir
        from graspbench_core.protocol import settings_hash
        from graspbench_core.store import STORE_VERSION

        fields: dict[str, Any] = {
            "dataset": str(self.dataset_root.resolve()),
            "n_candidates": self.n_candidates,
            "seed": self.seed,
            "collision_free": self.collision_free,
            "trial": settings_hash(self.trial_settings()),
            "store_version": STORE_VERSION,
        }
        overrides = self._trial_overrides()
        if overrides:  # e.g. object_mass = "ycb": per object, not in the hash above
            fields["trial_overrides"] = overrides
        key = json.dumps(fields, sort_keys=True, default=str)
        digest = hashlib.sha256(key.encode("utf-8")).hexdigest()[:16]
        return cache_dir("inspector-results") / f"{self.dataset_root.name}-{digest}"

    def _results_cache(self) -> Any:
        from graspbench_core.store import ResultsStore

        if self._cache_store is None:
            path = self.results_cache_path()
            self._cache_store = ResultsStore.open(
                path,
                config_hash=path.name.rsplit("-", 1)[-1],
                settings=StoreSettings(
                    n_candidates=self.n_candidates,
                    seed=self.seed,
                    collision_free=self.collision_free,
                    trial=self._trial_overrides(),
                    source="graspbench inspector (Evaluate all)",
                ),
            )
        return self._cache_store

    def known_rows(self) -> Any:
        """The results rows the pages show: the store's with ``--store``, else the shared
        results cache's (every tab's and every earlier server's evaluations) and those of the
        background sources (:meth:`add_row_source`: the demo's results); None if none."""
        if self.store_path is not None:
            return self.store_rows
        with self._results_lock:
            if self._cache_rows is None:
                try:
                    rows = self._results_cache().read()
                except Exception as exc:  # a broken cache must not break the page
                    self.add_problem(f"results cache {self.results_cache_path()}: {exc}")
                    return None
                self._cache_rows = rows if len(rows) else None
            if self._known is None:
                self._known = _combined([self._cache_rows, *(f() for f in self._row_sources)])
            return self._known

    def add_row_source(
        self, rows: Callable[[], Any], *, ready: threading.Event | None = None
    ) -> None:
        """Also show the rows ``rows()`` returns (a results store written by a background run
        of the same experiment: the same candidates and settings); call :meth:`rows_changed`
        when they change; ``ready`` is set once the source holds all it will."""
        with self._results_lock:
            self._row_sources.append(rows)
            if ready is not None:
                self._sources_ready.append(ready)
            self._known = None

    def wait_for_row_sources(self, timeout_s: float) -> bool:
        """Wait until every row source is complete (True), or ``timeout_s`` passed."""
        end = time.monotonic() + timeout_s
        return all(ev.wait(max(0.0, end - time.monotonic())) for ev in list(self._sources_ready))

    def rows_changed(self) -> None:
        """A row source has new rows: every page is told (:meth:`on_rows_changed`)."""
        with self._results_lock:
            self._known = None
            self.rows_version += 1
            listeners = list(self._rows_listeners)
        for cb in listeners:
            try:
                cb()
            except Exception:  # a page that went away must not stop the others
                log.debug("rows listener failed", exc_info=True)

    def on_rows_changed(self, cb: Callable[[], None], *, remove: bool = False) -> None:
        """Call ``cb()`` whenever a row source has new rows (``remove``: no longer)."""
        with self._results_lock:
            if remove:
                if cb in self._rows_listeners:
                    self._rows_listeners.remove(cb)
            else:
                self._rows_listeners.append(cb)

    def rows_note(self) -> str:
        """What the row sources say of themselves (how far a background run is), or ''."""
        return self.background_note() if self.background_note is not None else ""

    def record_rows(self, rows: Any) -> None:
        """Keep an evaluation's rows in the shared results cache (not with ``--store``: the
        store is the truth and is only written by the runner). A task already cached is
        replaced (an evaluation task) or kept (a library task: the same trials)."""
        if self.store_path is not None or rows is None or not len(rows):
            return
        with self._results_lock:
            store = self._results_cache()
            for task_id, part in rows.groupby("task_id", sort=False, observed=True):
                kind = "skip" if str(task_id).startswith("library/") else "replace"
                store.write_task(str(task_id), part, if_exists=kind)
            self._cache_rows = None
            self._known = None
            self.rows_version += 1

    # ---- queries --------------------------------------------------------------------------
    def gripper_names(self) -> list[str]:
        """Every registry gripper, the experiment's first (the others are evaluated with the
        experiment's settings too); those whose model is missing are still listed (and fail
        when chosen, with the reason shown)."""
        first = list(self.experiment.grippers) if self.experiment is not None else []
        return list(dict.fromkeys([*first, *GRIPPER_NAMES]))

    def mesh_sources(self) -> list[str]:
        """``gt`` and the reconstruction methods found in ``--recon``."""
        return ["gt", *self.recon_dirs]

    @property
    def estimators(self) -> list[str]:
        """Estimator names (a results file's method name without its mesh suffix), in order."""
        return list(dict.fromkeys(src.estimator for src in self.sources.values()))

    def conditions(self, estimator: str) -> list[str]:
        """Conditions (PROTOCOL.md) available for ``estimator``, as ``planned->estimated``
        mesh sources: ``gt->gt``, ``gt->nerfacto`` (pose error only), ``nerfacto->nerfacto``."""
        out: list[str] = []
        allowed = set(self.experiment.conditions) if self.experiment is not None else None
        for src in self.sources.values():
            if src.estimator != estimator:
                continue
            if src.est_mesh == "gt":
                out.append("gt->gt")
            else:
                out.append(f"gt->{src.est_mesh}")
                if src.est_mesh in self.recon_dirs:
                    out.append(f"{src.est_mesh}->{src.est_mesh}")
        if allowed is not None:  # the experiment's conditions only
            out = [c for c in out if _page_condition(c) in allowed] or out
        return sorted(set(out), key=lambda c: (c != "gt->gt", c.split("->")[1], c)) or ["gt->gt"]

    def source(self, estimator: str, condition: str) -> EstimatorSource | None:
        """The results file of ``estimator`` whose poses were estimated against ``condition``'s
        mesh (the part after ``->``)."""
        est_mesh = condition.partition("->")[2] or "gt"
        for src in self.sources.values():
            if src.estimator == estimator and src.est_mesh == est_mesh:
                return src
        return None

    def image_instances(self, scene_id: int, im_id: int) -> list[Instance]:
        assert self.dataset is not None
        ds = self.dataset
        return self._cache.get(
            ("instances", scene_id, im_id), lambda: ds.image_instances(scene_id, im_id)
        )

    def estimate_for(self, source: str, instance: Instance) -> Estimate | None:
        """The estimate of results file ``source`` matched to ``instance`` (BOP duplicate
        resolution, then nearest translation)."""
        src = self.sources.get(source)
        if src is None:
            return None
        key = (instance.scene_id, instance.im_id)

        def compute() -> dict[int, Estimate | None]:
            insts = self.image_instances(*key)
            matches = match_estimates(insts, src.by_image.get(key, []))
            return {m.instance.inst: m.estimate for m in matches}

        return self._cache.get(("match", source, key), compute).get(instance.inst)

    def gt_mesh(self, obj_id: int) -> trimesh.Trimesh:
        """Full-resolution GT model in metres (physics)."""
        assert self.dataset is not None
        return self.dataset.mesh(obj_id)

    def mesh(self, source: str, obj_id: int) -> trimesh.Trimesh:
        """Full-resolution mesh of ``obj_id`` from ``source`` (``gt`` or a reconstruction)."""
        if source == "gt":
            return self.gt_mesh(obj_id)
        return self._cache.get(("recon", source, obj_id), lambda: self._load_recon(source, obj_id))

    def _load_recon(self, source: str, obj_id: int) -> trimesh.Trimesh:
        assert self.dataset is not None
        folder = self.recon_dirs.get(source)
        if folder is None:
            raise FileNotFoundError(f"reconstruction {source!r}: not in --recon")
        p = find_model_file(folder, obj_id)
        if p is not None:
            return load_object_mesh(p, expected_diameter_mm=self.dataset.info(obj_id).diameter_mm)
        raise FileNotFoundError(f"{folder}: no reconstruction obj_{obj_id:06d}.ply or .obj")

    def display_mesh(self, source: str, obj_id: int) -> trimesh.Trimesh:
        """Decimated display copy of :meth:`mesh` (at most ~:data:`DISPLAY_MAX_FACES` faces)."""
        return self._cache.get(
            ("display", source, obj_id), lambda: decimate_for_display(self.mesh(source, obj_id))
        )

    def error_context(self, obj_id: int) -> ModelErrorContext:
        assert self.dataset is not None
        ds = self.dataset
        return self._cache.get(
            ("errctx", obj_id), lambda: ModelErrorContext(ds.model_points(obj_id), ds.info(obj_id))
        )

    def pose_errors(self, instance: Instance, T_c2o_est: np.ndarray) -> PoseErrors:
        """BOP pose errors of ``T_c2o_est`` against the instance's GT (mm, deg, px)."""
        return compute_pose_errors(
            T_c2o_est, instance.T_c2o_gt, instance.K, self.error_context(instance.obj_id)
        )

    def trial_settings(self, obj_id: int | None = None, *, full_lift: bool = False) -> Any:
        """The ``TrialSettings`` of live trials on object ``obj_id``: the store's ``[trial]``
        overrides when a store is loaded (so a re-run is the stored trial; its
        ``object_mass`` resolved for the object), else the defaults. ``full_lift`` runs the
        whole lift and hold instead of ending at rest a millimetre or two into the lift (the
        fast protocol's early end, which the batch runner uses), for replays that show it."""
        settings = self.settings
        unknown = settings.unknown_trial_keys()
        if unknown:
            log.warning("store trial settings not known to this version: %s", unknown)
        return settings.trial_settings(obj_id, **({"early_lift_end": False} if full_lift else {}))

    def _trial_overrides(self) -> dict[str, Any]:
        """The ``[trial]`` overrides in force (``object_mass`` unresolved): the store's, else
        the experiment's, else none."""
        return dict(self.settings.trial)

    def gripper(self, name: str) -> GripperSpec:
        """The resolved gripper spec (cached). Raises FileNotFoundError/ValueError when missing."""
        return self._cache.get(
            ("gripper", name), lambda: get_gripper(name, grippers_dir=self.grippers_dir)
        )

    def grasps(self, mesh_source: str, gripper: str, obj_id: int) -> GraspSet:
        """Grasp candidates of ``gripper`` sampled on ``mesh_source``'s mesh of ``obj_id``.

        Seeded (:attr:`seed`) and cached, so ``grasp_id`` is stable for the server's lifetime.
        With a store: the runner's cached candidate set (``<store>/grasps/...npz``) or the
        store's sampling settings, so ``grasp_id`` means what it means in the store rows.
        """

        def compute() -> GraspSet:
            from graspbench_core.protocol import candidate_seed
            from graspbench_core.sampling import sample_antipodal_grasps

            if self.store_path is not None:  # the runner's own candidate set: same grasp_id
                cached = store_candidates_path(self.store_path, mesh_source, gripper, obj_id)
                if cached.is_file():
                    grasps = GraspSet.load(cached)
                    why = reuse_problem(
                        grasps, self.gripper(gripper), collision_free=self.collision_free
                    )
                    if not why:
                        return grasps
                    self.add_problem(
                        f"{cached}: {why}; candidates are sampled anew, so their ids do not "
                        "match the store's rows"
                    )
            n, seed = self.sampling()
            return sample_antipodal_grasps(
                self.mesh(mesh_source, obj_id),
                self.gripper(gripper),
                n_candidates=n,
                # the runner's per-set seed: the same candidates, so the same grasp ids
                seed=candidate_seed(seed, mesh_source, gripper, obj_id),
                mesh_source=f"{mesh_source}:obj_{obj_id:06d}",
                collision_free=self.collision_free,
            )

        return self._cache.get(("grasps", mesh_source, gripper, obj_id), compute)

    @property
    def collision_free(self) -> bool:
        """Whether candidates are collision-filtered: the store's ``[sampling]`` choice, else the
        experiment's, else False (the paper's candidates)."""
        return self.settings.collision_free

    def sampling(self) -> tuple[int, int]:
        """``(n_candidates, seed)`` of the candidate sets: the store's when it has them, else
        the experiment's, else the flags'."""
        return self.settings.n_candidates, self.settings.seed

    def cached(self, key: Hashable, compute: Callable[[], T]) -> T:
        """Cache an arbitrary per-server value (e.g. gripper display geometry)."""
        return self._cache.get(key, compute)

    def summary(self) -> str:
        """One markdown line describing what was loaded."""
        n_est = sum(s.n_rows for s in self.sources.values())
        return (
            f"**{self.dataset_root.name}**: {len(self.images)} images, "
            f"{len(self.estimators)} estimators ({len(self.sources)} results files, "
            f"{n_est} estimates), "
            f"{len(self.recon_dirs)} reconstructions"
            + (", store loaded" if self.store_rows is not None else "")
            + (f", experiment {self.experiment.path.name}" if self.experiment is not None else "")
        )


_ROW_KEY = ["task_id", "stage", "grasp_id"]


def _combined(frames: Sequence[Any]) -> Any:
    """The rows of ``frames`` (None ones left out) as one frame, one row per (task, stage,
    grasp): the same experiment's rows from two stores are the same rows; None if none."""
    import pandas as pd

    parts = [f for f in frames if f is not None and len(f)]
    if not parts:
        return None
    if len(parts) == 1:
        return parts[0]
    cols = list(dict.fromkeys(c for p in parts for c in p.columns))
    df = pd.concat(
        [p.astype({c: str for c in p.select_dtypes("category").columns}) for p in parts],
        ignore_index=True,
    )
    return df.drop_duplicates(_ROW_KEY, keep="first").reset_index(drop=True)[cols]


def _page_condition(condition: str) -> str:
    """The protocol's condition of a page condition (``planned->estimated`` mesh sources)."""
    plan, _, est = condition.partition("->")
    return condition_of(plan or "gt", est or "gt")


_SAFE = re.compile(r"[^A-Za-z0-9_.-]+")


def safe_name(text: str) -> str:
    """``text`` usable in a file name or scene-node name."""
    return _SAFE.sub("_", text).strip("_") or "x"


class WorstCases:
    """Instances of an estimator, worst first (largest ``te``), computed in the background."""

    def __init__(self, data: InspectorData) -> None:
        self._data = data
        self._lists: dict[str, list[tuple[str, tuple[int, int, int]]]] = {}
        self._running: set[str] = set()
        self._lock = threading.Lock()

    def get(
        self, estimator: str, *, on_ready: Callable[[], None] | None = None
    ) -> list[tuple[str, tuple[int, int, int]]] | None:
        """``[(label, (scene_id, im_id, inst))]`` worst first, or None while computing.

        ``estimator`` is a results file's method name (:attr:`InspectorData.sources`)."""
        if estimator not in self._data.sources:
            return []
        with self._lock:
            if estimator in self._lists:
                return self._lists[estimator]
            if estimator in self._running:
                return None
            self._running.add(estimator)

        def body() -> None:
            out = []
            for sid, im in self._data.images:
                try:
                    insts = self._data.image_instances(sid, im)
                except (FileNotFoundError, ValueError):
                    continue
                for inst in insts:
                    est = self._data.estimate_for(estimator, inst)
                    if est is None:
                        out.append((float("inf"), inst, "missed"))
                        continue
                    te_mm = te(1e3 * est.T_c2o[:3, 3], 1e3 * inst.T_c2o_gt[:3, 3])
                    out.append((te_mm, inst, f"te {te_mm:.0f} mm"))
            out.sort(key=lambda x: -x[0])
            labels = [
                (
                    f"scene {i.scene_id} im {i.im_id} #{i.inst} obj {i.obj_id}: {txt}",
                    (i.scene_id, i.im_id, i.inst),
                )
                for _, i, txt in out[:30]
            ]
            with self._lock:
                self._lists[estimator] = labels
                self._running.discard(estimator)
            if on_ready is not None:
                on_ready()

        threading.Thread(target=body, name="worst-cases", daemon=True).start()
        return None
