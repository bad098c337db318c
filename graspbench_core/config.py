"""The experiment config: one TOML file that says what to run, checked before any work starts.

Layout (paths are relative to the config file's folder; ``[mesh_sources]`` folders may also be
given relative to the dataset root, which is tried second)::

    objects = [1, 5, 12]                     # BOP object ids
    grippers = ["franka", "robotiq_2f_85"]   # graspbench_core.grippers.GRIPPER_NAMES
    gripper_assets = "grippers"              # optional: <folder>/<gripper>/model.urdf

    [dataset]
    root = "."                               # BOP dataset folder
    split = "test"                           # <root>/<split>/<scene_id>/scene_gt.json ...

    [mesh_sources]                           # meshes grasps are planned on; gt is required
    gt = "models"                            # holds obj_0000NN.ply and models_info.json
    instant_ngp = "recon/instant_ngp"        # a reconstruction method -> its folder

    [published_assets]                       # optional: the paper's release, read in its layout
    root = "assets/ycbv"                     # <Method>/meshes/*.obj (m), pose_estimates/*.csv

    [[estimators]]                           # one table per pose estimator
    name = "gdrnpp"
    mesh = "gt"                              # the mesh source it estimated poses against
    results = "results/gdrnpp_ycbv-test.csv" # BOP results CSV

    conditions = ["gt->gt", "gt->recon"]     # may also be a top-level key; [] = libraries only

    [sampling]
    n_candidates = 5000
    seed = 0
    collision_free = false                   # true: drop candidates whose palm / fingers are
                                             # inside the object (the paper keeps them)

    [evaluation]
    gripper = "all"                          # or "best": each object with its best gripper
    missing = "fail"                         # an instance the estimator missed: S_est 0
                                             # ("fail", the paper) or no rows ("skip")

    [trial]                                  # optional overrides of the trial settings
    solver_iterations = 50
    object_mass = 0.2                        # kg, or "ycb": each object's measured mass

    [output]
    store = "results_store"

``objects``, ``grippers`` and ``conditions`` may be top-level keys (before the first table) or
keys of ``[dataset]``. Every problem is reported as ``file:line: key: what is wrong`` through
:class:`ConfigError` (a ``ValueError``); unknown keys are refused so typos do not pass silently.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10 (pyproject: tomli there)
    # tomli is installed only on Python 3.10, so a 3.11+ venv cannot resolve it
    import tomli as tomllib  # pyright: ignore[reportMissingImports]

from .bop.dataset import find_model_file
from .grippers import GRIPPER_NAMES
from .meshes import MESH_SUFFIXES
from .object_masses import resolve_object_mass_kg
from .store_settings import StoreSettings, TrialValue
from .vocabulary import CONDITIONS, planned_on

__all__ = [
    "ConfigError",
    "EstimatorSpec",
    "Evaluation",
    "ExperimentConfig",
    "MeshSource",
    "config_hash",
    "load_config",
]

log = logging.getLogger(__name__)

_RESULTS_HEADER = ("scene_id", "im_id", "obj_id", "score", "R", "t", "time")
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")
_CONFIG_HASH_VERSION = 2
MAX_CANDIDATES = 1_000_000
"""Most candidates a library task may ask for (each is a trial; 10^6 is days of work)."""
MAX_INT32 = 2**31 - 1
"""Largest integer ``[trial]`` setting (PyBullet takes C ints)."""
MAX_INT64 = 2**63 - 1
"""Largest integer a config value may hold (stored as int64 in candidate files and rows)."""


class ConfigError(ValueError):
    """A problem in an experiment config, located by file, line and key."""

    def __init__(self, path: Path, key: str, message: str, line: int | None = None) -> None:
        where = f"{path}:{line}" if line else str(path)
        super().__init__(f"{where}: {key}: {message}")
        self.path = path
        self.key = key
        self.line = line


@dataclass(frozen=True)
class MeshSource:
    """A set of object meshes grasps can be planned on."""

    name: str
    """``"gt"`` or a reconstruction method name."""
    folder: Path
    """Absolute folder holding ``obj_{id:06d}.<ext>`` meshes."""


@dataclass(frozen=True)
class EstimatorSpec:
    """A pose estimator's results."""

    name: str
    mesh: str
    """Name of the mesh source it estimated poses against (``"gt"`` or a reconstruction)."""
    results: Path
    """Absolute path of its BOP results CSV."""


@dataclass(frozen=True)
class Evaluation:
    """One (condition, estimator) pair of the experiment, with the meshes it involves."""

    condition: str
    estimator: str
    planned_on: str
    """Mesh source whose grasp library is executed (``"gt"`` unless ``recon->recon``)."""
    est_mesh: str
    """Mesh source the estimator used."""


@dataclass(frozen=True)
class ExperimentConfig:
    """A validated experiment config (see the module docstring for the TOML layout)."""

    path: Path
    """The config file (absolute)."""
    dataset_root: Path
    split: str
    objects: tuple[int, ...]
    grippers: tuple[str, ...]
    gripper_assets: Path | None
    """Gripper asset folder holding every configured gripper (``<folder>/<gripper>/model.urdf``),
    None for the default lookup (``$GRASPBENCH_GRIPPERS``, else the embedded default models)."""
    mesh_sources: tuple[MeshSource, ...]
    """``gt`` first, then the reconstructions in file order."""
    estimators: tuple[EstimatorSpec, ...]
    conditions: tuple[str, ...]
    n_candidates: int
    seed: int
    trial_overrides: tuple[tuple[str, TrialValue], ...]
    """``(setting name, value)`` pairs, sorted by name (``object_mass`` is not among them: it is
    resolved per object, :meth:`object_mass_kg`)."""
    store: Path
    """The output results store folder (absolute)."""
    collision_free: bool = False
    """Sampler: drop candidates whose palm or fingers are inside the object (the paper keeps
    them, and they end as ``collision``)."""
    missing: Literal["fail", "skip"] = "fail"
    """An instance without an estimate: ``fail`` (S_est 0, its est rows say ``missed``) or
    ``skip`` (no rows)."""
    object_mass: float | str | None = None
    """``[trial] object_mass``: kg for every object, ``"ycb"`` for each object's measured mass,
    None for the trial's default (``TrialSettings.object_mass_kg``)."""
    evaluation_gripper: Literal["all", "best"] = "all"
    """``[evaluation] gripper``: evaluate every object with every gripper (``all``), or with the
    gripper that ranks first on the object's library (``best``: highest ``S_gen``, ties broken
    by the order of ``grippers``; the published code's ``--gripper auto``)."""

    def object_mass_kg(self, obj_id: int) -> float | None:
        """The physical mass of object ``obj_id`` in this experiment (None: the trial default)."""
        if self.object_mass is None:
            return None
        return resolve_object_mass_kg(self.object_mass, obj_id)

    def task_trial_overrides(self, obj_id: int) -> tuple[tuple[str, TrialValue], ...]:
        """The trial overrides of a task on object ``obj_id`` (its mass included)."""
        mass = self.object_mass_kg(obj_id)
        if mass is None:
            return self.trial_overrides
        return tuple(sorted({**dict(self.trial_overrides), "object_mass_kg": mass}.items()))

    @property
    def split_dir(self) -> Path:
        """``<dataset_root>/<split>``."""
        return self.dataset_root / self.split

    def mesh_source(self, name: str) -> MeshSource:
        """The mesh source called ``name`` (``KeyError`` listing the known names otherwise)."""
        for ms in self.mesh_sources:
            if ms.name == name:
                return ms
        raise KeyError(
            f"unknown mesh source {name!r}; known: {[m.name for m in self.mesh_sources]}"
        )

    def mesh_path(self, mesh_source: str, obj_id: int) -> Path:
        """The mesh file of object ``obj_id`` in ``mesh_source`` (checked to exist at load)."""
        found = _find_mesh(self.mesh_source(mesh_source).folder, obj_id)
        if found is None:
            raise FileNotFoundError(f"mesh source {mesh_source!r}: no mesh for object {obj_id}")
        return found

    def trial_settings(self) -> dict[str, TrialValue]:
        """The trial setting overrides as a dict."""
        return dict(self.trial_overrides)

    def evaluations(self) -> tuple[Evaluation, ...]:
        """Every (condition, estimator) pair to evaluate: ``gt->gt`` pairs each condition with
        the estimators whose mesh is ``gt``, the other two with those using a reconstruction."""
        out = []
        for condition in self.conditions:
            for est in self.estimators:
                if (condition == "gt->gt") != (est.mesh == "gt"):
                    continue
                out.append(
                    Evaluation(condition, est.name, planned_on(condition, est.mesh), est.mesh)
                )
        return tuple(out)

    def store_settings(self) -> StoreSettings:
        """The settings :func:`config_hash` covers (saved in the store's ``store.json``)."""
        return StoreSettings(
            n_candidates=self.n_candidates,
            seed=self.seed,
            collision_free=self.collision_free,
            trial={
                **dict(self.trial_overrides),
                **({} if self.object_mass is None else {"object_mass": self.object_mass}),
            },
            hash_version=_CONFIG_HASH_VERSION,
        )

    def results_changing_settings(self) -> dict[str, Any]:
        """:meth:`store_settings` as JSON-ready data (what the store saves and the hash covers)."""
        return self.store_settings().to_json()


def config_hash(cfg: ExperimentConfig) -> str:
    """Hash of the parts of ``cfg`` that change the results of a task already in a store.

    Covers the sampling (number of candidates, seed) and the trial overrides. Not covered: the
    objects, grippers, mesh sources, estimators and conditions (changing them adds or leaves out
    tasks, it does not change finished ones) and file locations (moving a dataset is harmless).
    Per-row ``settings_hash`` values (written by the trial) record the full trial settings.
    """
    blob = json.dumps(cfg.results_changing_settings(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()[:16]


# -- loading ---------------------------------------------------------------------------------


def _line_index(text: str) -> dict[str, int]:
    """Best-effort map from dotted key (``estimators[1].results``) to its 1-based line."""
    index: dict[str, int] = {}
    table = ""
    arrays: dict[str, int] = {}
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip() if not raw.strip().startswith('"') else raw.strip()
        if not line:
            continue
        m = re.match(r"^\[\[\s*([^\]]+?)\s*\]\]$", line)
        if m:
            name = m.group(1).strip('"')
            arrays[name] = arrays.get(name, -1) + 1
            table = f"{name}[{arrays[name]}]"
            index.setdefault(table, lineno)
            continue
        m = re.match(r"^\[\s*([^\]]+?)\s*\]$", line)
        if m:
            table = m.group(1).strip('"')
            index.setdefault(table, lineno)
            continue
        m = re.match(r'^("?)([A-Za-z0-9_.\-]+)\1\s*=', line)
        if m:
            key = f"{table}.{m.group(2)}" if table else m.group(2)
            index.setdefault(key, lineno)
    return index


class _Loader:
    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.base = path.parent
        self.lines = _line_index(text)

    def error(self, key: str, message: str) -> ConfigError:
        line = self.lines.get(key)
        if line is None and "." in key:
            line = self.lines.get(key.rsplit(".", 1)[0])
        return ConfigError(self.path, key, message, line)

    def table(self, data: Mapping[str, Any], key: str, *, required: bool = True) -> dict[str, Any]:
        value = data.get(key.rsplit(".", 1)[-1])
        if value is None:
            if required:
                raise self.error(key, "missing table")
            return {}
        if not isinstance(value, dict):
            raise self.error(key, f"expected a table, got {type(value).__name__}")
        return value

    def check_keys(self, data: Mapping[str, Any], key: str, allowed: tuple[str, ...]) -> None:
        for k in data:
            if k not in allowed:
                full = f"{key}.{k}" if key else k
                raise self.error(full, f"unknown key; expected one of {', '.join(allowed)}")

    def string(self, data: Mapping[str, Any], key: str, *, default: str | None = None) -> str:
        value = data.get(key.rsplit(".", 1)[-1], default)
        if value is None:
            raise self.error(key, "missing (expected a string)")
        if not isinstance(value, str) or not value:
            raise self.error(key, f"expected a non-empty string, got {value!r}")
        return value

    def integer(
        self,
        data: Mapping[str, Any],
        key: str,
        *,
        default: int | None,
        minimum: int,
        maximum: int = MAX_INT64,
    ) -> int:
        value = data.get(key.rsplit(".", 1)[-1], default)
        if value is None:
            raise self.error(key, "missing (expected an integer)")
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"expected an integer, got {value!r}")
        if value < minimum:
            raise self.error(key, f"expected an integer >= {minimum}, got {value}")
        if value > maximum:
            raise self.error(key, f"expected an integer <= {maximum:,}, got {value:,}")
        return value

    def resolve(self, value: str) -> Path:
        p = Path(value).expanduser()
        return (p if p.is_absolute() else self.base / p).resolve()

    def existing_dir(self, value: str, key: str, what: str) -> Path:
        p = self.resolve(value)
        if not p.is_dir():
            raise self.error(key, f"{what} {p} does not exist or is not a folder")
        return p


def _find_mesh(folder: Path, obj_id: int) -> Path | None:
    return find_model_file(folder, obj_id, suffixes=MESH_SUFFIXES)


def _known_trial_settings() -> dict[str, object] | None:
    """Field name -> default of :class:`~graspbench_core.trial_settings.TrialSettings` (imported
    here, not at the top: it brings in PyBullet), or None when it cannot be imported."""
    try:
        from .trial_settings import TrialSettings
    except Exception as exc:  # a broken physics install must not hide config errors
        log.debug("trial settings not checked: %s", exc)
        return None
    return {f.name: f.default for f in dataclasses.fields(TrialSettings)}


def _coerce_trial_value(
    value: TrialValue, default: TrialValue, ld: _Loader, key: str
) -> TrialValue:
    """``value`` as the type of the setting's default (an int is accepted for a float)."""
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
        if ok and not 0 <= value <= MAX_INT32:  # type: ignore[operator]
            raise ld.error(key, f"expected an integer in 0 .. {MAX_INT32:,}, got {value:,}")
    elif isinstance(default, float):
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        value = float(value) if ok else value
    else:
        ok = isinstance(value, str)
    if not ok:
        raise ld.error(
            key, f"expected a {type(default).__name__} (default {default!r}), got {value!r}"
        )
    return value


_TOP = (
    "objects",
    "grippers",
    "gripper_assets",
    "conditions",
    "dataset",
    "mesh_sources",
    "published_assets",
    "estimators",
    "sampling",
    "evaluation",
    "trial",
    "output",
)
_DATASET = ("root", "split", "objects", "grippers", "conditions")


def load_config(path: str | Path) -> ExperimentConfig:
    """Read and validate the experiment config at ``path``.

    Checks every named file and folder exists (dataset split, mesh of every object in every mesh
    source, ``models_info.json`` of the GT meshes, estimator results CSVs and their header), that
    grippers and conditions are known and that every condition has an estimator it applies to.
    Raises :class:`ConfigError` naming file, line and key, or ``FileNotFoundError`` when the
    config file itself is missing.
    """
    path = Path(path).expanduser().resolve()
    if not path.is_file():
        raise FileNotFoundError(f"experiment config {path} does not exist")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        line = path.read_bytes()[: exc.start].count(b"\n") + 1
        raise ConfigError(
            path, "(encoding)", f"not UTF-8 text (byte {exc.start}: {exc.reason})", line
        ) from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(path, "(syntax)", f"not valid TOML: {exc}") from exc
    ld = _Loader(path, text)
    ld.check_keys(data, "", _TOP)

    dataset = ld.table(data, "dataset")
    ld.check_keys(dataset, "dataset", _DATASET)
    root = ld.existing_dir(ld.string(dataset, "dataset.root"), "dataset.root", "dataset root")
    split = ld.string(dataset, "dataset.split")
    if not (root / split).is_dir():
        raise ld.error("dataset.split", f"split folder {root / split} does not exist")

    def top_or_dataset(key: str) -> tuple[Any, str]:
        if key in data and key in dataset:
            raise ld.error(f"dataset.{key}", "given both at top level and in [dataset]; keep one")
        if key in dataset:
            return dataset[key], f"dataset.{key}"
        if key in data:
            return data[key], key
        raise ld.error(key, "missing (a top-level key or a key of [dataset])")

    raw_objects, okey = top_or_dataset("objects")
    if not isinstance(raw_objects, list) or not raw_objects:
        raise ld.error(okey, f"expected a non-empty list of object ids, got {raw_objects!r}")
    for v in raw_objects:
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ld.error(okey, f"expected object ids (integers >= 1), got {v!r}")
    if len(set(raw_objects)) != len(raw_objects):
        dup = sorted({v for v in raw_objects if raw_objects.count(v) > 1})
        raise ld.error(okey, f"object ids listed twice: {dup}")
    objects = tuple(int(v) for v in raw_objects)

    raw_grippers, gkey = top_or_dataset("grippers")
    every_best = raw_grippers == "best"  # libraries for all nine, evaluations with the best
    if every_best:
        raw_grippers = list(GRIPPER_NAMES)
    if not isinstance(raw_grippers, list) or not raw_grippers:
        raise ld.error(
            gkey, f'expected a non-empty list of gripper names or "best", got {raw_grippers!r}'
        )
    for g in raw_grippers:
        if g not in GRIPPER_NAMES:
            raise ld.error(
                gkey, f"unknown gripper {g!r}; known grippers: {', '.join(GRIPPER_NAMES)}"
            )
    if len(set(raw_grippers)) != len(raw_grippers):
        raise ld.error(gkey, "a gripper is listed twice")
    grippers = tuple(raw_grippers)

    gripper_assets = None
    if "gripper_assets" in data:
        gripper_assets = ld.existing_dir(
            ld.string(data, "gripper_assets"), "gripper_assets", "gripper asset folder"
        )
        missing = [g for g in grippers if not (gripper_assets / g / "model.urdf").is_file()]
        if missing:
            # get_gripper(name, grippers_dir=...) has no fallback: say so before any work
            raise ld.error(
                "gripper_assets",
                f"gripper asset folder {gripper_assets} has no model for "
                f"{', '.join(missing)} (expected "
                f"{', '.join(str(gripper_assets / g / 'model.urdf') for g in missing)}); add "
                "the model folders, or drop gripper_assets to use the embedded default models "
                "for every gripper",
            )

    sources = ld.table(data, "mesh_sources")
    if "gt" not in sources:
        raise ld.error("mesh_sources", "missing the gt entry (the dataset's object models)")
    mesh_sources = []
    for name in ["gt", *[k for k in sources if k != "gt"]]:
        key = f"mesh_sources.{name}"
        if not _NAME_RE.match(name):
            raise ld.error(key, "mesh source names may use letters, digits, _ . + - only")
        value = ld.string(sources, key)
        candidates = [ld.resolve(value)]
        if not Path(value).is_absolute():
            candidates.append((root / value).resolve())
        folder = next((c for c in candidates if c.is_dir()), None)
        if folder is None:
            tried = " or ".join(str(c) for c in dict.fromkeys(candidates))
            raise ld.error(key, f"mesh folder not found (tried {tried})")
        missing = [o for o in objects if _find_mesh(folder, o) is None]
        if missing:
            raise ld.error(
                key,
                f"{folder} has no mesh for object(s) {missing} (expected obj_{missing[0]:06d}"
                f"{{{','.join(MESH_SUFFIXES)}}})",
            )
        if name == "gt" and not (folder / "models_info.json").is_file():
            raise ld.error(key, f"{folder} has no models_info.json (diameters, symmetries)")
        mesh_sources.append(MeshSource(name=name, folder=folder))
    published = _published_assets(data, ld, objects, [m.name for m in mesh_sources])
    mesh_sources += [MeshSource(name=n, folder=f) for n, f in published[0]]
    source_names = [m.name for m in mesh_sources]

    raw_est = data.get("estimators", [])
    if not isinstance(raw_est, list) or not all(isinstance(e, dict) for e in raw_est):
        raise ld.error("estimators", "expected [[estimators]] tables")
    estimators = []
    for i, est in enumerate(raw_est):
        key = f"estimators[{i}]"
        ld.check_keys(est, key, ("name", "mesh", "results"))
        name = ld.string(est, f"{key}.name")
        if not _NAME_RE.match(name):
            raise ld.error(f"{key}.name", f"{name!r}: use letters, digits, _ . + - only")
        if name in [e.name for e in estimators]:
            raise ld.error(f"{key}.name", f"estimator {name!r} is listed twice")
        mesh = ld.string(est, f"{key}.mesh")
        if mesh not in source_names:
            raise ld.error(f"{key}.mesh", f"{mesh!r} is not a mesh source; known: {source_names}")
        results = ld.resolve(ld.string(est, f"{key}.results"))
        if not results.is_file():
            raise ld.error(f"{key}.results", f"results file {results} does not exist")
        _check_results_header(results, ld, f"{key}.results")
        estimators.append(EstimatorSpec(name=name, mesh=mesh, results=results))
    for est in published[1]:
        if est.name in [e.name for e in estimators]:
            raise ld.error(
                "published_assets",
                f"estimator {est.name!r} ({est.results}) is also in [[estimators]]",
            )
        _check_results_header(est.results, ld, "published_assets")
        estimators.append(est)

    raw_cond, ckey = top_or_dataset("conditions")
    if not isinstance(raw_cond, list):  # [] = build the grasp libraries only (S_gen)
        raise ld.error(ckey, f"expected a list of conditions, got {raw_cond!r}")
    for c in raw_cond:
        if c not in CONDITIONS:
            raise ld.error(ckey, f"unknown condition {c!r}; expected some of {list(CONDITIONS)}")
    if len(set(raw_cond)) != len(raw_cond):
        raise ld.error(ckey, "a condition is listed twice")
    conditions = tuple(raw_cond)
    for c in conditions:
        gt_mesh = c == "gt->gt"
        if not any((e.mesh == "gt") == gt_mesh for e in estimators):
            need = "mesh = 'gt'" if gt_mesh else "a reconstruction mesh"
            raise ld.error(ckey, f"condition {c!r} needs an estimator with {need}; none is given")

    sampling = ld.table(data, "sampling", required=False)
    ld.check_keys(sampling, "sampling", ("n_candidates", "seed", "collision_free"))
    n_candidates = ld.integer(
        sampling, "sampling.n_candidates", default=5000, minimum=1, maximum=MAX_CANDIDATES
    )
    seed = ld.integer(sampling, "sampling.seed", default=0, minimum=0)
    collision_free = sampling.get("collision_free", False)
    if not isinstance(collision_free, bool):
        raise ld.error("sampling.collision_free", f"expected true or false, got {collision_free!r}")

    evaluation = ld.table(data, "evaluation", required=False)
    ld.check_keys(evaluation, "evaluation", ("missing", "gripper"))
    evaluation_gripper = evaluation.get("gripper", "best" if every_best else "all")
    if evaluation_gripper not in ("all", "best"):
        raise ld.error(
            "evaluation.gripper",
            "expected 'all' (every object with every gripper) or 'best' (each object with the "
            f"gripper that ranks first on its library), got {evaluation_gripper!r}",
        )
    if every_best and evaluation_gripper != "best":
        raise ld.error("evaluation.gripper", 'grippers = "best" evaluates with the best gripper')
    missing = evaluation.get("missing", "fail")
    if missing not in ("fail", "skip"):
        raise ld.error(
            "evaluation.missing",
            f"expected 'fail' (a missed instance has S_est 0) or 'skip' (left out), got "
            f"{missing!r}",
        )

    trial = dict(ld.table(data, "trial", required=False))
    object_mass: float | str | None = None
    if "object_mass" in trial:
        if "object_mass_kg" in trial:
            raise ld.error("trial.object_mass", "given with object_mass_kg; keep one")
        object_mass = trial.pop("object_mass")
        try:
            for obj_id in objects:
                resolve_object_mass_kg(object_mass, obj_id)  # type: ignore[arg-type]
        except ValueError as exc:
            raise ld.error("trial.object_mass", str(exc)) from exc
        if not isinstance(object_mass, str):
            object_mass = float(object_mass)  # type: ignore[arg-type]
    known = _known_trial_settings()
    overrides = []
    for k, v in sorted(trial.items()):
        if known is not None and k not in known:
            raise ld.error(
                f"trial.{k}", f"unknown trial setting; known: {', '.join(sorted(known))}"
            )
        if not isinstance(v, bool | int | float | str):
            raise ld.error(f"trial.{k}", f"expected a number, boolean or string, got {v!r}")
        default = known.get(k) if known is not None else None
        if isinstance(default, bool | int | float | str):
            v = _coerce_trial_value(v, default, ld, f"trial.{k}")
        overrides.append((k, v))
    _check_trial_settings(overrides, ld)

    output = ld.table(data, "output")
    ld.check_keys(output, "output", ("store",))
    store = ld.resolve(ld.string(output, "output.store"))
    if store.exists() and not store.is_dir():
        raise ld.error("output.store", f"{store} exists and is not a folder")

    return ExperimentConfig(
        path=path,
        dataset_root=root,
        split=split,
        objects=objects,
        grippers=grippers,
        gripper_assets=gripper_assets,
        mesh_sources=tuple(mesh_sources),
        estimators=tuple(estimators),
        conditions=conditions,
        n_candidates=n_candidates,
        seed=seed,
        trial_overrides=tuple(overrides),
        store=store,
        collision_free=collision_free,
        missing=missing,
        object_mass=object_mass,
        evaluation_gripper=evaluation_gripper,
    )


def _published_assets(
    data: Mapping[str, Any], ld: _Loader, objects: tuple[int, ...], taken: list[str]
) -> tuple[list[tuple[str, Path]], list[EstimatorSpec]]:
    """``[published_assets]``: the release's reconstruction methods as (name, mm folder) mesh
    sources and its CSVs as estimators (:mod:`graspbench_core.published_assets`)."""
    if "published_assets" not in data:
        return [], []
    from .published_assets import millimetre_meshes, read_published_assets

    table = ld.table(data, "published_assets")
    ld.check_keys(table, "published_assets", ("root", "methods", "estimators"))
    root = ld.resolve(ld.string(table, "published_assets.root"))
    lists: dict[str, list[str] | None] = {}
    for key in ("methods", "estimators"):
        v = table.get(key)
        if v is not None and (not isinstance(v, list) or not all(isinstance(x, str) for x in v)):
            raise ld.error(f"published_assets.{key}", f"expected a list of names, got {v!r}")
        lists[key] = v
    try:
        assets = read_published_assets(
            root, objects, methods=lists["methods"], estimators=lists["estimators"]
        )
    except ValueError as exc:
        raise ld.error("published_assets.root", str(exc)) from exc
    sources = []
    for method, folder in assets.methods.items():
        if method in taken:
            raise ld.error("published_assets", f"method {method!r} is also a key of [mesh_sources]")
        if not _NAME_RE.match(method):
            raise ld.error(
                "published_assets", f"{folder}: method names may use letters, digits, _ + -"
            )
        try:
            sources.append((method, millimetre_meshes(method, folder, objects)))
        except ValueError as exc:  # a mesh that cannot be read or simulated
            raise ld.error("published_assets.root", str(exc)) from exc
    ests = [EstimatorSpec(name=e.name, mesh=e.mesh, results=e.results) for e in assets.estimators]
    return sources, ests


def _check_results_header(results: Path, ld: _Loader, key: str) -> None:
    with open(results, encoding="utf-8", errors="replace") as fh:
        header = tuple(c.strip() for c in fh.readline().strip().split(","))
    if header[: len(_RESULTS_HEADER)] != _RESULTS_HEADER:
        raise ld.error(
            key,
            f"{results}:1: header {','.join(header)!r} is not a BOP results CSV header "
            f"({','.join(_RESULTS_HEADER)})",
        )


def _check_trial_settings(overrides: list[tuple[str, TrialValue]], ld: _Loader) -> None:
    """Build the trial settings once, so a bad value fails here naming its key, not in a task."""
    try:
        from .trial_settings import trial_settings_from
    except Exception as exc:  # a broken trial module must not hide config errors
        log.debug("trial settings not checked: %s", exc)
        return
    # the file's values, of any type: TrialSettings checks each one, naming its field
    kwargs: dict[str, Any] = dict(overrides)
    try:
        trial_settings_from(kwargs)
    except ValueError as exc:
        msg = str(exc)
        field = msg.split(":", 1)[0].removeprefix("TrialSettings.")
        key = f"trial.{field}" if field in dict(overrides) else "trial"
        raise ld.error(key, msg.split(":", 1)[-1].strip()) from exc
