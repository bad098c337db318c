"""How far an object's collision hulls stand from its mesh, and hulls capped to fewer vertices.

The physics object is the union of convex hulls (:func:`physics_world.convex_decomposition`).
:func:`hull_surface_distances` samples the union's boundary (points on a hull's surface that lie
inside no other hull) and measures each point's signed distance to the mesh surface (positive:
outside the mesh, i.e. the physical object is bigger there; negative values also come from
crevices between hulls inside the object). :func:`distance_outside_hulls` measures the other
side: how far points of the mesh surface lie outside every hull (the physical object is smaller
there). :func:`cap_hull` keeps at most
``max_vertices`` of a hull's vertices, chosen greedily so that the vertex farthest outside the
capped hull is added next (the capped hull lies inside the original).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from numpy.typing import NDArray

from .surface_distance import sample_surface, signed_point_to_surface_m

__all__ = ["cap_hull", "distance_outside_hulls", "hull_surface_distances", "read_hulls"]

_BOUNDARY_EPS_M = 1e-6
"""A hull-surface sample not farther than this outside every other hull is not on the union's
boundary (a face shared with, or inside, another hull; metres)."""


def read_hulls(path: Path) -> list[trimesh.Trimesh]:
    """The convex hulls of a decomposition OBJ (one ``o`` group per hull; object frame, m)."""
    from .physics_world import _read_obj_hulls

    return [trimesh.convex.convex_hull(v) for v in _read_obj_hulls(Path(path))]


def _violation(points: NDArray[np.float64], hull: trimesh.Trimesh) -> NDArray[np.float64]:
    """(N,) how far each point lies outside ``hull``'s face planes (<= 0: inside, m)."""
    n = hull.face_normals
    d = np.einsum("ij,ij->i", n, hull.triangles[:, 0])
    return np.max(points @ n.T - d, axis=1)


def cap_hull(hull: trimesh.Trimesh, max_vertices: int) -> tuple[trimesh.Trimesh, float]:
    """``hull`` with at most ``max_vertices`` of its vertices, and the distance (m) of the
    original vertex farthest outside the capped hull (0 when nothing was dropped).

    Greedy: start from the six axis-extreme vertices, add the vertex farthest outside the
    current hull until ``max_vertices``. The capped hull lies inside ``hull``.
    """
    if max_vertices < 4:
        raise ValueError(f"max_vertices: expected >= 4, got {max_vertices}")
    V = np.asarray(hull.vertices, dtype=np.float64)
    if len(V) <= max_vertices:
        return hull, 0.0
    chosen = list(dict.fromkeys(int(i) for i in (*V.argmin(axis=0), *V.argmax(axis=0))))
    while len(chosen) < 4:  # a degenerate start: add the farthest from the centroid
        far = np.argsort(-np.linalg.norm(V - V.mean(axis=0), axis=1))
        chosen.extend(int(i) for i in far if int(i) not in chosen)
        chosen = chosen[:4]
    capped = trimesh.convex.convex_hull(V[chosen])
    while True:
        out = _violation(V, capped)
        worst = int(np.argmax(out))
        if len(chosen) >= max_vertices or out[worst] <= 0.0:
            return capped, max(float(out[worst]), 0.0)
        chosen.append(worst)
        capped = trimesh.convex.convex_hull(V[chosen])


def hull_surface_distances(
    mesh: trimesh.Trimesh,
    hulls: list[trimesh.Trimesh],
    *,
    n_samples: int,
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """(M,) signed distances (m) from the boundary of the union of ``hulls`` to ``mesh``'s
    surface: positive where the hulls stand outside the mesh, negative inside.

    ``n_samples`` points are drawn on the hulls' surfaces by area (``rng``); those inside
    another hull are dropped (M <= n_samples). The sign is that of the offset along the normal
    of the nearest mesh face.
    """
    areas = np.array([h.area for h in hulls])
    counts = rng.multinomial(n_samples, areas / areas.sum())
    pts = []
    for k, (h, c) in enumerate(zip(hulls, counts, strict=True)):
        if c == 0:
            continue
        p, _ = sample_surface(h, int(c), seed=int(rng.integers(2**31)))
        keep = np.ones(len(p), dtype=bool)
        for j, other in enumerate(hulls):
            if j != k:
                keep &= _violation(p, other) > _BOUNDARY_EPS_M
        pts.append(p[keep])
    P = np.concatenate(pts) if pts else np.empty((0, 3))
    return signed_point_to_surface_m(P, mesh)


def distance_outside_hulls(
    points: NDArray[np.float64], hulls: list[trimesh.Trimesh]
) -> NDArray[np.float64]:
    """(N,) how far each point lies outside the union of ``hulls`` (0 inside one; m).

    The distance to a hull is its largest face-plane offset: exact off a face's interior, a
    lower bound near its edges and corners.
    """
    P = np.asarray(points, dtype=np.float64)
    out = np.stack([_violation(P, h) for h in hulls], axis=1)
    return np.maximum(out.min(axis=1), 0.0)
