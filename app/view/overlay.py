"""Per-vertex distance colouring of a reconstruction against its GT mesh (to spot artifacts).

The colour range is automatic by default: blue on the GT surface to red at the distances'
95th percentile (:func:`colour_scale_mm`), so a good reconstruction (a few mm at most) is not
uniformly blue; a fixed range compares methods on one scale.
"""

from __future__ import annotations

import numpy as np
import plotly.graph_objects as go
import trimesh
from trimesh.visual import ColorVisuals

from app.view.scene import distance_rgb

__all__ = [
    "COLOR_SCALE_MM",
    "RANGES",
    "colour_scale_mm",
    "distance_coloured",
    "distance_histogram",
    "overlay_summary",
]

COLOR_SCALE_MM = 5.0
"""The default fixed range: distance that maps to full red (mm); 0 is blue."""
RANGES: dict[str, float | None] = {
    "auto (95th percentile)": None,
    "fixed 2 mm": 2.0,
    "fixed 5 mm": COLOR_SCALE_MM,
    "fixed 10 mm": 10.0,
    "fixed 20 mm": 20.0,
}
"""The colour ranges on offer: None is automatic."""
MIN_AUTO_SCALE_MM = 0.5
"""The automatic range is never below this (mm): a near-perfect mesh is not painted red."""


def colour_scale_mm(d_mm: np.ndarray, fixed_mm: float | None = None) -> float:
    """The distance that maps to full red: ``fixed_mm``, or the 95th percentile of ``d_mm``
    (at least :data:`MIN_AUTO_SCALE_MM`)."""
    if fixed_mm is not None:
        return float(fixed_mm)
    return max(MIN_AUTO_SCALE_MM, float(np.percentile(d_mm, 95))) if len(d_mm) else 1.0


def distance_coloured(recon: trimesh.Trimesh, d_mm: np.ndarray, scale_mm: float) -> trimesh.Trimesh:
    """A copy of ``recon`` with vertex colours from blue (on the GT surface) to red (``scale_mm``
    or farther); ``d_mm`` (V,) its vertices' distances to the GT surface."""
    out = trimesh.Trimesh(recon.vertices.copy(), recon.faces.copy(), process=False)
    assert isinstance(out.visual, ColorVisuals)  # a new mesh's visual
    out.visual.vertex_colors = distance_rgb(np.asarray(d_mm), scale_mm)
    return out


def overlay_summary(d_mm: np.ndarray, scale_mm: float, *, auto: bool) -> str:
    """One markdown line: mean, median, 95th percentile and max of the area-weighted distances
    (:func:`~graspbench_core.surface_distance.surface_to_surface_mm`), and the colour range."""
    how = "95th percentile" if auto else "fixed"
    return (
        f"distance to GT over the surface: mean {np.mean(d_mm):.2f} mm, median "
        f"{np.median(d_mm):.2f} mm, 95% {np.percentile(d_mm, 95):.2f} mm, max "
        f"{d_mm.max():.1f} mm (blue 0 → red ≥ {scale_mm:.1f} mm, {how})"
    )


def distance_histogram(d_mm: np.ndarray, scale_mm: float, *, title: str) -> go.Figure:
    """The distances' histogram (mm), the colour range's top marked."""
    fig = go.Figure()
    fig.add_histogram(
        x=np.asarray(d_mm), nbinsx=40, marker_color="#4a6fa5", hovertemplate="%{x} mm: %{y}"
    )
    fig.add_vline(
        x=scale_mm,
        line_dash="dash",
        line_color="#d62728",
        annotation_text=f"red ≥ {scale_mm:.1f} mm",
        annotation_position="top right",
    )
    fig.update_layout(
        title={"text": title, "font": {"size": 12}},
        height=220,
        margin={"t": 40, "l": 50, "r": 10, "b": 40},
        xaxis_title="vertex distance to the GT surface (mm)",
        yaxis_title="surface samples",
        showlegend=False,
    )
    return fig
