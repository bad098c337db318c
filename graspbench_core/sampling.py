"""Antipodal grasp sampling on an object mesh at its canonical pose (vectorised, ray-cast).

Algorithm (one batch, every step a numpy array operation over the batch):

1. **Surface points** ``p1``, area-weighted and uniform inside each triangle, with the outward
   face normal ``n1`` of their triangle (degenerate faces are never sampled).
2. **Opposite contacts**: a ray from ``p1`` along the inward normal ``d = -n1`` (started
   ``tol.ray_offset_m`` inside), followed hit after hit (embree through ``embreex`` when installed,
   trimesh's own ray tracer otherwise). Every hit ``p2`` where the ray *leaves* the material
   (hit normal along ``d``) up to the first one beyond ``max_width_m`` forms a contact pair with
   ``p1``: on a mug the first exit is the inner wall (a rim / wall grasp), the second the far
   outer wall (a grasp around the body). A ray that never leaves the material ->
   ``no_opposite_hit`` (open meshes, flipped normals).
3. **Width** ``w = |p2 - p1|`` must satisfy ``min_width_m <= w <= max_width_m`` (both bounds) ->
   else ``width_too_small`` / ``width_too_large``.
4. **Friction cone**: with the grasp axis ``a = d``, the finger at ``p1`` pushes along ``+a`` and
   must lie inside the cone about the inward normal ``-n1``; the finger at ``p2`` pushes along
   ``-a`` and must lie inside the cone about ``-n2``: ``angle(a, -n1) <= atan(mu)`` and
   ``angle(a, n2) <= atan(mu)`` -> else ``friction_cone``.
5. **Poses**: ``n_rotations`` approach directions per contact pair, evenly spaced about the grasp
   axis with a random phase. Gripper frame (``graspbench_core.grippers``): ``+x = a`` (closing
   axis, from contact 0 to contact 1), ``+z`` the approach direction (perpendicular to ``+x``),
   ``+y = z × x``, TCP at the contact midpoint.
6. **Optional collision pre-filter** (``collision_free=True``; off by default). As in the paper,
   candidates are *not* filtered by default: a pose whose palm or fingers are inside the object
   is a candidate that the physics trial's kinematic approach check ends as ``collision``
   (PROTOCOL.md, "Grasp library"). With the filter on, the cheap checks below drop those poses
   (the physics trial still does the exact check):

   - ``palm_collision``: the palm is a box in the gripper frame, ``|x| <= palm_half_x``,
     ``|y| <= palm_half_y``, from its front face at ``z = -palm_depth_m`` back to the URDF base
     origin at ``z = -tcp_offset_m`` (the spec's ``palm_depth_m``, ``palm_half_x_m``,
     ``palm_half_y_m``: measured on the real models; the generated approximate models are built
     with exactly this palm, :mod:`graspbench_core.grippers`). A pose is
     rejected when the centre of the front face or the base origin lies inside the object (a ray
     from the point along ``+z`` whose first surface crossing *leaves* the object started inside
     it), or when the surface crosses one of the six lines of the face's 3 x 3 grid (edges and
     midlines).
   - ``finger_collision``: each open finger is rods parallel to ``z`` across its pad (centre,
     edges and at most :data:`FINGER_ROD_SPACING_M` apart; the spec's ``finger_half_width_m``)
     from the palm face to the TCP plane, at its open position
     ``width / 2 + finger_clearance_m`` from the TCP along ``±x`` (clamped to ``max_width_m / 2``;
     the physics trial opens to the width plus a margin); a rod that meets the surface would hit
     the object on the way in.

**Three-finger grippers** (``kinova_3f``, ``robotiq_3f``) are used in their pinch configuration,
which the gripper registry's models follow (``grippers.py``, tested on both sides): the single
finger (thumb) closes on contact 0 at ``-x``, the two other fingers sit side by side at
``y = ±finger_spacing_m / 2`` and close together on the ``+x`` side (contact 1). The antipodal
pair on the ``x`` axis through the TCP is the line of action of the thumb against the resultant
of the two fingers, with the 3F model's width limits (thumb-to-finger distance). A pose is kept
only if the surface under *each* of the two fingers supports it (else ``three_finger_support``):
a ray along ``-x`` from each finger's fully open position (``max_width_m`` from the thumb
contact) must meet a surface that faces the finger (outward normal ``n·x > 0``) at a
thumb-to-finger distance inside ``[min_width_m, max_width_m]``, and the two fingers together must
push against the thumb inside the friction cone (``angle(n_a + n_b, x) <= atan(mu)``; on a
cylinder the two oblique contacts cancel sideways). The finger spacings are the fingertip
spacings of the models (the spec's ``finger_spacing_m``).

Counts (``GraspSet.counts``): ``surface_points`` sampled, of which ``no_opposite_hit`` had no exit;
``pairs`` (point, exit) considered, rejected for ``width_too_small``, ``width_too_large``,
``friction_cone`` (first failing test, in that order); ``poses`` = valid pairs × ``n_rotations``,
rejected for ``three_finger_support``, ``palm_collision``, ``finger_collision`` (first failing test,
in that order); ``kept`` returned; ``surplus`` valid poses dropped because ``n_candidates`` was
reached.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Literal

import numpy as np
import trimesh
from numpy.typing import NDArray

from .grasps import GraspSet
from .grippers import GripperSpec, get_gripper
from .meshes import (
    check_mesh,
    load_object_mesh,
    mesh_content_hash,
    mesh_name,
    require_physical_mesh,
)
from .tolerances import tol

__all__ = [
    "PAIR_REJECT_REASONS",
    "POSE_REJECT_REASONS",
    "NoCandidatesError",
    "resolve_gripper",
    "sample_antipodal_grasps",
]

log = logging.getLogger(__name__)

PAIR_REJECT_REASONS: tuple[str, ...] = (
    "no_opposite_hit",
    "width_too_small",
    "width_too_large",
    "friction_cone",
)
"""Reasons a surface point (``no_opposite_hit``) or a contact pair (the others) is rejected, in
the order they are tested."""

POSE_REJECT_REASONS: tuple[str, ...] = (
    "three_finger_support",
    "palm_collision",
    "finger_collision",
)
"""Reasons a gripper pose of a valid pair is rejected, in the order they are tested."""

FINGER_ROD_SPACING_M = 0.01
"""Largest distance along ``y`` between two neighbouring rods of the finger check (a surface
that passes between rods is not seen; wide pads get more than three rods)."""

_SAMPLER_VERSION = 3


class NoCandidatesError(ValueError):
    """The sampler found no candidate at all (the object does not fit the gripper's opening, or
    no surface pair is antipodal). ``counts`` says why; ``params`` are the sampling parameters."""

    def __init__(self, message: str, *, counts: dict[str, int], params: dict) -> None:
        super().__init__(message)
        self.counts = counts
        self.params = params


_MIN_BATCH = 256
_MAX_BATCH = 65536


class _Rays:
    """First-hit ray casting on one mesh; returns hit distance and the hit face's unit normal.

    Directions must be unit vectors. Uses an embree scene (``embreex``) when installed, else
    trimesh's own ray tracer. Hit distances are recomputed in float64 on the hit face's plane.
    """

    def __init__(self, mesh: trimesh.Trimesh, v0: NDArray, normals: NDArray) -> None:
        self.v0 = v0
        self.normals = normals
        self._scene = None
        try:
            # imported as a module: to a type checker `from embreex import rtcore_scene` is the
            # package's module __getattr__, a str (the submodule is compiled, without stubs)
            import embreex.rtcore_scene as rtcore_scene
            from embreex.mesh_construction import TriangleMesh
        except ImportError:  # pragma: no cover - embreex is a dependency on x86_64
            from trimesh.ray.ray_triangle import RayMeshIntersector

            self._intersector = RayMeshIntersector(mesh)
            self.backend = "trimesh"
            return
        # embree works in float32: shift and scale the mesh to ~100 units, as trimesh does
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        self._origin = vertices.min(axis=0)
        self._scale = 100.0 / max(float(np.ptp(vertices, axis=0).max()), 1e-300)
        self._scene = rtcore_scene.EmbreeScene()
        TriangleMesh(
            scene=self._scene,
            vertices=((vertices - self._origin) * self._scale).astype(np.float32),
            indices=np.asarray(mesh.faces, dtype=np.int32),
        )
        self.backend = "embree"

    def _first_triangle(self, origins: NDArray, directions: NDArray) -> NDArray[np.int64]:
        if self._scene is None:  # pragma: no cover
            return np.asarray(self._intersector.intersects_first(origins, directions))
        o = ((origins - self._origin) * self._scale).astype(np.float32)
        return np.asarray(self._scene.run(o, directions.astype(np.float32)), dtype=np.int64)

    def first_hit(
        self, origins: NDArray[np.float64], directions: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(M,) distance (``inf`` where nothing is hit) and (M, 3) normal of the face hit."""
        m = len(origins)
        t = np.full(m, np.inf)
        n = np.zeros((m, 3))
        if m == 0:
            return t, n
        tri = self._first_triangle(origins, directions)
        hit = np.flatnonzero(tri >= 0)
        if len(hit) == 0:
            return t, n
        nh = self.normals[tri[hit]]
        denom = np.einsum("ij,ij->i", directions[hit], nh)
        num = np.einsum("ij,ij->i", self.v0[tri[hit]] - origins[hit], nh)
        ok = np.abs(denom) > tol.ray_parallel_cos  # degenerate faces have a zero normal
        th = np.full(len(hit), np.inf)
        th[ok] = num[ok] / denom[ok]
        th[th < 0.0] = np.inf
        t[hit] = th
        n[hit] = nh
        return t, n

    def exits(
        self,
        origins: NDArray[np.float64],
        directions: NDArray[np.float64],
        *,
        max_dist: float,
        step: float,
        max_hits: int = 16,
    ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
        """Every point where ray ``i`` leaves the material (hit normal along the ray).

        Follows each ray hit after hit (restarting ``step`` past each hit) until it escapes, has
        travelled beyond ``max_dist`` (the first exit beyond it is still reported) or after
        ``max_hits`` hits. Returns ``(ray index, distance, outward normal)`` per exit, ordered by
        ray, then by distance.
        """
        live = np.arange(len(origins))
        o = np.array(origins, dtype=np.float64)
        travelled = np.zeros(len(origins))
        out_i, out_t, out_n = [], [], []
        for _ in range(max_hits):
            if len(live) == 0:
                break
            t, n = self.first_hit(o[live], directions[live])
            hit = np.isfinite(t)
            live, t, n = live[hit], t[hit], n[hit]
            dist = travelled[live] + t
            is_exit = np.einsum("ij,ij->i", n, directions[live]) > 0.0
            out_i.append(live[is_exit])
            out_t.append(dist[is_exit])
            out_n.append(n[is_exit])
            # an exit beyond max_dist ends the ray; so does passing max_dist at all
            go_on = dist < max_dist
            live, t = live[go_on], t[go_on]
            o[live] += (t + step)[:, None] * directions[live]
            travelled[live] += t + step
        if not out_i:
            return np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, 3))
        idx = np.concatenate(out_i)
        dist = np.concatenate(out_t)
        normals = np.concatenate(out_n)
        order = np.lexsort((dist, idx))
        return idx[order], dist[order], normals[order]


def _face_geometry(mesh: trimesh.Trimesh) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    tri = np.asarray(mesh.triangles, dtype=np.float64)
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(cross, axis=1)
    scale = float(np.max(mesh.extents)) if len(mesh.vertices) else 0.0
    good = norm > 2.0 * (scale * tol.degenerate_face_rel) ** 2
    normals = np.zeros_like(cross)
    normals[good] = cross[good] / norm[good, None]
    areas = np.where(good, 0.5 * norm, 0.0)
    return tri, normals, areas, good


def _perpendicular_basis(a: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
    """Two unit vectors ``u, v`` with ``(a, u, v)`` a right-handed orthonormal frame."""
    pick = np.argmin(np.abs(a), axis=1)
    e = np.zeros_like(a)
    e[np.arange(len(a)), pick] = 1.0
    u = np.cross(a, e)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(a, u)
    return u, v


def resolve_gripper(
    gripper: str | GripperSpec, *, grippers_dir: str | Path | None = None
) -> GripperSpec:
    """``gripper`` itself if it is a spec, else ``get_gripper(gripper)``.

    ``grippers_dir`` is passed on as ``get_gripper(..., grippers_dir=...)``.
    """
    if isinstance(gripper, GripperSpec):
        return gripper
    return get_gripper(gripper, grippers_dir=grippers_dir)


def sample_antipodal_grasps(
    mesh: trimesh.Trimesh | str | Path,
    gripper: str | GripperSpec,
    *,
    n_candidates: int = 5000,
    seed: int | np.random.Generator | None = 0,
    mu: float = 0.5,
    n_rotations: int = 8,
    palm_depth_m: float | None = None,
    palm_half_extents_m: tuple[float, float] | None = None,
    finger_clearance_m: float = 0.005,
    finger_half_width_m: float | None = None,
    finger_spacing_m: float | None = None,
    max_surface_points: int | None = None,
    mesh_units: Literal["mm", "m"] = "mm",
    mesh_source: str = "",
    grippers_dir: str | Path | None = None,
    collision_free: bool = False,
) -> GraspSet:
    """Sample up to ``n_candidates`` antipodal grasp poses ``T_o2g`` of ``gripper`` on ``mesh``.

    Parameters
    ----------
    mesh
        The object mesh in metres at its canonical pose (object frame), or a mesh file that is
        read with :func:`graspbench_core.meshes.load_object_mesh` in ``mesh_units`` (BOP: mm).
    gripper
        A registry name (``graspbench_core.grippers.GRIPPER_NAMES``) or a :class:`GripperSpec`.
    n_candidates
        How many poses to return; fewer (with a warning) when ``max_surface_points`` are used up.
    seed
        An int seed or a ``numpy.random.Generator``: the same seed gives an identical set.
    mu
        Friction coefficient of the friction cone (half-angle ``atan(mu)``).
    n_rotations
        Approach directions per contact pair, evenly spaced about the grasp axis.
    palm_depth_m
        Distance behind the TCP (along ``-z``) of the palm's front face, which must not be inside
        the object; the finger rods start there. Default: the spec's ``palm_depth_m`` (its
        ``tcp_offset_m`` when that is 0).
    palm_half_extents_m
        ``(half_x, half_y)`` of the palm face; default the spec's ``(palm_half_x_m,
        palm_half_y_m)``.
    finger_clearance_m
        How far beyond each contact the open fingers are placed for the finger-rod check.
    finger_half_width_m
        Half width of a finger pad along ``y``: each finger is checked with rods at its centre and
        both edges; default the spec's ``finger_half_width_m``.
    finger_spacing_m
        Spacing of the two side-by-side fingers of a three-finger gripper; default the spec's
        ``finger_spacing_m``.
    max_surface_points
        Upper bound on the surface points drawn; default ``max(20_000, 40 * n_candidates)``.
    mesh_units
        Units of ``mesh`` when it is a file path.
    mesh_source
        Provenance string stored in the result (default: the path when ``mesh`` is one).
    grippers_dir
        Gripper asset folder passed to ``get_gripper`` when ``gripper`` is a name.
    collision_free
        Drop poses whose palm or open fingers are inside the object (``palm_collision``,
        ``finger_collision``). Default False: the paper's candidates, where such poses stay and
        end as ``collision`` in the trial. Recorded as ``params["collision_free"]``.

    Returns
    -------
    GraspSet
        ``T_o2g`` (N, 4, 4), ``width_m`` (N,), ``contacts_m`` (N, 2, 3), with the seed, the
        parameters and the counts by rejection reason (see the module docstring). The grasps come
        in a seeded random order, so any prefix is a fair subsample.

    Raises
    ------
    ValueError
        Bad parameters, a mesh without faces / surface area / finite vertices, or a mesh on which
        no candidate at all can be found (the message lists the rejection counts).
    """
    if isinstance(mesh, (str, Path)):
        mesh_source = mesh_source or str(mesh)
        mesh = load_object_mesh(mesh, file_units=mesh_units)
    if not isinstance(mesh, trimesh.Trimesh):
        raise ValueError(f"mesh: expected a trimesh.Trimesh or a mesh file, got {type(mesh)}")
    name = mesh_source or "mesh (given as a Trimesh)"
    require_physical_mesh(mesh, where=mesh_name(mesh, name))
    spec = resolve_gripper(gripper, grippers_dir=grippers_dir)
    if n_candidates < 1:
        raise ValueError(f"n_candidates must be >= 1, got {n_candidates}")
    if not (math.isfinite(mu) and mu > 0):
        raise ValueError(f"mu must be a positive friction coefficient, got {mu}")
    if n_rotations < 1:
        raise ValueError(f"n_rotations must be >= 1, got {n_rotations}")
    if not (0 < spec.min_width_m <= spec.max_width_m):
        raise ValueError(
            f"gripper {spec.name}: opening range must satisfy 0 < min_width_m <= max_width_m, got "
            f"[{spec.min_width_m}, {spec.max_width_m}]"
        )
    if finger_clearance_m < 0:
        raise ValueError(f"finger_clearance_m must be >= 0, got {finger_clearance_m}")
    spec_depth_m = spec.palm_depth_m if spec.palm_depth_m > 0 else spec.tcp_offset_m
    depth_m = float(spec_depth_m if palm_depth_m is None else palm_depth_m)
    half_x, half_y = (
        (spec.palm_half_x_m, spec.palm_half_y_m)
        if palm_half_extents_m is None
        else palm_half_extents_m
    )
    half_x, half_y = float(half_x), float(half_y)
    if not depth_m > 0:
        raise ValueError(f"palm_depth_m must be > 0, got {depth_m}")
    if half_x < 0 or half_y < 0:
        raise ValueError(f"palm_half_extents_m must be >= 0, got {(half_x, half_y)}")
    base_depth_m = max(depth_m, float(spec.tcp_offset_m))
    finger_half_y = float(
        spec.finger_half_width_m if finger_half_width_m is None else finger_half_width_m
    )
    if finger_half_y < 0:
        raise ValueError(f"finger_half_width_m must be >= 0, got {finger_half_y}")
    three_finger = spec.n_fingers == 3
    spacing_m = 0.0
    if three_finger:
        spacing_m = float(spec.finger_spacing_m if finger_spacing_m is None else finger_spacing_m)
        if not spacing_m > 0:
            raise ValueError(
                f"gripper {spec.name} has 3 fingers but no finger spacing: give "
                f"finger_spacing_m (or a spec with finger_spacing_m > 0), got {spacing_m}"
            )
    elif spec.n_fingers != 2:
        raise ValueError(f"gripper {spec.name}: n_fingers must be 2 or 3, got {spec.n_fingers}")
    max_points = int(max_surface_points or max(20_000, 40 * n_candidates))

    if len(mesh.faces) == 0:
        raise ValueError(f"{name}: mesh has no faces, no grasp can be sampled")
    if not np.all(np.isfinite(mesh.vertices)):
        raise ValueError(f"{name}: mesh has NaN or inf vertex coordinates")
    tri, face_n, areas, _ = _face_geometry(mesh)
    total_area = float(areas.sum())
    if not total_area > 0:
        raise ValueError(
            f"{name}: mesh has no surface area (all {len(mesh.faces)} faces degenerate)"
        )
    problems = check_mesh(mesh).problems()  # quiet on open / flat meshes

    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    rays = _Rays(mesh, tri[:, 0], face_n)
    cum_area = np.cumsum(areas)
    cos_cone = 1.0 / math.sqrt(1.0 + mu * mu)  # cos(atan(mu))
    w_min, w_max = float(spec.min_width_m), float(spec.max_width_m)
    eps = float(tol.ray_offset_m)
    counts = dict.fromkeys(
        (
            "surface_points",
            "no_opposite_hit",
            "pairs",
            *PAIR_REJECT_REASONS[1:],
            "poses",
            *POSE_REJECT_REASONS,
            "kept",
            "surplus",
        ),
        0,
    )
    out_T: list[NDArray] = []
    out_w: list[NDArray] = []
    out_c: list[NDArray] = []
    n_kept = 0
    batch = int(np.clip(2 * math.ceil(n_candidates / n_rotations), _MIN_BATCH, _MAX_BATCH))
    while n_kept < n_candidates and counts["surface_points"] < max_points:
        m = min(batch, max_points - counts["surface_points"])
        counts["surface_points"] += m
        # 1. area-weighted surface points, uniform in each triangle
        face = np.searchsorted(cum_area, rng.random(m) * total_area, side="right")
        face = np.minimum(face, len(areas) - 1)
        r1, r2, phase = rng.random((3, m))
        s = np.sqrt(r1)
        t3 = tri[face]
        p1 = (1.0 - s)[:, None] * t3[:, 0] + (s * (1.0 - r2))[:, None] * t3[:, 1]
        p1 += (s * r2)[:, None] * t3[:, 2]
        n1 = face_n[face]
        d = -n1
        # 2. opposite contacts: every place the inward ray leaves the material, up to w_max
        pt, width, n2 = rays.exits(p1 + eps * d, d, max_dist=w_max, step=eps)
        width += eps
        counts["no_opposite_hit"] += m - len(np.unique(pt))
        counts["pairs"] += len(pt)
        dp, n1p = d[pt], n1[pt]
        # 3-4. width (both bounds) and friction cone at both contacts
        small = width < w_min
        large = ~small & (width > w_max)
        in_range = ~small & ~large
        cone_ok = (np.einsum("ij,ij->i", dp, -n1p) >= cos_cone) & (
            np.einsum("ij,ij->i", dp, n2) >= cos_cone
        )
        valid = in_range & cone_ok
        counts["width_too_small"] += int(np.count_nonzero(small))
        counts["width_too_large"] += int(np.count_nonzero(large))
        counts["friction_cone"] += int(np.count_nonzero(in_range & ~cone_ok))
        k = np.flatnonzero(valid)
        pk = pt[k]
        if len(k):
            T, w, c = _poses_for_pairs(
                rays,
                p1[pk],
                d[pk],
                width[k],
                phase[pk],
                n_rotations=n_rotations,
                depth_m=depth_m,
                base_depth_m=base_depth_m,
                palm_half_m=(half_x, half_y),
                finger_half_y_m=finger_half_y,
                clearance_m=finger_clearance_m,
                w_min=w_min,
                w_max=w_max,
                cos_cone=cos_cone,
                spacing_m=spacing_m if three_finger else None,
                counts=counts,
                collision_free=collision_free,
            )
            take = min(len(w), n_candidates - n_kept)
            counts["surplus"] += len(w) - take
            out_T.append(T[:take])
            out_w.append(w[:take])
            out_c.append(c[:take])
            n_kept += take
        # deterministic adaptive batch size: aim at the remaining need with a 20% margin
        yield_per_point = n_kept / counts["surface_points"]
        remaining = n_candidates - n_kept
        want = remaining / max(yield_per_point, 1e-3) * 1.2
        batch = int(np.clip(math.ceil(want), _MIN_BATCH, _MAX_BATCH))
    counts["kept"] = n_kept
    if problems:
        # warn when the defects may have cost candidates, else note it at info level
        level = (
            logging.WARNING if counts["no_opposite_hit"] or n_kept < n_candidates else logging.INFO
        )
        log.log(
            level,
            "%s: %s; antipodal sampling may find fewer candidates (rays escape through holes, "
            "degenerate faces are skipped): %d of %d surface points had no opposite hit",
            name,
            "; ".join(problems),
            counts["no_opposite_hit"],
            counts["surface_points"],
        )
    rejected = ", ".join(f"{r} {counts[r]}" for r in (*PAIR_REJECT_REASONS, *POSE_REJECT_REASONS))
    if 0 < n_kept < n_candidates:
        log.warning(
            "%s: only %d of %d candidates for gripper %s after %d surface points (rejected: %s)",
            name,
            n_kept,
            n_candidates,
            spec.name,
            counts["surface_points"],
            rejected,
        )
    log.debug("%s / %s: sampling counts %s (ray backend %s)", name, spec.name, counts, rays.backend)
    params: dict[str, float | int | str | None] = {
        "sampler": "antipodal",
        "sampler_version": _SAMPLER_VERSION,
        "collision_free": bool(collision_free),
        "n_candidates": int(n_candidates),
        "mu": float(mu),
        "n_rotations": int(n_rotations),
        "palm_depth_m": depth_m,
        "palm_half_x_m": half_x,
        "palm_half_y_m": half_y,
        "base_depth_m": base_depth_m,
        "finger_clearance_m": float(finger_clearance_m),
        "finger_half_width_m": finger_half_y,
        "finger_spacing_m": spacing_m if three_finger else None,
        "min_width_m": w_min,
        "max_width_m": w_max,
        "tcp_offset_m": float(spec.tcp_offset_m),
        "n_fingers": int(spec.n_fingers),
        "max_surface_points": max_points,
        "ray_offset_m": eps,
        "ray_backend": rays.backend,
    }
    if n_kept == 0:
        raise NoCandidatesError(
            f"{name}: no antipodal grasp candidate for gripper {spec.name} (opening "
            f"{w_min:.4g}-{w_max:.4g} m, mu {mu}) in {counts['surface_points']} surface points; "
            f"rejected: {rejected}",
            counts=counts,
            params=params,
        )
    # seeded shuffle: any prefix is a fair sample (poses are generated pair by pair)
    order = rng.permutation(n_kept)
    return GraspSet(
        T_o2g=np.concatenate(out_T)[order],
        width_m=np.concatenate(out_w)[order],
        contacts_m=np.concatenate(out_c)[order],
        gripper=spec.name,
        mesh_hash=mesh_content_hash(mesh),
        seed=None if isinstance(seed, np.random.Generator) else seed,
        params=params,
        counts=counts,
        mesh_source=mesh_source,
        gripper_model_source=spec.model_source,
        gripper_urdf_hash=spec.urdf_hash,
    )


def _poses_for_pairs(
    rays: _Rays,
    p1: NDArray[np.float64],
    a: NDArray[np.float64],
    width: NDArray[np.float64],
    phase: NDArray[np.float64],
    *,
    n_rotations: int,
    depth_m: float,
    base_depth_m: float,
    palm_half_m: tuple[float, float],
    finger_half_y_m: float,
    clearance_m: float,
    w_min: float,
    w_max: float,
    cos_cone: float,
    spacing_m: float | None,
    counts: dict[str, int],
    collision_free: bool,
) -> tuple[NDArray, NDArray, NDArray]:
    """Poses of the valid pairs (``n_rotations`` each, pair-major order); with
    ``collision_free`` the palm and finger pre-filters drop poses inside the object."""
    k = len(p1)
    r = n_rotations
    tcp = p1 + 0.5 * width[:, None] * a
    u, v = _perpendicular_basis(a)
    theta = 2.0 * np.pi * (phase[:, None] + np.arange(r)[None, :] / r)  # (k, r)
    z = np.cos(theta)[..., None] * u[:, None, :] + np.sin(theta)[..., None] * v[:, None, :]
    z = z.reshape(k * r, 3)
    x = np.repeat(a, r, axis=0)
    y = np.cross(z, x)
    c = np.repeat(tcp, r, axis=0)
    w = np.repeat(width, r)
    p1r = np.repeat(p1, r, axis=0)
    counts["poses"] += k * r
    # all pose data in one (M, 16) array, compacted after every test (one copy) so later,
    # costlier tests see only the survivors; the named entries are column views
    data = np.hstack([x, y, z, c, p1r, w[:, None]])
    cols = {"x": slice(0, 3), "y": slice(3, 6), "z": slice(6, 9), "c": slice(9, 12)}
    cols |= {"p1": slice(12, 15), "w": 15}

    class _View:
        def __getitem__(self, key: str) -> NDArray:
            return data[:, cols[key]]

    P = _View()

    def reject(bad: NDArray[np.bool_], reason: str) -> None:
        nonlocal data
        counts[reason] += int(np.count_nonzero(bad))
        if bad.any():
            data = data[~bad]

    def dot(u_: NDArray, v_: NDArray) -> NDArray:
        return np.einsum("ij,ij->i", u_, v_)

    if spacing_m is not None:
        # two side-by-side fingers on +x (the thumb closes on contact 0 at -x): each needs a
        # surface facing it within the opening range, and together they must push against the
        # thumb inside the friction cone
        x, y = P["x"], P["y"]
        thumb = P["p1"]
        ok = np.ones(len(x), dtype=bool)
        n_sum = np.zeros((len(x), 3))
        for sign in (-1.0, 1.0):
            t, n = rays.first_hit(thumb + w_max * x + (sign * 0.5 * spacing_m) * y, -x)
            ok &= np.isfinite(t) & (w_max - t >= w_min) & (dot(n, x) > 0)
            n_sum += n
        n_norm = np.linalg.norm(n_sum, axis=1)
        ok &= dot(n_sum, x) >= cos_cone * np.maximum(n_norm, 1e-300)
        reject(~ok, "three_finger_support")

    if not collision_free:
        return _pose_arrays(P["x"], P["y"], P["z"], P["c"], P["p1"], P["w"])
    # palm box: the base origin and the front-face grid points must be outside the object (a ray
    # from a point along +z whose first surface crossing leaves the object started inside it)
    hx, hy = palm_half_m
    # (the face's other grid points are implied: if one is inside while the centre is not, the
    # surface crosses a grid line between them)
    points = [(0.0, 0.0, depth_m), (0.0, 0.0, base_depth_m)]
    for gx, gy, gz in dict.fromkeys(points):
        if len(P["c"]) == 0:
            break
        x, y, z = P["x"], P["y"], P["z"]
        t, n = rays.first_hit(P["c"] + gx * x + gy * y - gz * z, z)
        reject(np.isfinite(t) & (dot(n, z) > 0.0), "palm_collision")
    # ... and no surface may cross the front face along its six grid lines
    lines = [((-hx, gy), (1.0, 0.0), 2.0 * hx) for gy in (-hy, 0.0, hy)]
    lines += [((gx, -hy), (0.0, 1.0), 2.0 * hy) for gx in (-hx, 0.0, hx)]
    for (ox, oy), (dx, dy), length in lines:
        if len(P["c"]) == 0 or length <= 0:
            continue
        x, y, z = P["x"], P["y"], P["z"]
        t, _ = rays.first_hit(P["c"] + ox * x + oy * y - depth_m * z, dx * x + dy * y)
        reject(t < length, "palm_collision")

    # open finger rods (pad centre first, then its edges) from the palm face to the TCP plane
    if spacing_m is None:
        fingers = [(-1.0, 0.0), (1.0, 0.0)]
    else:
        fingers = [(-1.0, 0.0), (1.0, -0.5 * spacing_m), (1.0, 0.5 * spacing_m)]
    # rods at most FINGER_ROD_SPACING_M apart across the pad: centre and edges first
    n_side = math.ceil(finger_half_y_m / FINGER_ROD_SPACING_M) if finger_half_y_m > 0 else 0
    offsets = [finger_half_y_m * k / n_side for k in range(1, n_side + 1)] if n_side else []
    pad_y = [0.0, *(o * s for o in reversed(offsets) for s in (-1.0, 1.0))]
    for dy in pad_y:
        for sx, fy in fingers:
            if len(P["c"]) == 0:
                break
            x, y, z = P["x"], P["y"], P["z"]
            half_open = np.minimum(0.5 * P["w"] + clearance_m, 0.5 * w_max)
            base = P["c"] + (sx * half_open)[:, None] * x + (fy + dy) * y - depth_m * z
            t, _ = rays.first_hit(base, z)
            reject(t < depth_m, "finger_collision")

    return _pose_arrays(P["x"], P["y"], P["z"], P["c"], P["p1"], P["w"])


def _pose_arrays(
    x: NDArray, y: NDArray, z: NDArray, tcp: NDArray, p1: NDArray, w: NDArray
) -> tuple[NDArray, NDArray, NDArray]:
    """``T_o2g`` (M, 4, 4), widths (M,) and contacts (M, 2, 3) from the pose columns."""
    T = np.zeros((len(x), 4, 4))
    T[:, :3, 0] = x
    T[:, :3, 1] = y
    T[:, :3, 2] = z
    T[:, :3, 3] = tcp
    T[:, 3, 3] = 1.0
    contacts = np.stack([p1, p1 + w[:, None] * x], axis=1)
    return T, w.copy(), contacts
