"""Object meshes: loading (mm in BOP files, metres inside), checking and content hashing.

BOP object models (``models/obj_0000NN.ply`` or ``.obj``) are stored in millimetres in the BOP
model frame. :func:`load_object_mesh` converts them to metres once, here, and checks the units
against ``models_info.json``'s diameter when it is known.
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.distance import pdist

from .tolerances import tol

__all__ = [
    "MeshReport",
    "check_mesh",
    "load_object_mesh",
    "mesh_content_hash",
    "mesh_diameter",
    "mesh_name",
    "require_physical_mesh",
]

log = logging.getLogger(__name__)

MESH_SUFFIXES = (".ply", ".obj", ".stl", ".off", ".glb")


@dataclass(frozen=True)
class MeshReport:
    """What :func:`check_mesh` found about a mesh."""

    watertight: bool
    """Every edge is shared by exactly two faces."""
    n_vertices: int
    n_faces: int
    n_degenerate_faces: int
    """Faces with (near-)zero area."""
    volume_m3: float
    """Signed volume (meaningful only when watertight)."""
    extents_m: tuple[float, float, float]
    """Axis-aligned bounding-box size."""

    def problems(self) -> list[str]:
        """Human-readable list of what is wrong (empty when the mesh is clean)."""
        out = []
        if self.n_faces == 0:
            out.append("it has no faces")
        if not self.watertight:
            out.append("it is not watertight (open boundaries)")
        if self.n_degenerate_faces:
            out.append(f"{self.n_degenerate_faces} degenerate faces")
        if self.watertight and self.volume_m3 <= 0:
            out.append(f"non-positive volume ({self.volume_m3:.3g} m^3)")
        return out


def mesh_diameter(vertices: np.ndarray) -> float:
    """Largest distance between two vertices (exact, on the convex hull); same unit as input."""
    v = np.asarray(vertices, dtype=np.float64)
    if len(v) < 2:
        return 0.0
    try:
        hull_v = v[ConvexHull(v).vertices] if len(v) > 4 else v
    except QhullError:  # degenerate (flat) point sets: fall back to all points
        hull_v = v
    return float(pdist(hull_v).max())


def _volume_m3(mesh: trimesh.Trimesh) -> float:
    if not len(mesh.faces):
        return 0.0
    with np.errstate(divide="ignore", invalid="ignore"):  # open or flat meshes: no warning
        volume = float(mesh.volume)
    return volume if np.isfinite(volume) else 0.0


def check_mesh(mesh: trimesh.Trimesh) -> MeshReport:
    """Report watertightness, degenerate faces and size of ``mesh`` (no repair)."""
    areas = mesh.area_faces if len(mesh.faces) else np.zeros(0)
    scale = float(np.max(mesh.extents)) if len(mesh.vertices) else 0.0
    degenerate = int(np.count_nonzero(areas <= (scale * tol.degenerate_face_rel) ** 2))
    return MeshReport(
        watertight=bool(mesh.is_watertight),
        n_vertices=len(mesh.vertices),
        n_faces=len(mesh.faces),
        n_degenerate_faces=degenerate,
        volume_m3=_volume_m3(mesh),
        extents_m=_xyz(mesh.extents) if len(mesh.vertices) else (0.0, 0.0, 0.0),
    )


def require_physical_mesh(mesh: trimesh.Trimesh, *, where: str | None = None) -> None:
    """Refuse (``ValueError`` naming ``where``, default the mesh's file) a mesh in metres that
    cannot stand for a physical object: no faces, a non-finite vertex, or thinner than
    ``tol.min_object_thickness_m`` along its thinnest principal axis (flat or collapsed).
    Open meshes pass (real reconstructions are open; :func:`check_mesh` reports them)."""
    name = where or mesh_name(mesh, "mesh")
    if len(mesh.faces) == 0:
        raise ValueError(f"{name}: mesh has no triangle faces")
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    _require_finite(vertices, name)
    thickness_m = thinnest_extent_m(vertices)
    if thickness_m < tol.min_object_thickness_m:
        raise ValueError(
            f"{name}: the mesh is flat ({thickness_m * 1000:.3g} mm thick along its thinnest "
            f"axis, at least {tol.min_object_thickness_m * 1000:g} mm expected): a physics "
            "object needs a volume"
        )


def thinnest_extent_m(vertices: np.ndarray) -> float:
    """Extent of the vertices along their thinnest principal axis (0 for a flat or collinear
    set; the vertices' units)."""
    if len(vertices) < 4:
        return 0.0
    centred = vertices - vertices.mean(axis=0)
    _, _, axes = np.linalg.svd(centred, full_matrices=False)
    proj = centred @ axes.T
    return float(np.min(proj.max(axis=0) - proj.min(axis=0))) if proj.shape[1] == 3 else 0.0


def _require_finite(vertices: np.ndarray, name: str) -> None:
    bad = np.flatnonzero(~np.isfinite(vertices).all(axis=1))
    if len(bad):
        raise ValueError(
            f"{name}: vertex {int(bad[0])} of {len(vertices)} is {vertices[bad[0]].tolist()} "
            f"({len(bad)} non-finite vertices); expected finite coordinates"
        )


def _xyz(v: ArrayLike) -> tuple[float, float, float]:
    x, y, z = np.asarray(v, dtype=np.float64).tolist()
    return (x, y, z)


def load_object_mesh(
    path: str | Path,
    *,
    file_units: str = "mm",
    expected_diameter_mm: float | None = None,
) -> trimesh.Trimesh:
    """Load an object mesh and return it in **metres**, in the file's model frame.

    Parameters
    ----------
    path
        A ``.ply`` / ``.obj`` / ``.stl`` / ``.off`` / ``.glb`` file.
    file_units
        ``"mm"`` (BOP) or ``"m"``.
    expected_diameter_mm
        The object's diameter from ``models_info.json``. When given, a mesh whose own diameter is
        off by more than ``tol.mesh_units_ratio`` is refused with a message that says which units
        it seems to be in.

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    ValueError
        The file cannot be parsed, has no faces, or its units disagree with ``models_info``.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: mesh file not found")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ValueError(f"{path}: unsupported mesh format (expected one of {MESH_SUFFIXES})")
    if file_units not in ("mm", "m"):
        raise ValueError(f"file_units must be 'mm' or 'm', got {file_units!r}")
    try:  # unprocessed first: processing drops NaN vertices (and their faces) silently
        raw = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:
        raise ValueError(f"{path}: cannot read mesh: {exc}") from exc
    if not isinstance(raw, trimesh.Trimesh) or len(raw.faces) == 0:
        raise ValueError(f"{path}: mesh has no triangle faces")
    _require_finite(np.asarray(raw.vertices), str(path))
    faces = np.asarray(raw.faces)
    bad = np.flatnonzero((faces < 0).any(axis=1) | (faces >= len(raw.vertices)).any(axis=1))
    if len(bad):
        raise ValueError(
            f"{path}: face {int(bad[0])} refers to vertex {faces[bad[0]].tolist()}, but the file "
            f"has {len(raw.vertices)} vertices ({len(bad)} such faces)"
        )
    loaded = trimesh.Trimesh(vertices=raw.vertices, faces=raw.faces, process=True)
    mesh = trimesh.Trimesh(vertices=loaded.vertices, faces=loaded.faces, process=True)
    if expected_diameter_mm is not None and expected_diameter_mm > 0:
        d_file = mesh_diameter(mesh.vertices)
        d_expected_file_units = (
            expected_diameter_mm if file_units == "mm" else expected_diameter_mm / 1000
        )
        ratio = d_file / d_expected_file_units if d_expected_file_units else np.inf
        if ratio > tol.mesh_units_ratio or ratio < 1.0 / tol.mesh_units_ratio:
            guess = ""
            if 1.0 / (1000 * tol.mesh_units_ratio) < ratio < tol.mesh_units_ratio / 1000:
                guess = " It looks like the file is in metres where millimetres were expected."
            elif 1000 / tol.mesh_units_ratio < ratio < 1000 * tol.mesh_units_ratio:
                guess = " It looks like the file is in millimetres where metres were expected."
            raise ValueError(
                f"{path}: mesh diameter is {d_file:.4g} {file_units} but models_info says "
                f"{expected_diameter_mm:.4g} mm (ratio {ratio:.3g}).{guess}"
            )
    scale = 1e-3 if file_units == "mm" else 1.0
    mesh.apply_scale(scale)
    mesh.metadata["file_path"] = str(path)  # for messages about this mesh (see mesh_name)
    require_physical_mesh(mesh)
    report = check_mesh(mesh)
    if report.problems():  # the sampler warns where it matters; pose errors do not care
        log.info("%s: %s", path, "; ".join(report.problems()))
    return mesh


def mesh_name(mesh: trimesh.Trimesh, default: str = "object") -> str:
    """The file a mesh was loaded from (by :func:`load_object_mesh`), else ``default``."""
    return str(mesh.metadata.get("file_path") or default)


def mesh_content_hash(mesh: trimesh.Trimesh) -> str:
    """SHA-256 (hex, 16 chars) of the vertex and face arrays: a cache key for derived shapes."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    return h.hexdigest()[:16]


def decimated(mesh: trimesh.Trimesh, max_faces: int) -> trimesh.Trimesh:
    """A copy of ``mesh`` with at most about ``max_faces`` faces (quadric decimation with
    fast-simplification; for display and rendering: physics keeps the full mesh)."""
    if len(mesh.faces) <= max_faces:
        return mesh.copy()
    v = np.asarray(mesh.vertices, dtype=np.float32)
    f = np.asarray(mesh.faces)
    reduction = min(0.99, 1.0 - max_faces / len(f))
    v2, f2 = simplify_arrays(v, f, reduction)
    return trimesh.Trimesh(vertices=np.asarray(v2, dtype=np.float64), faces=f2, process=False)


def simplify_arrays(
    vertices: ArrayLike, faces: ArrayLike, target_reduction: float
) -> tuple[NDArray[np.float64], NDArray[np.int32]]:
    """fast-simplification's quadric decimation of ``vertices`` (V, 3) and ``faces`` (F, 3),
    removing about ``target_reduction`` of the faces: the new (V', 3) vertices (float64; the
    input's precision) and (F', 3) faces.

    Its annotations are narrower and other than what it does: it takes any (V, 3) numbers and
    (F, 3) indices and converts them, returns int32 faces (annotated int64), and its return
    type does not follow ``return_collapses`` (left False here: two arrays)."""
    import fast_simplification

    out = fast_simplification.simplify(
        vertices,  # pyright: ignore[reportArgumentType] - converted by simplify (any numbers)
        faces,  # pyright: ignore[reportArgumentType] - int32 or int64 (or converted)
        target_reduction,
    )
    return cast("tuple[NDArray[np.float64], NDArray[np.int32]]", out)
