"""Synthetic reconstructions: the GT proxy degraded by an artifact profile per method family.

The paper compares eight reconstruction methods. Their real meshes are not available, so the demo
imitates each family's typical failure modes on the GT proxy:

- NeRF-style density fields (``instant-ngp``, ``nerfacto``): high-frequency surface noise,
  floaters (small blobs in free space), concavities partly filled, thin parts lost, scale bias.
- Neural SDFs (``neuralangelo``, ``bakedsdf``, ``volsdf``, ``monosdf``, ``unisurf``): smooth,
  watertight surfaces, over-smoothed edges to different degrees, cavities and handle holes
  filled by the weaker ones, small scale bias.
- Photogrammetry (``realitycapture``): accurate, a little fine noise.

The SDF-style profiles work on a signed-distance grid of the GT (distance transforms of the
voxelised mesh), apply the artifacts there and extract the surface with marching cubes, so every
reconstruction is a closed surface, like the meshes these methods export. Everything here is
**synthetic**; no real reconstruction is involved. Meshes are in metres, in the GT model frame.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import cast

import mcubes
import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy import ndimage

from ..meshes import simplify_arrays
from ..surface_distance import sample_surface
from .layout import METHODS

__all__ = [
    "METHODS",
    "PROFILES",
    "ArtifactProfile",
    "reconstruct",
    "reconstruct_all",
    "wall_thickness_mm",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ArtifactProfile:
    """How one method family degrades a GT mesh (lengths in millimetres)."""

    method: str
    family: str
    """``nerf``, ``neural-sdf`` or ``photogrammetry``."""
    description: str
    smooth_mm: float = 0.0
    """Gaussian blur of the signed distance field (rounds edges, shrinks thin tips)."""
    noise_mm: float = 0.0
    """RMS amplitude of the surface noise."""
    noise_wavelength_mm: float = 10.0
    """Typical wavelength of the surface noise."""
    hole_fill_mm: float = 0.0
    """Morphological closing radius: fills gaps and handle holes narrower than twice this."""
    cavity_fill_mm: float = 0.0
    """Cavities are filled beyond this depth from their opening, measured through the cavity
    (the unseen bottom of a cup is filled, from the bottom up; 0: not filled at all)."""
    thin_loss_mm: float = 0.0
    """Morphological opening radius: parts thinner than twice this disappear."""
    scale_bias: float = 0.0
    """Relative scale error of the whole reconstruction (0.01 = 1 % too large)."""
    n_floaters: int = 0
    """Small blobs floating near the surface."""
    max_inward_mm: float = np.inf
    """The surface never retreats more than this inside the GT's (high-fidelity methods keep
    thin walls whole: smoothing and noise would otherwise perforate a 3 mm wall)."""
    keeps_thin_walls: bool = False
    """High fidelity: the SDF grid resolves the object's thin walls and the surface retreats at
    most ``max_inward_mm`` (walls stay whole; the genus is kept)."""
    chamfer_median_mm: tuple[float, float] = (0.0, np.inf)
    """Intended range of the median (over the 21 objects) symmetric Chamfer distance to the GT."""
    chamfer_max_mm: float = np.inf
    """Intended upper bound of every object's Chamfer distance."""


PROFILES: dict[str, ArtifactProfile] = {
    p.method: p
    for p in (
        ArtifactProfile(
            "instant-ngp",
            "nerf",
            "density field: strong high-frequency noise, many floaters, cavities partly filled, "
            "thin parts lost, +1.5 % scale",
            smooth_mm=0.5,
            noise_mm=2.0,
            noise_wavelength_mm=10.0,
            cavity_fill_mm=18.0,
            thin_loss_mm=2.2,
            scale_bias=0.015,
            n_floaters=10,
            chamfer_median_mm=(1.3, 3.0),
            chamfer_max_mm=14.0,
        ),
        ArtifactProfile(
            "nerfacto",
            "nerf",
            "density field: noise, floaters, thin parts lost, -1 % scale",
            smooth_mm=0.8,
            noise_mm=1.1,
            noise_wavelength_mm=8.0,
            cavity_fill_mm=25.0,
            thin_loss_mm=2.0,
            scale_bias=-0.01,
            n_floaters=6,
            chamfer_median_mm=(1.7, 3.3),
            chamfer_max_mm=20.0,
        ),
        ArtifactProfile(
            "neuralangelo",
            "neural-sdf",
            "neural SDF, high fidelity: slightly rounded edges, +0.3 % scale",
            smooth_mm=1.0,
            noise_mm=0.15,
            noise_wavelength_mm=12.0,
            scale_bias=0.003,
            max_inward_mm=0.6,
            keeps_thin_walls=True,
            chamfer_median_mm=(0.4, 1.0),
            chamfer_max_mm=1.5,
        ),
        ArtifactProfile(
            "unisurf",
            "neural-sdf",
            "occupancy field: heavy over-smoothing, cavities and handle holes filled, thin parts "
            "lost, +2 % scale",
            smooth_mm=3.5,
            noise_mm=0.4,
            noise_wavelength_mm=20.0,
            hole_fill_mm=7.0,
            cavity_fill_mm=6.0,
            thin_loss_mm=3.0,
            scale_bias=0.02,
            chamfer_median_mm=(1.6, 3.2),
            chamfer_max_mm=9.0,
        ),
        ArtifactProfile(
            "monosdf",
            "neural-sdf",
            "SDF with monocular priors: over-smoothing, handle holes and cavities partly filled, "
            "thin parts thinned, +1 % scale",
            smooth_mm=2.5,
            noise_mm=0.3,
            noise_wavelength_mm=15.0,
            hole_fill_mm=5.0,
            cavity_fill_mm=12.0,
            thin_loss_mm=1.5,
            scale_bias=0.01,
            chamfer_median_mm=(1.2, 2.5),
            chamfer_max_mm=7.0,
        ),
        ArtifactProfile(
            "bakedsdf",
            "neural-sdf",
            "baked SDF: mild smoothing and fine noise, deep cavities partly filled, -0.5 % scale",
            smooth_mm=1.5,
            noise_mm=0.35,
            noise_wavelength_mm=5.0,
            cavity_fill_mm=35.0,
            scale_bias=-0.005,
            max_inward_mm=0.6,
            keeps_thin_walls=True,
            chamfer_median_mm=(0.45, 1.1),
            chamfer_max_mm=4.0,
        ),
        ArtifactProfile(
            "volsdf",
            "neural-sdf",
            "volume-rendered SDF: over-smoothing, narrow gaps filled, -0.8 % scale",
            smooth_mm=2.2,
            noise_mm=0.25,
            noise_wavelength_mm=12.0,
            hole_fill_mm=3.0,
            cavity_fill_mm=25.0,
            scale_bias=-0.008,
            chamfer_median_mm=(0.7, 1.6),
            chamfer_max_mm=4.0,
        ),
        ArtifactProfile(
            "realitycapture",
            "photogrammetry",
            "photogrammetry: accurate, fine surface noise, +0.2 % scale",
            noise_mm=0.35,
            noise_wavelength_mm=4.0,
            scale_bias=0.002,
            chamfer_median_mm=(0.1, 0.5),
            chamfer_max_mm=1.0,
        ),
    )
}

_TARGET_VOXELS = 90_000
_PAD_MM = 24.0
_FINE_PAD_MM = 8.0
"""Padding of the thin-wall grid: its profiles only blur (<= 1.5 mm) and add noise."""
_WALL_SAMPLES = 2000
_WALL_PERCENTILE = 5.0
_VOXELS_PER_WALL = 2.0
"""The grid pitch is at most the thin-wall thickness over this: the voxelised GT keeps every
wall at least two voxels thick (a coarser grid perforates a 3 mm bowl wall)."""
_MAX_FACES = 6000


def _noise_params(rng: np.random.Generator, rms_mm: float, wavelength_mm: float, k: int = 24):
    dirs = rng.normal(size=(k, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    freq = (2.0 * np.pi / wavelength_mm) * rng.uniform(0.6, 1.4, size=k)
    phase = rng.uniform(0.0, 2.0 * np.pi, size=k)
    return dirs * freq[:, None], phase, rms_mm * np.sqrt(2.0 / k)


def _noise(
    points_mm: np.ndarray, rng: np.random.Generator, *, rms_mm: float, wavelength_mm: float
) -> np.ndarray:
    """Smooth random field (random Fourier features), RMS ``rms_mm``, at ``points_mm`` (N, 3)."""
    w, phase, amp = _noise_params(rng, rms_mm, wavelength_mm)
    return np.sin(points_mm @ w.T + phase) @ np.full(len(phase), amp)


def _noise_grid(
    axes: list[np.ndarray], rng: np.random.Generator, *, rms_mm: float, wavelength_mm: float
) -> np.ndarray:
    """The same field as :func:`_noise` on the grid ``axes`` (separable: no per-voxel sine)."""
    w, phase, amp = _noise_params(rng, rms_mm, wavelength_mm)
    out = np.zeros([len(a) for a in axes])
    for wk, ph in zip(w, phase, strict=True):
        ex = np.exp(1j * (axes[0] * wk[0] + ph))
        ey = np.exp(1j * axes[1] * wk[1])
        ez = np.exp(1j * axes[2] * wk[2])
        out += np.imag(ex[:, None, None] * ey[None, :, None] * ez[None, None, :])
    return out * amp


@dataclass
class _Grid:
    axes_mm: list[np.ndarray]
    pitch_mm: float
    sdf_mm: np.ndarray
    """Signed distance, positive outside."""
    cavity_depth_mm: np.ndarray
    """Inside the convex hull but outside the object: distance from the hull's outside through
    the free space (how deep in a cavity), capped at ``_CAVITY_DEPTH_CAP_MM``; 0 elsewhere."""


def _occupancy(mesh_mm: trimesh.Trimesh, axes: list[np.ndarray]) -> np.ndarray:
    """Inside/outside of grid points by ray parity along +z, one ray per (x, y) column."""
    X, Y = np.meshgrid(axes[0], axes[1], indexing="ij")
    z0 = axes[2][0] - 1.0
    origins = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, z0)])
    dirs = np.tile([0.0, 0.0, 1.0], (len(origins), 1))
    loc, idx_ray, _ = mesh_mm.ray.intersects_location(origins, dirs, multiple_hits=True)
    nz = len(axes[2])
    toggle = np.zeros((len(origins), nz + 1), dtype=np.int32)
    k = np.clip(np.ceil((loc[:, 2] - axes[2][0]) / (axes[2][1] - axes[2][0])).astype(int), 0, nz)
    np.add.at(toggle, (idx_ray, k), 1)
    inside = (np.cumsum(toggle, axis=1)[:, :nz] % 2).astype(bool)
    bad = np.flatnonzero(np.bincount(idx_ray, minlength=len(origins)) % 2)
    if len(bad):  # a ray grazed an edge: decide those columns point by point
        P = np.stack(
            [
                np.repeat(origins[bad, 0], nz),
                np.repeat(origins[bad, 1], nz),
                np.tile(axes[2], len(bad)),
            ],
            axis=1,
        )
        inside[bad] = mesh_mm.contains(P).reshape(len(bad), nz)
    return inside.reshape(len(axes[0]), len(axes[1]), nz)


def wall_thickness_mm(mesh_mm: trimesh.Trimesh, *, percentile: float = _WALL_PERCENTILE) -> float:
    """Thickness (mm) of the thin walls of a closed mesh (mm): the ``percentile`` of the local
    thickness, measured by a ray from surface samples (seeded) inward along the normal to the
    opposite surface. A 3 mm bowl wall gives 3; a solid box gives its smallest size."""
    pts, fid = sample_surface(mesh_mm, _WALL_SAMPLES, seed=0)
    nrm = mesh_mm.face_normals[fid]
    loc, idx, _ = mesh_mm.ray.intersects_location(pts - 1e-3 * nrm, -nrm, multiple_hits=False)
    depth = np.full(len(pts), np.inf)
    depth[idx] = np.linalg.norm(loc - pts[idx], axis=1)
    return float(np.percentile(depth, percentile))


def _grid_spec(mesh_mm: trimesh.Trimesh, *, thin_walls: bool) -> tuple[float, float]:
    """(pitch, padding) of the SDF grid, mm: ~``_TARGET_VOXELS`` voxels with ``_PAD_MM`` of
    free space around (room for floaters and closings), at least 8 voxels across the thinnest
    size. With ``thin_walls`` (profiles without floaters or closings) also at least
    ``_VOXELS_PER_WALL`` voxels across the thin walls, with ``_FINE_PAD_MM`` of padding (when
    that is much finer than the coarse grid; else the coarse grid serves both)."""
    ext = mesh_mm.extents
    vol = float(np.prod(ext + 2 * _PAD_MM))
    pitch = float(np.clip((vol / _TARGET_VOXELS) ** (1.0 / 3.0), 0.8, 3.5))
    pitch = min(pitch, float(np.min(ext)) / 8.0)
    if thin_walls:
        fine = wall_thickness_mm(mesh_mm) / _VOXELS_PER_WALL
        if fine < 0.85 * pitch:
            return fine, _FINE_PAD_MM
    return pitch, _PAD_MM


def _grid(mesh_mm: trimesh.Trimesh, pitch: float, pad: float) -> _Grid:
    lo, hi = mesh_mm.bounds
    # an irrational offset keeps the column rays off the vertices of regular meshes
    axes = [np.arange(lo[i] - pad + 0.1372 * pitch, hi[i] + pad, pitch) for i in range(3)]
    axes[1] = axes[1] + 0.0719 * pitch
    occ = _occupancy(mesh_mm, axes)
    vol_occ = occ.sum() * pitch**3
    if abs(vol_occ - mesh_mm.volume) > 0.15 * mesh_mm.volume + 4 * pitch**3:
        log.debug(
            "ray-parity voxelisation off (%.0f vs %.0f mm^3); using contains()",
            vol_occ,
            mesh_mm.volume,
        )
        P = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        occ = mesh_mm.contains(P).reshape(occ.shape)
    d_in = ndimage.distance_transform_edt(occ)
    d_out = ndimage.distance_transform_edt(~occ)
    sdf = np.where(occ, -(d_in - 0.5), d_out - 0.5) * pitch
    hull_occ = _occupancy(mesh_mm.convex_hull, axes) | occ
    return _Grid(axes, pitch, sdf, _cavity_depth(hull_occ, occ, pitch))


_CAVITY_DEPTH_CAP_MM = 40.0
"""Cavity depths are measured up to this (more than any profile's ``cavity_fill_mm``)."""


def _cavity_depth(hull_occ: np.ndarray, occ: np.ndarray, pitch: float) -> np.ndarray:
    """Geodesic depth (mm) of each cavity voxel (in the hull, not in the object) from the free
    space outside the hull.

    Breadth-first through the cavity voxels (18-neighbourhood) from the outside: the bottom of
    a cup is as deep as the cup, not as far as its nearest side wall. Voxels deeper than
    ``_CAVITY_DEPTH_CAP_MM`` (or closed off) get the cap plus one pitch; 0 outside cavities.
    """
    cavity = hull_occ & ~occ
    depth = np.zeros(cavity.shape)
    if not cavity.any():
        return depth
    depth[cavity] = _CAVITY_DEPTH_CAP_MM + pitch
    idx = np.argwhere(cavity)
    lo, hi = np.maximum(idx.min(axis=0) - 1, 0), np.minimum(idx.max(axis=0) + 2, cavity.shape)
    box = tuple(slice(int(a), int(b)) for a, b in zip(lo, hi, strict=True))
    cav, sub = cavity[box], depth[box]  # sub is a view: filled in place
    reached = ~hull_occ[box]  # the seeds: outside the hull
    step = ndimage.generate_binary_structure(3, 2)
    for k in range(1, int(np.ceil(_CAVITY_DEPTH_CAP_MM / pitch)) + 1):
        front = ndimage.binary_dilation(reached, structure=step) & cav & ~reached
        if not front.any():
            break
        sub[front] = (k - 0.5) * pitch
        reached |= front
    return depth


def _closing(sdf: np.ndarray, r_mm: float, pitch: float) -> np.ndarray:
    D = sdf <= r_mm
    return np.where(
        D,
        r_mm - ndimage.distance_transform_edt(D) * pitch,
        r_mm + ndimage.distance_transform_edt(~D) * pitch,
    )


def _opening(sdf: np.ndarray, r_mm: float, pitch: float) -> np.ndarray:
    E = sdf <= -r_mm
    if not E.any():
        return sdf
    return np.where(
        E,
        -r_mm - ndimage.distance_transform_edt(E) * pitch,
        ndimage.distance_transform_edt(~E) * pitch - r_mm,
    )


def _simplify(mesh: trimesh.Trimesh, max_faces: int) -> trimesh.Trimesh:
    if len(mesh.faces) <= 2 * max_faces:
        return mesh
    v, f = simplify_arrays(
        mesh.vertices.astype(np.float32),
        mesh.faces.astype(np.int64),
        target_reduction=1.0 - max_faces / len(mesh.faces),
    )
    out = trimesh.Trimesh(v.astype(np.float64), f, process=True)
    return out if out.is_watertight else mesh


def _floaters(
    mesh_mm: trimesh.Trimesh, rng: np.random.Generator, n: int, pitch: float
) -> list[tuple[np.ndarray, float]]:
    pts, fid = sample_surface(mesh_mm, n, seed=int(rng.integers(2**31)))
    nrm = mesh_mm.face_normals[fid]
    off = rng.uniform(5.0, 14.0, size=n)
    rad = rng.uniform(1.3 * pitch, 2.2 * pitch, size=n)
    return [(p + d * q, r) for p, q, d, r in zip(pts, nrm, off, rad, strict=True)]


def _sdf_reconstruction(
    mesh_mm: trimesh.Trimesh, grid: _Grid, prof: ArtifactProfile, rng: np.random.Generator
) -> trimesh.Trimesh:
    h = grid.pitch_mm
    sdf = grid.sdf_mm.copy()
    if prof.cavity_fill_mm > 0:
        cavity = grid.cavity_depth_mm > 0
        sdf = np.where(cavity, np.minimum(sdf, prof.cavity_fill_mm - grid.cavity_depth_mm), sdf)
    if prof.hole_fill_mm > 0:
        sdf = _closing(sdf, prof.hole_fill_mm, h)
    if prof.thin_loss_mm > 0:
        opened = _opening(sdf, prof.thin_loss_mm, h)
        if (opened <= 0).sum() > 0.5 * (sdf <= 0).sum():  # never erase most of the object
            sdf = opened
    sdf = ndimage.gaussian_filter(sdf, sigma=max(0.6, prof.smooth_mm / h))
    ax = grid.axes_mm
    origin = np.array([a[0] for a in ax])
    if prof.noise_mm > 0:
        sdf = sdf + _noise_grid(
            ax, rng, rms_mm=prof.noise_mm, wavelength_mm=prof.noise_wavelength_mm
        )
    if np.isfinite(prof.max_inward_mm):
        sdf = np.minimum(sdf, grid.sdf_mm + prof.max_inward_mm)
    for c, r in _floaters(mesh_mm, rng, prof.n_floaters, h) if prof.n_floaters else []:
        lo = np.maximum(((c - r - 2 * h - origin) / h).astype(int), 0)
        hi = np.minimum(((c + r + 2 * h - origin) / h).astype(int) + 1, sdf.shape)
        sl = tuple(slice(int(a), int(b)) for a, b in zip(lo, hi, strict=True))
        sub = np.stack(
            np.meshgrid(*[x[s_] for x, s_ in zip(ax, sl, strict=True)], indexing="ij"), axis=-1
        )
        sdf[sl] = np.minimum(sdf[sl], np.linalg.norm(sub - c, axis=-1) - r)
    sdf[0, :, :] = sdf[-1, :, :] = sdf[:, 0, :] = sdf[:, -1, :] = sdf[:, :, 0] = sdf[:, :, -1] = h
    v, f = mcubes.marching_cubes(-sdf, 0.0)
    out = trimesh.Trimesh(origin + v * h, f, process=True)
    if out.volume < 0:
        out.invert()
    return _simplify(out, _MAX_FACES)


def _mesh_reconstruction(
    mesh_mm: trimesh.Trimesh, prof: ArtifactProfile, rng: np.random.Generator
) -> trimesh.Trimesh:
    v, f = mesh_mm.vertices, mesh_mm.faces
    while len(f) * 4 <= 2 * _MAX_FACES:  # enough vertices for the noise to show
        # subdivide is unannotated; without return_index it returns these two
        v, f = cast("tuple[NDArray[np.float64], NDArray[np.int64]]", trimesh.remesh.subdivide(v, f))
    m = trimesh.Trimesh(v, f, process=True)
    disp = _noise(m.vertices, rng, rms_mm=prof.noise_mm, wavelength_mm=prof.noise_wavelength_mm)
    m.vertices = m.vertices + m.vertex_normals * disp[:, None]
    return m


def reconstruct_all(
    mesh_m: trimesh.Trimesh, *, seed: int, methods: tuple[str, ...] = METHODS
) -> dict[str, trimesh.Trimesh]:
    """Synthetic reconstructions of ``mesh_m`` (metres) by each method's artifact profile.

    Returns ``{method: mesh}`` in metres, in the GT model frame. Deterministic for the same mesh,
    methods and seed; every mesh is a closed (watertight) surface. The GT's distance grid is
    computed once per grid pitch and shared by the SDF-style profiles (the profiles that keep
    thin walls use a grid fine enough for the object's walls, the others a coarser one).
    """
    unknown = [m for m in methods if m not in PROFILES]
    if unknown:
        raise ValueError(
            f"unknown reconstruction method(s) {unknown}; expected some of {', '.join(METHODS)}"
        )
    mesh_mm = mesh_m.copy()
    mesh_mm.apply_scale(1000.0)
    grids: dict[tuple[float, float], _Grid] = {}
    out = {}
    for method in methods:
        prof = PROFILES[method]
        rng = np.random.default_rng([seed, METHODS.index(method)])
        if prof.family == "photogrammetry":
            rec = _mesh_reconstruction(mesh_mm, prof, rng)
        else:
            # only the profiles that keep thin walls pay for a grid fine enough to resolve them
            spec = _grid_spec(mesh_mm, thin_walls=prof.keeps_thin_walls)
            if spec not in grids:
                grids[spec] = _grid(mesh_mm, *spec)
            rec = _sdf_reconstruction(mesh_mm, grids[spec], prof, rng)
        rec.apply_scale((1.0 + prof.scale_bias) / 1000.0)
        out[method] = rec
    return out


def reconstruct(mesh_m: trimesh.Trimesh, method: str, *, seed: int) -> trimesh.Trimesh:
    """One synthetic reconstruction (see :func:`reconstruct_all`), metres."""
    return reconstruct_all(mesh_m, seed=seed, methods=(method,))[method]
