"""Per-vertex distance colouring of a reconstruction against its GT mesh (to spot artifacts)."""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from .scene import distance_rgb

__all__ = ["COLOR_SCALE_MM", "distance_coloured", "surface_distance_m"]

COLOR_SCALE_MM = 5.0
"""Distance that maps to full red (mm); 0 is blue."""


def surface_distance_m(
    vertices_m: np.ndarray, gt: trimesh.Trimesh, *, n_samples: int = 60_000, seed: int = 0
) -> np.ndarray:
    """(V,) distance of each vertex to the GT surface, metres (to dense surface samples: the
    error is below the sample spacing, ~0.3 mm for a 10 cm object)."""
    pts, _ = trimesh.sample.sample_surface_even(gt, n_samples, seed=seed)
    pts = np.vstack([pts, gt.vertices])
    d, _ = cKDTree(pts).query(np.asarray(vertices_m, dtype=np.float64))
    return d


def distance_coloured(
    recon: trimesh.Trimesh, gt: trimesh.Trimesh, *, scale_mm: float = COLOR_SCALE_MM
) -> tuple[trimesh.Trimesh, str]:
    """A copy of ``recon`` with vertex colours from blue (on the GT surface) to red
    (``scale_mm`` or farther), and a one-line markdown summary."""
    d_mm = surface_distance_m(recon.vertices, gt) * 1e3
    colors = distance_rgb(d_mm, scale_mm)
    out = trimesh.Trimesh(recon.vertices.copy(), recon.faces.copy(), process=False)
    out.visual.vertex_colors = colors
    text = (
        f"distance to GT: median {np.median(d_mm):.2f} mm, 95% {np.percentile(d_mm, 95):.2f} mm, "
        f"max {d_mm.max():.1f} mm (blue 0 → red ≥ {scale_mm:.0f} mm)"
    )
    return out, text
