"""The published code's released assets, read in their own layout.

The paper's release (``varunburde/perceptpick`` on Hugging Face, the published code's
``assets/ycbv/``) holds one folder per mesh source: ``GT`` (the CAD models) and eight
reconstruction methods (``BakedSDF``, ``MonoSDF``, ``Nerfacto``, ``Neuralangelo``, ``NGP``,
``RealCAP``, ``UniSurf``, ``VolSDF``)::

    <root>/<Method>/meshes/obj_NNNNNN.obj                 object meshes, metres, BOP model frame
    <root>/<Method>/pose_estimates/<Estimator>.csv        BOP results CSV (R row-major, t mm) of
                                                          <Estimator> run on <Method>'s meshes
    <root>/<Method>/vhacd/, urdf/                         (not read: graspbench builds its own)

An experiment names the folder with ``[published_assets] root = ".../assets/ycbv"``
(:func:`read_published_assets`): every reconstruction method becomes a mesh source of its own
name, every CSV an estimator (``<Estimator>`` on ``GT``, ``<Estimator>-<Method>`` on a
reconstruction). ``GT``'s meshes are not used: the ground truth is the dataset's models
(``[mesh_sources] gt``, with ``models_info.json``); its CSVs are estimators on ``gt``.

The rest of graspbench reads meshes in millimetres (BOP), so each reconstruction's meshes are
converted once into the cache (:func:`millimetre_meshes`: ``<cache>/published-assets/...``, kept
while the source files are unchanged) and the mesh source points there.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
import shutil
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from .cache import cache_dir

__all__ = [
    "GT_METHOD",
    "PublishedAssets",
    "PublishedEstimator",
    "millimetre_meshes",
    "read_published_assets",
]

log = logging.getLogger(__name__)

GT_METHOD = "GT"
"""The release's folder of the CAD models (its estimates are estimators on ``gt``)."""
_CSV_NAME_RE = re.compile(r"^[A-Za-z0-9_.+-]+$")


@dataclass(frozen=True)
class PublishedEstimator:
    """One ``<Method>/pose_estimates/<Estimator>.csv`` of the release."""

    name: str
    """The estimator's name in the experiment: ``<Estimator>`` (on GT) or
    ``<Estimator>-<Method>``."""
    mesh: str
    """The mesh source it estimated against: ``gt`` or the method's name."""
    results: Path


@dataclass(frozen=True)
class PublishedAssets:
    """What a release folder holds for an experiment's objects."""

    root: Path
    methods: dict[str, Path]
    """Reconstruction method -> its ``meshes/`` folder (metres)."""
    estimators: tuple[PublishedEstimator, ...]


class PublishedAssetsError(ValueError):
    """The folder is not in the release's layout; the message names the file or folder."""


def read_published_assets(
    root: Path,
    objects: Sequence[int],
    *,
    methods: Sequence[str] | None = None,
    estimators: Sequence[str] | None = None,
) -> PublishedAssets:
    """Read the release folder ``root`` for ``objects``: ``methods`` / ``estimators`` select
    (default: every one found). Raises :class:`PublishedAssetsError` naming what is missing:
    no method folder, a selected name not there, a method without a listed object's mesh."""
    if not root.is_dir():
        raise PublishedAssetsError(f"{root}: not a folder (expected the release's assets/ycbv)")
    found = sorted(p.name for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
    if not found:
        raise PublishedAssetsError(
            f"{root}: no method folder (expected {GT_METHOD}/, BakedSDF/, ... each with meshes/ "
            "and pose_estimates/)"
        )
    chosen = list(found) if methods is None else list(methods)
    for m in chosen:
        if m not in found:
            raise PublishedAssetsError(f"{root}: no folder {m}/ (found: {', '.join(found)})")
    mesh_dirs: dict[str, Path] = {}
    ests: list[PublishedEstimator] = []
    for m in chosen:
        folder = root / m
        if m != GT_METHOD:
            meshes = folder / "meshes"
            for obj_id in objects:
                f = meshes / f"obj_{obj_id:06d}.obj"
                if not f.is_file():
                    raise PublishedAssetsError(f"{f}: missing (method {m}, object {obj_id})")
            mesh_dirs[m] = meshes
        pose_dir = folder / "pose_estimates"
        for csv in sorted(pose_dir.glob("*.csv")) if pose_dir.is_dir() else []:
            if not _CSV_NAME_RE.match(csv.stem):
                raise PublishedAssetsError(
                    f"{csv}: estimator names may use letters, digits, _ . + - only"
                )
            if estimators is not None and csv.stem not in estimators:
                continue
            mesh = "gt" if m == GT_METHOD else m
            name = csv.stem if m == GT_METHOD else f"{csv.stem}-{m}"
            ests.append(PublishedEstimator(name=name, mesh=mesh, results=csv))
    if estimators is not None:
        names = {e.results.stem for e in ests}
        for e in estimators:
            if e not in names:
                raise PublishedAssetsError(
                    f"{root}: no pose_estimates/{e}.csv in the chosen methods ({', '.join(chosen)})"
                )
    return PublishedAssets(root=root, methods=mesh_dirs, estimators=tuple(ests))


def _source_key(folder: Path, objects: Sequence[int]) -> str:
    """A key of the source meshes' identity (path, size, modification time): the converted
    copies are kept while it holds."""
    parts = []
    for obj_id in sorted(objects):
        f = folder / f"obj_{obj_id:06d}.obj"
        st = f.stat()
        parts.append([str(f.resolve()), st.st_size, st.st_mtime_ns])
    blob = json.dumps(parts, separators=(",", ":")).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def millimetre_meshes(method: str, folder: Path, objects: Sequence[int]) -> Path:
    """A folder of ``obj_NNNNNN.ply`` in millimetres converted from ``folder``'s metre OBJ
    meshes (the same vertices x 1000, the same faces), made once per source state under the
    cache and written atomically (a folder appears complete or not at all)."""
    from .meshes import load_object_mesh

    out = cache_dir("published-assets") / f"{method}-{_source_key(folder, objects)}"
    if out.is_dir():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{method}-", dir=out.parent))
    try:
        for obj_id in objects:
            src = folder / f"obj_{obj_id:06d}.obj"
            mesh = load_object_mesh(src, file_units="m")  # metres, checked (faces, finite)
            mesh.apply_scale(1000.0)
            mesh.export(tmp / f"obj_{obj_id:06d}.ply", file_type="ply", encoding="binary")
        try:
            os.replace(tmp, out)
        except OSError:  # another process made it first: theirs stands
            if not out.is_dir():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    log.info("published assets: %s meshes of %d objects in mm at %s", method, len(objects), out)
    return out
