"""Procedural proxies of the 21 YCB-V objects (ids 1-21, YCB names), built with trimesh.

Each proxy has the character of the real object (boxes, cans, a mug with a handle, a bowl,
bottles, a curved banana, clamps, scissors, a drill...), is watertight, is centred like a BOP model
(bounding-box centre at the origin) and has the real object's bounding-box size exactly and its
diameter within 1 %. The real figures below are the public BOP ``models_info`` values of YCB-V
(millimetres); no real mesh is used. One shape parameter per object (an edge rounding, a chamfer,
a handle height...) is solved so that the proxy's diameter matches the real one.

Symmetries are those the proxy geometry really has (a plain can is continuously symmetric about
its axis even though the real, labelled can is not); they are verified by
:func:`symmetry_deviation_m`.

Shapes are designed in millimetres (the figures are in mm) and returned in **metres**.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import shapely
import shapely.affinity
import shapely.geometry
import trimesh
from numpy.typing import ArrayLike
from scipy.optimize import brentq, minimize_scalar
from scipy.spatial import ConvexHull
from scipy.spatial.distance import pdist

from ..surface_distance import point_to_surface_m, sample_surface
from ..transforms import rotation_about_axis

__all__ = [
    "YCBV_OBJECTS",
    "ProxyObject",
    "RealFigures",
    "build_proxies",
    "build_proxy",
    "proxy_diameter_m",
    "symmetry_deviation_m",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RealFigures:
    """Public BOP ``models_info`` figures of one real YCB-V object (millimetres)."""

    obj_id: int
    name: str
    """YCB name, e.g. ``"002_master_chef_can"``."""
    size_mm: tuple[float, float, float]
    """Bounding-box size along the BOP model frame's x, y, z."""
    diameter_mm: float


YCBV_OBJECTS: tuple[RealFigures, ...] = (
    RealFigures(1, "002_master_chef_can", (102.289, 102.446, 140.144), 172.063),
    RealFigures(2, "003_cracker_box", (71.73, 163.977, 213.486), 269.573),
    RealFigures(3, "004_sugar_box", (49.544, 94.048, 176.015), 198.377),
    RealFigures(4, "005_tomato_soup_can", (67.854, 67.75, 102.037), 120.543),
    RealFigures(5, "006_mustard_bottle", (97.15, 66.62, 191.408), 196.463),
    RealFigures(6, "007_tuna_fish_can", (85.51, 85.614, 33.511), 89.797),
    RealFigures(7, "008_pudding_box", (137.848, 128.791, 38.828), 142.543),
    RealFigures(8, "009_gelatin_box", (89.355, 101.109, 30.12), 114.053),
    RealFigures(9, "010_potted_meat_can", (102.123, 60.322, 83.637), 129.54),
    RealFigures(10, "011_banana", (108.888, 178.412, 36.67), 197.796),
    RealFigures(11, "019_pitcher_base", (148.997, 144.769, 242.64), 259.534),
    RealFigures(12, "021_bleach_cleanser", (102.406, 67.712, 250.64), 259.566),
    RealFigures(13, "024_bowl", (161.444, 161.113, 54.97), 161.922),
    RealFigures(14, "025_mug", (116.966, 93.075, 81.384), 124.99),
    RealFigures(15, "035_power_drill", (184.241, 187.434, 57.317), 226.17),
    RealFigures(16, "036_wood_block", (103.951, 103.548, 205.89), 237.299),
    RealFigures(17, "037_scissors", (96.08, 201.544, 15.716), 203.973),
    RealFigures(18, "040_large_marker", (21.039, 120.845, 18.877), 121.365),
    RealFigures(19, "051_large_clamp", (119.956, 171.278, 39.15), 174.746),
    RealFigures(20, "052_extra_large_clamp", (209.794, 164.36, 36.333), 217.094),
    RealFigures(21, "061_foam_brick", (52.63, 77.842, 51.131), 102.903),
)

_FIGURES = {f.obj_id: f for f in YCBV_OBJECTS}


@dataclass(frozen=True)
class ProxyObject:
    """One procedural object model, in metres, in its BOP-like model frame."""

    obj_id: int
    name: str
    mesh: trimesh.Trimesh
    """Watertight triangle mesh, metres, bounding-box centre at the origin."""
    symmetries_discrete: np.ndarray
    """(K, 4, 4) proper symmetry rotations of the geometry (identity excluded), zero translation."""
    symmetries_continuous: tuple[tuple[float, float, float], ...]
    """Unit axes (through the origin) of continuous rotational symmetry."""
    description: str
    """What the proxy is made of, in a few words."""
    shape_parameter: tuple[str, float]
    """The one parameter solved to match the real diameter (name, value in mm or degrees)."""

    @property
    def diameter_m(self) -> float:
        return proxy_diameter_m(self.mesh.vertices)

    @property
    def thin_axis_m(self) -> float:
        """Smallest bounding-box size (metres)."""
        return float(np.min(self.mesh.extents))


# --------------------------------------------------------------------------------------------
# geometry helpers (millimetres)


def _rx(deg: float) -> np.ndarray:
    return rotation_about_axis([1.0, 0.0, 0.0], np.radians(deg))


def _ry(deg: float) -> np.ndarray:
    return rotation_about_axis([0.0, 1.0, 0.0], np.radians(deg))


def _rz(deg: float) -> np.ndarray:
    return rotation_about_axis([0.0, 0.0, 1.0], np.radians(deg))


def proxy_diameter_m(vertices: np.ndarray) -> float:
    """Largest distance between two vertices (exact: maximum over the convex hull's vertices)."""
    v = np.asarray(vertices, dtype=np.float64)
    hull_v = v[ConvexHull(v).vertices]
    return float(np.max(pdist(hull_v)))


def _loft(
    rings: Sequence[np.ndarray],
    *,
    start_pole: ArrayLike | None = None,
    end_pole: ArrayLike | None = None,
) -> trimesh.Trimesh:
    """Closed tube through ``rings`` (each (n, 3), same n, same winding), capped at both ends.

    Ends are closed by a fan to ``start_pole`` / ``end_pole`` (default: the ring's centroid).
    """
    R = np.asarray(rings, dtype=np.float64)
    m, n, _ = R.shape
    s = R[0].mean(axis=0) if start_pole is None else np.asarray(start_pole, dtype=np.float64)
    e = R[-1].mean(axis=0) if end_pole is None else np.asarray(end_pole, dtype=np.float64)
    verts = np.vstack([R.reshape(-1, 3), s, e])
    i_s, i_e = m * n, m * n + 1
    j = np.arange(n)
    jn = (j + 1) % n
    faces = []
    for i in range(m - 1):
        a, b = i * n + j, i * n + jn
        c, d = (i + 1) * n + j, (i + 1) * n + jn
        faces.append(np.column_stack([a, b, d]))
        faces.append(np.column_stack([a, d, c]))
    faces.append(np.column_stack([np.full(n, i_s), jn, j]))
    last = (m - 1) * n
    faces.append(np.column_stack([np.full(n, i_e), last + j, last + jn]))
    mesh = trimesh.Trimesh(verts, np.vstack(faces), process=True)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def _revolve(profile_rz: Sequence[Sequence[float]], *, sections: int = 64) -> trimesh.Trimesh:
    """Solid of revolution about z of a profile ``(r, z)`` that starts and ends on the axis."""
    p = np.asarray(profile_rz, dtype=np.float64)
    if p[0, 0] != 0.0 or p[-1, 0] != 0.0:
        raise ValueError("profile must start and end on the axis (r = 0)")
    ang = np.linspace(0.0, 2.0 * np.pi, sections, endpoint=False)
    rings = [
        np.column_stack([r * np.cos(ang), r * np.sin(ang), np.full(sections, z)])
        for r, z in p[1:-1]
    ]
    return _loft(rings, start_pole=[0.0, 0.0, p[0, 1]], end_pole=[0.0, 0.0, p[-1, 1]])


def _superellipse(a: float, b: float, exponent: float, n: int = 64) -> np.ndarray:
    """(n, 2) points of ``|x/a|^e + |y/b|^e = 1``, counter-clockwise from +x."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    c, s = np.cos(t), np.sin(t)
    return np.column_stack(
        [
            a * np.sign(c) * np.abs(c) ** (2.0 / exponent),
            b * np.sign(s) * np.abs(s) ** (2.0 / exponent),
        ]
    )


def _z_loft(
    sections: Sequence[tuple[float, float, float, float, float]], n: int = 64
) -> trimesh.Trimesh:
    """Loft of horizontal superellipse sections ``(z, a, b, exponent, x_centre)``."""
    rings = []
    for z, a, b, ex, xc in sections:
        p = _superellipse(a, b, ex, n)
        rings.append(np.column_stack([p[:, 0] + xc, p[:, 1], np.full(n, z)]))
    return _loft(rings)


def _sweep(
    centres: np.ndarray,
    normals: np.ndarray,
    binormals: np.ndarray,
    half_n: np.ndarray,
    half_b: np.ndarray,
    n: int = 24,
) -> trimesh.Trimesh:
    """Tube of elliptical cross-section along a curve (per-point frame and half-axes)."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    rings = [
        c + np.outer(np.cos(t) * hn, nv) + np.outer(np.sin(t) * hb, bv)
        for c, nv, bv, hn, hb in zip(centres, normals, binormals, half_n, half_b, strict=True)
    ]
    return _loft(rings)


def _rounded_box(inner: Sequence[float], radius: float) -> trimesh.Trimesh:
    """Box of size ``inner + 2 radius`` with all edges and corners rounded by ``radius``."""
    lat = np.radians(np.linspace(-90.0, 90.0, 7))
    lon = np.radians(np.arange(0.0, 360.0, 360.0 / 32.0))
    La, Lo = np.meshgrid(lat, lon, indexing="ij")
    sphere = np.column_stack(
        [
            np.cos(La).ravel() * np.cos(Lo).ravel(),
            np.cos(La).ravel() * np.sin(Lo).ravel(),
            np.sin(La).ravel(),
        ]
    )
    sphere = np.unique(np.round(sphere, 12), axis=0) * radius
    half = np.asarray(inner, dtype=np.float64) / 2.0
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    pts = (corners[:, None, :] + sphere[None, :, :]).reshape(-1, 3)
    return trimesh.convex.convex_hull(pts)


def _extrude(poly: shapely.geometry.Polygon, height: float) -> trimesh.Trimesh:
    """Prism of a 2D polygon (xy) of ``height`` centred on z = 0.

    The triangulation engine is named (manifold3d, a declared dependency): left to trimesh, it
    is whichever engine happens to be installed (mapbox_earcut first), and the caps' triangles,
    hence the files, would depend on the environment.
    """
    mesh = trimesh.creation.extrude_polygon(poly, height, engine="manifold")
    mesh.apply_translation([0.0, 0.0, -height / 2.0])
    return mesh


def _union(meshes: Sequence[trimesh.Trimesh]) -> trimesh.Trimesh:
    out = trimesh.boolean.union(list(meshes), engine="manifold")
    return trimesh.Trimesh(out.vertices, out.faces, process=True)


def _ellipse_poly(cx: float, cy: float, ax: float, ay: float) -> shapely.geometry.Polygon:
    return shapely.affinity.scale(shapely.geometry.Point(cx, cy).buffer(1.0, quad_segs=16), ax, ay)


# --------------------------------------------------------------------------------------------
# the designs: each ``f(p) -> (mesh_mm, discrete rotations, continuous axes)``

_Design = tuple[trimesh.Trimesh, list[np.ndarray], list[tuple[float, float, float]]]
_Z = (0.0, 0.0, 1.0)


def _can(size, p: float, *, recess_top: bool, recess_bottom: bool) -> _Design:
    R = (size[0] + size[1]) / 4.0
    h2 = size[2] / 2.0
    c = p
    bottom = (
        [(0.0, -h2 + 2.5), (R - c - 3.0, -h2 + 2.5), (R - c - 1.5, -h2)]
        if recess_bottom
        else [(0.0, -h2)]
    )
    top = (
        [(R - c - 1.5, h2), (R - c - 3.0, h2 - 2.5), (0.0, h2 - 2.5)] if recess_top else [(0.0, h2)]
    )
    prof = [*bottom, (R - c, -h2), (R, -h2 + c), (R, h2 - c), (R - c, h2), *top]
    mesh = _revolve(prof)
    disc = [_rx(180.0)] if recess_top == recess_bottom else []
    return mesh, disc, [_Z]


def _box_syms() -> list[np.ndarray]:
    return [_rx(180.0), _ry(180.0), _rz(180.0)]


def _rounded_box_inner(size, r: float, yaw_deg: float, square: bool) -> list[float]:
    sz = np.asarray(size, dtype=np.float64) - 2.0 * r
    if yaw_deg:
        c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
        a, b = np.linalg.solve([[c, s], [s, c]], sz[:2])
        inner = [a, b, sz[2]]
    else:
        inner = list(sz)
    if square:
        inner[0] = inner[1] = (inner[0] + inner[1]) / 2.0
    if min(inner) <= 0:
        raise ValueError(f"rounded box: radius {r} too large for size {size}")
    return [float(x) for x in inner]


def _rounded_box_diameter(size, r: float, *, yaw_deg: float = 0.0, square: bool = False) -> float:
    """Exact diameter (mm) of :func:`_rounded_box_design` before the final size correction."""
    return float(np.linalg.norm(_rounded_box_inner(size, r, yaw_deg, square))) + 2.0 * r


def _rounded_box_design(size, r: float, *, yaw_deg: float = 0.0, square: bool = False) -> _Design:
    inner = _rounded_box_inner(size, r, yaw_deg, square)
    mesh = _rounded_box(inner, r)
    syms = _box_syms()
    if square:
        syms = [_rz(90.0), _rz(180.0), _rz(270.0), _rx(180.0), _ry(180.0)]
        d1 = rotation_about_axis([1.0, 1.0, 0.0], np.pi)
        d2 = rotation_about_axis([1.0, -1.0, 0.0], np.pi)
        syms += [d1, d2]
    if yaw_deg:
        Rz = _rz(yaw_deg)
        mesh.apply_transform(
            np.block([[Rz, np.zeros((3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]])
        )
        syms = [Rz @ S @ Rz.T for S in syms]
    return mesh, syms, []


def _bottle(
    size, c: float, *, exponent: float, neck: Sequence[tuple[float, float, float, float, float]]
) -> _Design:
    A, B = size[0] / 2.0, size[1] / 2.0
    z0 = -size[2] / 2.0
    sections = [(z0, A - c, B - c, exponent, 0.0), (z0 + c, A, B, exponent, 0.0)]
    sections += [(z, a, b, e, x) for z, a, b, e, x in neck]
    return _z_loft(sections), [], []


def _mustard(size, c: float) -> _Design:
    A, B, z1 = size[0] / 2.0, size[1] / 2.0, size[2] / 2.0
    neck = [
        (25.0, A * 0.98, B * 0.98, 2.6, 0.0),
        (48.0, A * 0.78, B * 0.85, 2.4, 4.0),
        (62.0, 20.0, 19.0, 2.0, 12.0),
        (65.0, 17.0, 17.0, 2.0, 12.0),
        (80.0, 17.0, 17.0, 2.0, 12.0),
        (83.0, 10.0, 10.0, 2.0, 12.0),
        (88.0, 5.0, 5.0, 2.0, 12.0),
        (z1, 2.0, 2.0, 2.0, 12.0),
    ]
    return _bottle(size, c, exponent=2.6, neck=neck)


def _bleach(size, c: float) -> _Design:
    A, B, z1 = size[0] / 2.0, size[1] / 2.0, size[2] / 2.0
    neck = [
        (40.0, A, B, 3.5, 0.0),
        (70.0, A * 0.75, B * 0.8, 3.0, 10.0),
        (85.0, 16.0, 16.0, 2.0, 22.0),
        (95.0, 16.0, 16.0, 2.0, 22.0),
        (97.0, 19.0, 19.0, 2.0, 22.0),
        (z1, 19.0, 19.0, 2.0, 22.0),
    ]
    return _bottle(size, c, exponent=3.5, neck=neck)


def _potted_meat(size, c: float) -> _Design:
    A, B = size[0] / 2.0, size[1] / 2.0
    z0, z1 = -size[2] / 2.0, size[2] / 2.0
    e = 4.0
    sections = [
        (z0, A - c, B - c, e, 0.0),
        (z0 + c, A, B, e, 0.0),
        (z1 - c, A, B, e, 0.0),
        (z1, A - c, B - c, e, 0.0),
        (z1, A - c - 2.0, B - c - 2.0, e, 0.0),
        (z1 - 2.0, A - c - 4.0, B - c - 4.0, e, 0.0),
    ]
    return _z_loft(sections), [_rz(180.0)], []


def _bowl(size, _p: float) -> _Design:
    R = (size[0] + size[1]) / 4.0
    h2 = size[2] / 2.0
    t = np.linspace(0.0, np.pi / 2.0, 12)
    outer = [
        (44.0 + (R - 44.0) * np.sin(a), -h2 + 6.0 + (2 * h2 - 6.0) * (1 - np.cos(a))) for a in t
    ]
    inner = [
        (41.0 + (R - 3.0 - 41.0) * np.sin(a), -h2 + 9.0 + (2 * h2 - 9.0) * (1 - np.cos(a)))
        for a in t[::-1]
    ]
    prof = [
        (0.0, -h2),
        (38.0, -h2),
        (40.0, -h2 + 4.0),
        *outer,
        (R - 3.0, h2),
        *inner[1:],
        (0.0, -h2 + 9.0),
    ]
    return _revolve(prof), [], [_Z]


def _handle_path(
    theta: np.ndarray, rho_a: float, rho_b: float, a_rho: float, zc: float, az: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Handle centreline in the (rho, z) half plane from (rho_b, zc - az) out and back to
    (rho_a, zc + az), leaving and entering the wall horizontally; returns rho, z and the in-plane
    unit normal (rho, z components)."""
    s = np.sin(theta)
    rho = rho_a * (1 + s) / 2 + rho_b * (1 - s) / 2 + a_rho * np.cos(theta)
    z = zc + az * s
    drho = (rho_a - rho_b) * np.cos(theta) / 2 - a_rho * s
    dz = az * np.cos(theta)
    nrm = np.hypot(drho, dz)
    return rho, z, np.column_stack([dz / nrm, -drho / nrm])


def _handle(
    direction_deg: float, rho_a, rho_b, a_rho, zc, az, half_lateral, half_normal
) -> trimesh.Trimesh:
    theta = np.linspace(-np.pi / 2.0, np.pi / 2.0, 33)
    rho, z, nrz = _handle_path(theta, rho_a, rho_b, a_rho, zc, az)
    u = np.array([np.cos(np.radians(direction_deg)), np.sin(np.radians(direction_deg)), 0.0])
    lat = np.array([-u[1], u[0], 0.0])
    centres = rho[:, None] * u + z[:, None] * np.array([0.0, 0.0, 1.0])
    normals = nrz[:, 0:1] * u + nrz[:, 1:2] * np.array([0.0, 0.0, 1.0])
    k = len(theta)
    return _sweep(
        centres, normals, np.tile(lat, (k, 1)), np.full(k, half_normal), np.full(k, half_lateral)
    )


def _mug(size, az: float) -> _Design:
    Rm = size[1] / 2.0
    h2 = size[2] / 2.0
    body = _revolve(
        [
            (0.0, -h2),
            (Rm - 2.0, -h2),
            (Rm, -h2 + 2.0),
            (Rm, h2),
            (Rm - 5.0, h2),
            (Rm - 5.0, -h2 + 7.0),
            (0.0, -h2 + 7.0),
        ]
    )
    hn = 5.0
    reach = size[0] - size[1]  # how far the handle sticks out of the body
    rc = Rm - 2.5
    handle = _handle(0.0, rc, rc, reach + 2.5 - hn, 0.0, az, 7.0, hn)
    return _union([body, handle]), [], []


def _pitcher_radius(z: np.ndarray, z0: float, z1: float, r_bottom: float) -> np.ndarray:
    # quadratic through (z0, r_bottom), (zb, 65) with zero slope there, then down to (z1, 42)
    zb = -25.0
    rb, rt = 65.0, 42.0
    below = rb - (rb - r_bottom) * ((zb - z) / (zb - z0)) ** 2
    above = rb - (rb - rt) * ((z - zb) / (z1 - zb)) ** 2
    return np.where(z < zb, below, above)


def _pitcher(size, r_bottom: float) -> _Design:
    z0, z1 = -size[2] / 2.0, size[2] / 2.0
    zs = np.linspace(z0, z1, 25)
    r = _pitcher_radius(zs, z0, z1, r_bottom)
    wall = 4.0
    zi = zs[zs >= z0 + 8.0][::-1]
    ri = _pitcher_radius(zi, z0, z1, r_bottom) - wall
    prof = [(0.0, z0), *zip(r, zs, strict=True), *zip(ri, zi, strict=True), (0.0, z0 + 8.0)]
    body = _revolve(prof)
    za, zb_ = 100.0, -10.0
    rho_a = float(_pitcher_radius(np.array(za), z0, z1, r_bottom)) - 2.0
    rho_b = float(_pitcher_radius(np.array(zb_), z0, z1, r_bottom)) - 2.0
    handle = _handle(222.0, rho_a, rho_b, 52.0, (za + zb_) / 2.0, (za - zb_) / 2.0, 9.0, 6.0)
    return _union([body, handle]), [], []


def _banana(size, yaw_deg: float) -> _Design:
    rmax = size[2] / 2.0
    L, sag = 190.0, 45.0
    Rc = (L * L / 4.0 + sag * sag) / (2.0 * sag)
    half = np.arcsin(L / 2.0 / Rc)
    u = np.linspace(0.0, 1.0, 41)
    alpha = -half + 2.0 * half * u
    centres = np.column_stack(
        [Rc * np.cos(alpha) - Rc + sag / 2.0, Rc * np.sin(alpha), np.zeros_like(u)]
    )
    normals = np.column_stack([np.cos(alpha), np.sin(alpha), np.zeros_like(u)])
    # blossom end (u = 0) tapers to a point, stem end (u = 1) ends in a short stalk
    r = rmax * np.sin(np.pi * np.clip(u, 0.0, 1.0) ** 0.8) ** 0.6
    r = np.maximum(r, 3.0)
    stalk = u > 0.9
    r[stalk] = np.maximum(4.5, r[stalk] * 0.6)
    mesh = _sweep(centres, normals, np.tile([0.0, 0.0, 1.0], (len(u), 1)), r, r, n=24)
    Rz = _rz(yaw_deg)
    T = np.eye(4)
    T[:3, :3] = Rz
    mesh.apply_transform(T)
    return mesh, [], []


def _drill(size, xb: float) -> _Design:
    hx, hy, hz = size[0] / 2.0, size[1] / 2.0, size[2] / 2.0
    yb = hy - hz
    t = np.linspace(0.0, 2.0 * np.pi, 32, endpoint=False)
    barrel_prof = [
        (-hx, 12.0),
        (-hx + 7.0, 21.0),
        (-hx + 14.0, 26.0),
        (-hx + 22.0, hz),
        (45.0, hz),
        (45.0, 20.0),
        (50.0, 20.0),
        (hx, 12.0),
    ]
    rings = [
        np.column_stack([np.full(32, x), yb + r * np.cos(t), r * np.sin(t)]) for x, r in barrel_prof
    ]
    barrel = _loft(rings)
    handle = _rounded_box([28.0, 104.0, 32.0], 6.0)
    handle.apply_translation([-42.0, -5.0, 0.0])
    battery = _rounded_box([80.0, 28.7, 2 * hz - 10.0], 5.0)
    battery.apply_translation([xb, -hy + 19.35, 0.0])
    trigger = _rounded_box([8.0, 12.0, 12.0], 2.0)
    trigger.apply_translation([-18.0, 28.0, 0.0])
    return _union([barrel, handle, battery, trigger]), [], []


def _scissors(size, tip_x: float) -> _Design:
    h2 = size[1] / 2.0
    blade_a = shapely.geometry.Polygon(
        [(-7.0, -5.0), (7.0, -5.0), (tip_x + 1.5, h2), (tip_x - 1.5, h2 - 2.0)]
    )
    blade_b = shapely.geometry.Polygon(
        [(-6.0, -5.0), (8.0, -3.0), (tip_x + 4.0, h2 - 3.0), (tip_x + 1.5, h2 - 1.0)]
    )
    ring_l = _ellipse_poly(-28.0, -70.0, 20.0, 30.0).difference(
        _ellipse_poly(-28.0, -70.0, 12.0, 21.0)
    )
    # the rings stay 8 mm apart: a narrower gap is bridged by any smoothing reconstruction
    ring_r = _ellipse_poly(24.0, -h2 + 28.77, 24.0, 28.77).difference(
        _ellipse_poly(24.0, -h2 + 28.77, 15.5, 20.0)
    )
    shank_l = shapely.geometry.LineString([(0.0, -5.0), (-22.0, -45.0)]).buffer(6.0)
    shank_r = shapely.geometry.LineString([(0.0, -5.0), (18.0, -48.0)]).buffer(6.0)
    handles = shapely.union_all([ring_l, ring_r, shank_l, shank_r])
    blades = shapely.union_all([blade_a, blade_b])
    assert isinstance(blades, shapely.geometry.Polygon)  # they overlap at the pivot: one piece
    parts = [_extrude(blades, 4.0), _extrude(shapely.geometry.Point(0.0, 0.0).buffer(9.0), 8.0)]
    parts += [_extrude(g, size[2]) for g in getattr(handles, "geoms", [handles])]
    return _union(parts), [], []


def _clamp_design(
    half_x: float,
    half_y: float,
    thick: float,
    arm_thick: float,
    xh: float,
    w: float,
    pivot_r: float,
) -> trimesh.Trimesh:
    """Spring clamp outline, mirror-symmetric in x, long along y; extruded centred on z.

    The two arms meet at the jaw and are joined through the pivot by a cross bar (the spring's
    axle), so the clamp is one connected body with the thick pivot disc on the bar.
    """
    jaw_y = half_y - 12.0
    arms = []
    for sgn in (1.0, -1.0):
        arms.append(
            shapely.geometry.LineString(
                [(sgn * 8.0, jaw_y), (sgn * (half_x - w), 12.0), (sgn * xh, -half_y + w)]
            ).buffer(w)
        )
    jaw = shapely.geometry.box(-12.0, jaw_y - 10.0, 12.0, half_y)
    bar = shapely.geometry.box(-(half_x - w), 12.0 - 0.8 * w, half_x - w, 12.0 + 0.8 * w)
    outline = shapely.union_all([*arms, jaw, bar])
    assert isinstance(outline, shapely.geometry.Polygon), outline.geom_type  # one piece
    pivot = shapely.geometry.Point(0.0, 12.0).buffer(pivot_r, quad_segs=16)
    return _union([_extrude(outline, arm_thick), _extrude(pivot, thick)])


def _large_clamp(size, xh: float) -> _Design:
    mesh = _clamp_design(size[0] / 2.0, size[1] / 2.0, size[2], 20.0, xh, 7.0, 18.0)
    return mesh, [_ry(180.0)], []


def _xl_clamp(size, xh: float) -> _Design:
    # designed long along y, then turned so the long axis is x (its symmetry axis follows)
    mesh = _clamp_design(size[1] / 2.0, size[0] / 2.0, size[2], 22.0, xh, 7.6, 22.0)
    T = np.eye(4)
    T[:3, :3] = _rz(90.0)
    mesh.apply_transform(T)
    return mesh, [_rx(180.0)], []


def _marker(size, tip: float) -> _Design:
    a, b = size[0] / 2.0, size[2] / 2.0
    y0, y1 = -size[1] / 2.0, size[1] / 2.0
    t = np.linspace(0.0, 2.0 * np.pi, 48, endpoint=False)
    prof = [(y0, 0.8), (y0 + 1.5, 1.0), (40.0, 1.0), (48.0, 0.55), (55.0, 0.35), (y1, tip)]
    rings = [
        np.column_stack([s * a * np.cos(t), np.full(48, y), s * b * np.sin(t)]) for y, s in prof
    ]
    return _loft(rings), [_ry(180.0)], []


@dataclass(frozen=True)
class _Recipe:
    build: Callable[[tuple[float, float, float], float], _Design]
    param: str
    lo: float
    hi: float
    description: str
    iso_xy: bool = False
    """Scale x and y together (keeps rotational symmetry about z exact)."""
    diameter_mm: Callable[[tuple[float, float, float], float], float] | None = None
    """Closed-form diameter of the design (skips building meshes while solving the parameter)."""


_RECIPES: dict[int, _Recipe] = {
    1: _Recipe(
        functools.partial(_can, recess_top=True, recess_bottom=False),
        "rim_chamfer_mm",
        0.2,
        8.0,
        "can with a recessed lid",
        True,
    ),
    2: _Recipe(
        _rounded_box_design,
        "edge_radius_mm",
        0.5,
        20.0,
        "box with rounded edges",
        diameter_mm=_rounded_box_diameter,
    ),
    3: _Recipe(
        _rounded_box_design,
        "edge_radius_mm",
        0.5,
        15.0,
        "box with rounded edges",
        diameter_mm=_rounded_box_diameter,
    ),
    4: _Recipe(
        functools.partial(_can, recess_top=True, recess_bottom=True),
        "rim_chamfer_mm",
        0.2,
        8.0,
        "can with recessed ends",
        True,
    ),
    5: _Recipe(
        _mustard, "bottom_chamfer_mm", 0.5, 25.0, "oval bottle with an off-centre cap and nozzle"
    ),
    6: _Recipe(
        functools.partial(_can, recess_top=True, recess_bottom=False),
        "rim_chamfer_mm",
        0.2,
        10.0,
        "flat can with a recessed lid",
        True,
    ),
    7: _Recipe(
        functools.partial(_rounded_box_design, yaw_deg=30.0),
        "edge_radius_mm",
        1.0,
        8.0,
        "flat box turned 30 deg in the model frame",
        diameter_mm=functools.partial(_rounded_box_diameter, yaw_deg=30.0),
    ),
    8: _Recipe(
        functools.partial(_rounded_box_design, yaw_deg=12.0),
        "edge_radius_mm",
        1.0,
        8.0,
        "flat box turned 12 deg in the model frame",
        diameter_mm=functools.partial(_rounded_box_diameter, yaw_deg=12.0),
    ),
    9: _Recipe(
        _potted_meat, "rim_chamfer_mm", 0.2, 15.0, "rounded-rectangle can with a recessed lid"
    ),
    10: _Recipe(_banana, "yaw_deg", 5.0, 40.0, "curved tapered tube with a stalk"),
    11: _Recipe(_pitcher, "bottom_radius_mm", 30.0, 62.0, "bellied hollow jug with a handle"),
    12: _Recipe(
        _bleach, "bottom_chamfer_mm", 0.5, 35.0, "boxy bottle with an off-centre neck and cap"
    ),
    13: _Recipe(_bowl, "none", 0.0, 0.0, "thin-walled bowl on a foot", True),
    14: _Recipe(_mug, "handle_half_height_mm", 12.0, 33.0, "hollow mug with a handle"),
    15: _Recipe(
        _drill, "battery_x_mm", -40.0, 5.0, "barrel, chuck, grip, trigger and battery pack"
    ),
    16: _Recipe(
        functools.partial(_rounded_box_design, square=True),
        "edge_radius_mm",
        0.5,
        30.0,
        "square prism with rounded edges",
        True,
        diameter_mm=functools.partial(_rounded_box_diameter, square=True),
    ),
    17: _Recipe(
        _scissors, "blade_tip_x_mm", -20.0, 15.0, "thin blades, pivot and two finger rings"
    ),
    18: _Recipe(_marker, "tip_scale", 0.05, 0.9, "elliptic pen body with a conical tip"),
    19: _Recipe(
        _large_clamp,
        "handle_end_x_mm",
        0.0,
        40.0,
        "spring clamp: arms joined at the jaw and by a pivot bar",
    ),
    20: _Recipe(
        _xl_clamp,
        "handle_end_x_mm",
        0.0,
        60.0,
        "large spring clamp: arms joined at the jaw and by a pivot bar",
    ),
    21: _Recipe(
        _rounded_box_design,
        "edge_radius_mm",
        0.5,
        15.0,
        "foam block with rounded edges",
        diameter_mm=_rounded_box_diameter,
    ),
}


def _finalize(mesh: trimesh.Trimesh, size_mm: Sequence[float], *, iso_xy: bool) -> trimesh.Trimesh:
    """Centre the bounding box on the origin; scale it to ``size_mm`` (x, y together if asked)."""
    m = mesh.copy()
    lo, hi = m.bounds
    m.apply_translation(-(lo + hi) / 2.0)
    ext = hi - lo
    s = np.asarray(size_mm, dtype=np.float64) / ext
    if iso_xy:
        s[0] = s[1] = (s[0] + s[1]) / 2.0
    m.apply_transform(np.diag([s[0], s[1], s[2], 1.0]))
    return m


def _make(recipe: _Recipe, fig: RealFigures, p: float) -> tuple[trimesh.Trimesh, _Design]:
    design = recipe.build(fig.size_mm, p)
    return _finalize(design[0], fig.size_mm, iso_xy=recipe.iso_xy), design


def _unit_xyz(axis: ArrayLike) -> tuple[float, float, float]:
    """``axis`` (3,) scaled to unit length."""
    a = np.asarray(axis)
    x, y, z = (float(v) for v in a / np.linalg.norm(a))
    return (x, y, z)


@functools.lru_cache(maxsize=32)
def build_proxy(obj_id: int) -> ProxyObject:
    """The proxy of YCB-V object ``obj_id`` (1-21); deterministic, cached per process."""
    if obj_id not in _RECIPES:
        raise ValueError(f"obj_id must be one of 1..21 (YCB-V), got {obj_id!r}")
    fig, recipe = _FIGURES[obj_id], _RECIPES[obj_id]
    target = fig.diameter_mm
    p = recipe.lo
    if recipe.hi > recipe.lo:

        def gap(x: float) -> float:
            if recipe.diameter_mm is not None:
                return recipe.diameter_mm(fig.size_mm, x) - target
            return proxy_diameter_m(_make(recipe, fig, x)[0].vertices) - target

        g_lo, g_hi = gap(recipe.lo), gap(recipe.hi)
        if g_lo * g_hi < 0:
            p = float(brentq(gap, recipe.lo, recipe.hi, xtol=2e-3 * (recipe.hi - recipe.lo)))
        else:  # the closest the family gets (the diameter has a floor inside the bracket)
            res = minimize_scalar(
                lambda x: abs(gap(x)), bounds=(recipe.lo, recipe.hi), method="bounded"
            )
            p = float(res.x)
            log.debug(
                "object %d: no exact diameter match; closest at %s = %.4g", obj_id, recipe.param, p
            )
    mesh_mm, (_, disc, cont) = _make(recipe, fig, p)
    if not mesh_mm.is_watertight:
        raise RuntimeError(f"proxy of object {obj_id} ({fig.name}) is not watertight")
    mesh_m = mesh_mm.copy()
    mesh_m.apply_scale(1e-3)
    syms = np.zeros((len(disc), 4, 4))
    for i, S in enumerate(disc):
        syms[i, :3, :3] = S
        syms[i, 3, 3] = 1.0
    axes = tuple(_unit_xyz(a) for a in cont)
    return ProxyObject(
        obj_id=obj_id,
        name=fig.name,
        mesh=mesh_m,
        symmetries_discrete=syms,
        symmetries_continuous=axes,
        description=recipe.description,
        shape_parameter=(recipe.param, round(p, 6)),
    )


def build_proxies(obj_ids: Sequence[int] | None = None) -> dict[int, ProxyObject]:
    """Proxies of ``obj_ids`` (default: all 21), keyed by id."""
    ids = [f.obj_id for f in YCBV_OBJECTS] if obj_ids is None else list(obj_ids)
    return {i: build_proxy(i) for i in ids}


def symmetry_deviation_m(
    mesh: trimesh.Trimesh, R: np.ndarray, *, n_points: int = 2000, seed: int = 0
) -> float:
    """How far (metres) the surface moves off itself under rotation ``R`` about the origin.

    Samples ``n_points`` surface points (seeded), rotates them and returns the largest distance to
    the original surface (0 for a true symmetry, up to tessellation).
    """
    pts, _ = sample_surface(mesh, n_points, seed=seed)
    moved = pts @ np.asarray(R, dtype=np.float64).T
    return float(np.max(point_to_surface_m(moved, mesh)))
