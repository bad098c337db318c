"""Distances from points to a surface, and between two surfaces (one module for all of them).

Exact distances go through trimesh's point-triangle search (:func:`point_to_surface_m`,
:func:`signed_point_to_surface_m`); the fast estimates replace it by a k-d tree over dense
surface samples (:func:`nearest_sample_distance_m` for the inspector's overlay,
:func:`chamfer_estimate_mm` with :class:`SurfaceSamples` for the demo's reconstructions).
Units are the meshes' (the library's meshes are in metres): ``_m`` results are in those units,
``_mm`` results are metres x 1000.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy.spatial import cKDTree

__all__ = [
    "SurfaceSamples",
    "chamfer_distance_mm",
    "chamfer_estimate_mm",
    "nearest_sample_distance_m",
    "point_to_surface_m",
    "sample_surface",
    "signed_point_to_surface_m",
    "surface_samples",
    "surface_to_surface_mm",
]


def sample_surface(
    mesh: trimesh.Trimesh, count: int, *, seed: int | np.random.Generator | None = None
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """``count`` area-uniform samples (count, 3) of ``mesh``'s surface and the (count,) index
    of each one's face: ``trimesh.sample.sample_surface`` with its return type (unannotated
    there, inferred as the union of its 2- to 4-tuples; without colours or barycentric
    coordinates it returns these two)."""
    out = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return cast("tuple[NDArray[np.float64], NDArray[np.int64]]", out)


def point_to_surface_m(points_m: np.ndarray, mesh: trimesh.Trimesh) -> np.ndarray:
    """Exact distance (metres) from each point (N, 3) to the surface of ``mesh``."""
    _, dist, _ = trimesh.proximity.closest_point(mesh, np.asarray(points_m, dtype=np.float64))
    return np.asarray(dist, dtype=np.float64)


def chamfer_distance_mm(
    mesh_a: trimesh.Trimesh, mesh_b: trimesh.Trimesh, *, n_points: int = 2000, seed: int = 0
) -> float:
    """Symmetric Chamfer distance (mm) between two surfaces (metres): the mean of the two mean
    point-to-surface distances of ``n_points`` area-uniform samples (seeded) of each."""
    pa, _ = sample_surface(mesh_a, n_points, seed=seed)
    pb, _ = sample_surface(mesh_b, n_points, seed=seed + 1)
    da = point_to_surface_m(pa, mesh_b)
    db = point_to_surface_m(pb, mesh_a)
    return float((da.mean() + db.mean()) / 2.0 * 1000.0)


@dataclass(frozen=True)
class SurfaceSamples:
    """Area-uniform samples of a surface with their normals, in a k-d tree (see
    :func:`chamfer_estimate_mm`); build once per mesh with :func:`surface_samples`."""

    points: np.ndarray
    """(n, 3) points on the surface (the mesh's units)."""
    normals: np.ndarray
    """(n, 3) unit normals of their faces."""
    spacing: float
    """Typical distance between neighbouring samples (sqrt(area / n))."""
    tree: cKDTree


def surface_samples(mesh: trimesh.Trimesh, *, n: int = 5000, seed: int = 0) -> SurfaceSamples:
    """``n`` seeded area-uniform samples of ``mesh``'s surface, with normals and a k-d tree."""
    pts, fid = sample_surface(mesh, n, seed=seed)
    return SurfaceSamples(pts, mesh.face_normals[fid], float(np.sqrt(mesh.area / n)), cKDTree(pts))


def _distance_estimate(points: np.ndarray, ref: SurfaceSamples, k: int = 6) -> np.ndarray:
    """Distance of ``points`` to the sampled surface: the least, over the ``k`` nearest samples,
    of the distance to the sample's tangent disc of radius one spacing (exact for a point over
    a flat patch; the ``k`` keep the far side of a wall thinner than the spacing out)."""
    _, idx = ref.tree.query(points, k=k)
    diff = points[:, None, :] - ref.points[idx]
    plane = np.abs(np.einsum("ijk,ijk->ij", diff, ref.normals[idx]))
    tangential = np.sqrt(np.maximum(np.einsum("ijk,ijk->ij", diff, diff) - plane**2, 0.0))
    return np.min(np.hypot(plane, np.maximum(tangential - ref.spacing, 0.0)), axis=1)


def chamfer_estimate_mm(
    mesh_a: trimesh.Trimesh,
    mesh_b: trimesh.Trimesh,
    *,
    n_points: int = 300,
    seed: int = 0,
    samples_a: SurfaceSamples | None = None,
    samples_b: SurfaceSamples | None = None,
) -> float:
    """Fast estimate of :func:`chamfer_distance_mm` (meshes in metres): ``n_points`` samples of
    each surface against dense samples of the other with their normals (:func:`surface_samples`,
    pass them to reuse them), a k-d tree instead of exact point-triangle search. On the demo
    meshes: a few % from the exact value (median), up to ~20 % where the distances are
    heavy-tailed (filled cavities), about the sampling noise of 300 points; ~5 ms."""
    sa = samples_a if samples_a is not None else surface_samples(mesh_a, seed=seed + 2)
    sb = samples_b if samples_b is not None else surface_samples(mesh_b, seed=seed + 3)
    pa, _ = sample_surface(mesh_a, n_points, seed=seed)
    pb, _ = sample_surface(mesh_b, n_points, seed=seed + 1)
    da, db = _distance_estimate(pa, sb), _distance_estimate(pb, sa)
    return float((da.mean() + db.mean()) / 2.0 * 1000.0)


def signed_point_to_surface_m(points_m: np.ndarray, mesh: trimesh.Trimesh) -> NDArray[np.float64]:
    """(N,) exact distance of each point to ``mesh``'s surface, positive outside and negative
    inside: the sign of the offset along the normal of the nearest face."""
    P = np.asarray(points_m, dtype=np.float64)
    if len(P) == 0:
        return np.empty(0)
    closest, dist, tri = trimesh.proximity.closest_point(mesh, P)
    side = np.einsum("ij,ij->i", P - closest, mesh.face_normals[tri])
    return np.where(side >= 0.0, dist, -dist)


def nearest_sample_distance_m(
    points_m: np.ndarray, mesh: trimesh.Trimesh, *, n_samples: int = 60_000, seed: int = 0
) -> NDArray[np.float64]:
    """(N,) distance of each point to ``mesh``'s surface, estimated as the distance to the
    nearest of ``n_samples`` even surface samples (seeded) and the vertices: an overestimate by
    at most about the sample spacing (~0.3 mm for a 10 cm object at the default), fast enough
    for every vertex of a reconstruction."""
    pts, _ = trimesh.sample.sample_surface_even(mesh, n_samples, seed=seed)
    pts = np.vstack([pts, mesh.vertices])
    d, _ = cKDTree(pts).query(np.asarray(points_m, dtype=np.float64))
    return np.asarray(d, dtype=np.float64)


def surface_to_surface_mm(
    source: trimesh.Trimesh, target: trimesh.Trimesh, *, n_samples: int = 30_000, seed: int = 0
) -> NDArray[np.float64]:
    """Distances (mm) from ``n_samples`` points spread evenly over ``source``'s surface to
    ``target``'s (:func:`nearest_sample_distance_m`): area-weighted, so their statistics do not
    depend on how ``source`` is tessellated."""
    pts, _ = trimesh.sample.sample_surface_even(source, n_samples, seed=seed)
    return nearest_sample_distance_m(pts, target, seed=seed) * 1e3
