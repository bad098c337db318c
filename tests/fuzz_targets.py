"""Every reader a user can feed, as fuzz targets: a real, valid seed file and the reader.

Shared by ``tests/test_fuzz.py`` (hypothesis) and ``benchmarks/robustness.py`` (many random
cases). A target's ``read(path)`` reads a mutated copy of its seed at ``path`` the way graspbench
does; the contract under test is that it returns, or raises one of :data:`CLEAN_ERRORS` whose
message names the file, and that it leaves no file behind (no partial write).
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from .conftest import GRIPPERS_DIR, POSE_RESULTS, YCBV, experiment_toml

CLEAN_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError)
"""What a reader may raise for a bad file: ``ValueError`` (the project's format errors, its
``ConfigError``, ``CorruptGraspSetError``, ``DamagedStoreFileError`` are ones) and ``OSError``
(``FileNotFoundError`` ...). Anything else is a traceback for the user."""


@dataclass(frozen=True)
class FuzzTarget:
    name: str
    seed: Callable[[Path], Path]
    """Make the valid seed file inside a scratch folder; returns its path."""
    read: Callable[[Path], object]
    """Read the file at that path as graspbench does."""


def _copy(src: Path, name: str | None = None) -> Callable[[Path], Path]:
    def seed(folder: Path) -> Path:
        dst = folder / (name or src.name)
        dst.write_bytes(src.read_bytes())
        return dst

    return seed


def _results_head(folder: Path) -> Path:
    lines = (POSE_RESULTS / "gdrnppso_ycbv-test.csv").read_text().splitlines()[:25]
    dst = folder / "gdrnppso_ycbv-test.csv"
    dst.write_text("\n".join(lines) + "\n")
    return dst


def _read_scene_gt(path: Path) -> object:
    from graspbench_core.bop import read_scene_gt

    return read_scene_gt(path)


def _read_scene_camera(path: Path) -> object:
    from graspbench_core.bop import read_scene_camera

    return read_scene_camera(path)


def _read_scene_gt_info(path: Path) -> object:
    from graspbench_core.bop import read_scene_gt_info

    return read_scene_gt_info(path)


def _read_models_info(path: Path) -> object:
    from graspbench_core.bop import read_models_info

    return read_models_info(path)


def _read_results(path: Path) -> object:
    from graspbench_core.bop import read_results

    return read_results(path)


def _read_ply(path: Path) -> object:
    from graspbench_core.meshes import load_object_mesh

    return load_object_mesh(path, expected_diameter_mm=172.063)  # obj 2's models_info diameter


def _urdf_seed(folder: Path) -> Path:
    """franka's real URDF in a gripper folder of its own, its meshes linked (not copied)."""
    target = folder / "grippers" / "franka"
    target.mkdir(parents=True, exist_ok=True)
    for p in (GRIPPERS_DIR / "franka").iterdir():
        if p.name != "model.urdf" and not (target / p.name).exists():
            (target / p.name).symlink_to(p)
    dst = target / "model.urdf"
    dst.write_bytes((GRIPPERS_DIR / "franka" / "model.urdf").read_bytes())
    return dst


def _read_urdf(path: Path) -> object:
    from graspbench_core.grippers import get_gripper

    return get_gripper("franka", grippers_dir=path.parent.parent)


def _toml_seed(folder: Path) -> Path:
    return experiment_toml(
        folder / "experiment.toml",
        store=folder / "never_created",
        extra="[trial]\nsolver_iterations = 50\n",
    )


def _read_toml(path: Path) -> object:
    from graspbench_core.config import load_config

    return load_config(path)


def _npz_seed(folder: Path) -> Path:
    import numpy as np

    from graspbench_core.grasps import GraspSet, save_grasps

    rng = np.random.default_rng(0)
    n = 6
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, 3] = rng.normal(size=(n, 3)) * 0.01
    gs = GraspSet(
        T_o2g=T,
        width_m=np.full(n, 0.04),
        contacts_m=rng.normal(size=(n, 2, 3)) * 0.01,
        gripper="franka",
        mesh_hash="0" * 16,
        seed=1,
        params={"n_rotations": 8},
        counts={"kept": n},
        gripper_model_source="real",
        gripper_urdf_hash="1" * 16,
    )
    return save_grasps(gs, folder / "grasps.npz")


def _read_npz(path: Path) -> object:
    from graspbench_core.grasps import load_grasps

    return load_grasps(path)


_STORE_CACHE: dict[str, Path] = {}


def built_store(scratch: Path) -> Path:
    """A small finished experiment's store on the real slice (built once per process)."""
    if "store" not in _STORE_CACHE:
        from graspbench_core.config import load_config
        from graspbench_core.runner import run_experiment

        root = scratch / "built_store"
        root.mkdir(parents=True, exist_ok=True)
        cfg = load_config(experiment_toml(root / "e.toml", store=root / "store", n_candidates=4))
        run_experiment(cfg, executor="serial")
        _STORE_CACHE["store"] = cfg.store
    return _STORE_CACHE["store"]


def _store_seed(member: str) -> Callable[[Path], Path]:
    def seed(folder: Path) -> Path:
        src = built_store(folder.parent)
        store = folder / "store"
        if store.exists():
            shutil.rmtree(store)
        shutil.copytree(src, store, ignore=shutil.ignore_patterns("grasps", "*.lock"))
        if member == "segment":
            return next((store / "segments").glob("*.parquet"))
        path = store / member
        if member == "failures.jsonl":
            path.write_text(
                '{"task_id": "library/gt/franka/2", "error": "ValueError: x", "detail": "",'
                ' "time_utc": "2026-01-01T00:00:00Z", "pid": 1, "host": "h"}\n'
            )
        return path

    return seed


def _read_store(path: Path) -> object:
    """What ``graspbench status`` reads: metadata, plan, failures, progress and every row."""
    from graspbench_core.store import ResultsStore

    root = next(p for p in path.parents if (p / "tasks").is_dir() or p.name == "store")
    store = ResultsStore.open(root, read_only=True)
    store.planned_tasks()
    store.planned_instances()
    store.failures()
    store.progress()
    return store.read()


SCENE = YCBV / "test" / "000048"

TARGETS: tuple[FuzzTarget, ...] = (
    FuzzTarget("scene_gt.json", _copy(SCENE / "scene_gt.json"), _read_scene_gt),
    FuzzTarget("scene_camera.json", _copy(SCENE / "scene_camera.json"), _read_scene_camera),
    FuzzTarget("scene_gt_info.json", _copy(SCENE / "scene_gt_info.json"), _read_scene_gt_info),
    FuzzTarget("models_info.json", _copy(YCBV / "models" / "models_info.json"), _read_models_info),
    FuzzTarget("results.csv", _results_head, _read_results),
    FuzzTarget("model.ply", _copy(YCBV / "models" / "obj_000002.ply"), _read_ply),
    FuzzTarget("model.urdf", _urdf_seed, _read_urdf),
    FuzzTarget("experiment.toml", _toml_seed, _read_toml),
    FuzzTarget("grasps.npz", _npz_seed, _read_npz),
    FuzzTarget("store.json", _store_seed("store.json"), _read_store),
    FuzzTarget("plan.json", _store_seed("plan.json"), _read_store),
    FuzzTarget("failures.jsonl", _store_seed("failures.jsonl"), _read_store),
    FuzzTarget("segment.parquet", _store_seed("segment"), _read_store),
)


def mutate(data: bytes, edits: list[tuple[int, int]], truncate_at: int | None) -> bytes:
    """``data`` with byte ``pos % len`` set to ``value`` for each edit, then cut at
    ``truncate_at % (len + 1)`` when given."""
    out = bytearray(data)
    for pos, value in edits:
        if out:
            out[pos % len(out)] = value
    if truncate_at is not None:
        out = out[: truncate_at % (len(out) + 1)]
    return bytes(out)


def names_the_file(exc: BaseException, path: Path) -> bool:
    """The error says which file: its path, its name or (for a store) the store folder."""
    text = str(exc)
    return str(path) in text or path.name in text or str(path.parent) in text
