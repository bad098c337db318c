"""The PyBullet world of one (object, gripper): built once, reset between trials.

- The object's collision shape is a convex decomposition of its mesh (V-HACD through
  ``pybullet.vhacd``), computed once and cached on disk by :func:`meshes.mesh_content_hash`
  (``$GRASPBENCH_CACHE/vhacd/<hash>.obj``). A convex mesh is used as its own single hull.
  V-HACD's hulls come from a voxel grid and stand 2-4 mm proud of the scan (the physical object
  would be that much bigger than the mesh grasps are planned on), so each hull is refitted: it
  becomes the convex hull of the mesh's own vertices that lie inside it. The union of the
  refitted hulls has the mesh's exact extents and every vertex of the mesh.
- The gripper is loaded once (:func:`grippers.pybullet_model.load_gripper`) with a fixed mount
  constraint that drives it (free-floating gripper, no arm, no ground plane).
- :meth:`PhysicsWorld.reset` restores the state saved right after building
  (``restoreState``, ~10-30 us) and then poses the bodies: no reload between trials.

Only the physical object lives here: the estimated object of the inspector is a display-only
visual and never enters batch physics.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import sys
import tempfile
import threading
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as pb
import trimesh
from numpy.typing import NDArray

from .atomic import atomic_path, atomic_write_text
from .cache import cache_dir
from .grippers import GripperSpec
from .grippers.pybullet_model import GripperModel, load_gripper
from .meshes import mesh_content_hash, mesh_name, require_physical_mesh, simplify_arrays
from .transforms import make_transform, matrix_to_quat_xyzw, quat_xyzw_to_matrix

__all__ = [
    "PhysicsParams",
    "PhysicsWorld",
    "clear_world_cache",
    "convex_decomposition",
    "get_world",
    "refit_hulls",
]

log = logging.getLogger(__name__)

VHACD_INPUT_FACES = 3000
"""Meshes are decimated to about this many faces before V-HACD (16k-face scans take 3-70 s
otherwise; the decomposition of the decimated mesh is within a millimetre of the scan's)."""
VHACD_PARAMS = {"resolution": 50000, "depth": 8, "maxNumVerticesPerCH": 64}
"""``pybullet.vhacd`` parameters (part of the cache key)."""
_DECOMPOSITION_VERSION = "refit2"
"""Bumped when the post-processing of V-HACD's hulls changes (part of the cache key)."""
MOUNT_FORCE_N = 1000.0
"""Maximum force of the constraint that carries the free-floating gripper (N). The trial passes
it on every mount move (before, the moves fell back to ``move_mount``'s own 1000 N default while
the mount was attached with 2000 N; 1000 N is what every trial has used)."""


def _cache_root() -> Path:
    return cache_dir("vhacd")


@contextlib.contextmanager
def _silenced_stdout() -> Iterator[None]:
    """Silence C-level stdout (V-HACD prints its whole parameter list and progress)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def convex_decomposition(mesh: trimesh.Trimesh, *, name: str = "mesh") -> Path:
    """OBJ file with the convex decomposition of ``mesh`` (metres, object frame), cached.

    Raises ``ValueError`` naming ``name`` when the mesh has no faces, NaN vertices, no thickness
    (a flat mesh: V-HACD would not return on it) or when V-HACD yields nothing.
    """
    require_physical_mesh(mesh, where=name)
    params_key = "-".join(f"{k}{v}" for k, v in sorted(VHACD_PARAMS.items()))
    key = f"{mesh_content_hash(mesh)}-f{VHACD_INPUT_FACES}-{params_key}-{_DECOMPOSITION_VERSION}"
    out = _cache_root() / f"{key}.obj"
    if out.is_file() and out.stat().st_size > 0:
        return out
    # one decomposition per process at a time: threads (the inspector's thread workers) must
    # not share the temporary file, and V-HACD is not known to be thread-safe
    with _DECOMPOSE_LOCK:
        if out.is_file() and out.stat().st_size > 0:
            return out
        return _decompose(mesh, name, out)


_DECOMPOSE_LOCK = threading.Lock()


def _decompose(mesh: trimesh.Trimesh, name: str, out: Path) -> Path:
    tmp_dir = Path(tempfile.mkdtemp(prefix="graspbench-vhacd-"))
    try:
        with atomic_path(out, fsync=False) as tmp_out:
            if mesh.is_convex:
                mesh.export(tmp_out, file_type="obj")
            else:
                src = mesh
                if len(mesh.faces) > VHACD_INPUT_FACES:
                    v, f = simplify_arrays(
                        np.asarray(mesh.vertices, dtype=np.float32),
                        np.asarray(mesh.faces),
                        1.0 - VHACD_INPUT_FACES / len(mesh.faces),
                    )
                    src = trimesh.Trimesh(vertices=v, faces=f, process=True)
                src_path, raw_path = tmp_dir / "in.obj", tmp_dir / "vhacd.obj"
                src.export(src_path, file_type="obj")
                with _silenced_stdout():
                    log_path = str(tmp_dir / "vhacd.log")
                    pb.vhacd(str(src_path), str(raw_path), log_path, **VHACD_PARAMS)
                raw = _read_obj_hulls(raw_path) if raw_path.is_file() else []
                if not raw:
                    raise ValueError(f"{name}: convex decomposition (V-HACD) produced no hulls")
                hulls = refit_hulls(raw, np.asarray(mesh.vertices, dtype=np.float64))
                _write_obj_hulls(tmp_out, hulls)
            if not tmp_out.is_file() or "\nv " not in "\n" + tmp_out.read_text():
                raise ValueError(f"{name}: convex decomposition (V-HACD) produced no hulls")
    finally:
        for p in tmp_dir.glob("*"):
            p.unlink()
        tmp_dir.rmdir()
    log.info("%s: convex decomposition cached at %s", name, out)
    return out


def _read_obj_hulls(path: Path) -> list[NDArray[np.float64]]:
    """The vertices of each ``o`` group of a V-HACD OBJ file (one group per convex hull)."""
    vertices: list[list[float]] = []
    groups: list[list[int]] = []
    for line in path.read_text().splitlines():
        if line.startswith("o "):
            groups.append([])
        elif line.startswith("v "):
            vertices.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            if not groups:
                groups.append([])
            groups[-1].extend(int(t.split("/")[0]) - 1 for t in line.split()[1:])
    V = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    return [V[np.unique(g)] for g in groups if len(g) >= 3]


def refit_hulls(
    hull_vertices: list[NDArray[np.float64]], mesh_vertices_m: NDArray[np.float64]
) -> list[trimesh.Trimesh]:
    """Each hull replaced by the convex hull of the mesh vertices inside it (object frame, m).

    Flat or degenerate V-HACD hulls (no volume) are dropped first; ``ValueError`` when none is
    left. A vertex inside no hull (rare) joins the hull it is closest to being inside. A hull
    with fewer than four (or only coplanar) vertices of its own keeps its V-HACD shape.
    """
    hulls = []
    for v in hull_vertices:
        try:
            with np.errstate(divide="ignore", invalid="ignore"):
                h = trimesh.convex.convex_hull(v)
                solid = bool(h.volume > 0)
        except Exception:  # qhull refuses degenerate point sets
            h, solid = None, False
        if h is not None and solid:
            hulls.append(h)
        else:  # a flat or degenerate V-HACD hull is not a solid: dropped
            log.debug("skipped a degenerate V-HACD hull of %d vertices", len(v))
    if not hulls:
        raise ValueError("convex decomposition: every V-HACD hull is degenerate")
    X = np.asarray(mesh_vertices_m, dtype=np.float64)
    violation = np.empty((len(X), len(hulls)))  # how far outside each hull (<= 0: inside)
    for k, h in enumerate(hulls):
        n = h.face_normals
        d = np.einsum("ij,ij->i", n, h.triangles[:, 0])
        violation[:, k] = np.max(X @ n.T - d, axis=1)
    inside = violation <= 0.0
    lost = ~inside.any(axis=1)
    inside[lost, np.argmin(violation[lost], axis=1)] = True
    out = []
    for k, h in enumerate(hulls):
        own = X[inside[:, k]]
        refit = None
        if len(own) >= 4:
            try:
                refit = trimesh.convex.convex_hull(own)
            except Exception:  # coplanar points: qhull refuses
                refit = None
        with np.errstate(divide="ignore", invalid="ignore"):
            ok = refit is not None and bool(refit.volume > 0)
        out.append(refit if ok else h)
    return out


def _write_obj_hulls(path: Path, hulls: list[trimesh.Trimesh]) -> None:
    """One OBJ with an ``o convex_<k>`` group per hull (what PyBullet reads as a compound)."""
    lines, base = [], 1
    for k, h in enumerate(hulls):
        lines.append(f"o convex_{k}")
        lines.extend(f"v {x!r} {y!r} {z!r}" for x, y, z in np.asarray(h.vertices).tolist())
        lines.extend(f"f {a + base} {b + base} {c + base}" for a, b, c in h.faces.tolist())
        base += len(h.vertices)
    atomic_write_text(path, "\n".join(lines) + "\n", fsync=False)  # a cache: rebuilt if lost


@dataclass(frozen=True)
class PhysicsParams:
    """Engine and object parameters a world is built with (part of its identity). The defaults
    are the protocol's (PROTOCOL.md, "One trial");
    :class:`~graspbench_core.trial_settings.TrialSettings` takes its physics defaults from here."""

    time_step_s: float = 1.0 / 240.0
    """Physics time step (s)."""
    solver_iterations: int = 100
    """PyBullet solver iterations per step."""
    object_mass_kg: float = 0.2
    """Mass of the object (kg): a typical YCB-V object, the same for every object."""
    object_friction: float = 0.5
    """Lateral friction coefficient of the object."""


_FLUSH_POS_M = np.array([1.0e3, 1.0e3, 1.0e3])
"""Where :meth:`PhysicsWorld.reset` parks the object (far from the gripper) to flush contacts."""
_FLUSH_OPEN_FACTOR = 20.0
"""How far beyond fully open :meth:`PhysicsWorld.reset` moves prismatic jaws (in strokes)."""


class PhysicsWorld:
    """One PyBullet DIRECT client with the object and the gripper (a handle, not a value).

    Use as a context manager or call :meth:`close`.
    """

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        gripper: GripperSpec,
        params: PhysicsParams,
        *,
        name: str = "object",
    ) -> None:
        require_physical_mesh(mesh, where=name)
        self.params = params
        self.gripper_spec = gripper
        self.mesh_hash = mesh_content_hash(mesh)
        self.name = name
        self.decomposition = convex_decomposition(mesh, name=name)
        self.client = pb.connect(pb.DIRECT)
        try:
            self._build(mesh)
        except Exception:
            pb.disconnect(self.client)
            raise

    def _build(self, mesh: trimesh.Trimesh) -> None:
        c = self.client
        pb.setPhysicsEngineParameter(
            fixedTimeStep=self.params.time_step_s,
            numSolverIterations=self.params.solver_iterations,
            deterministicOverlappingPairs=1,
            physicsClientId=c,
        )
        pb.setGravity(0, 0, 0, physicsClientId=c)
        col = pb.createCollisionShape(
            pb.GEOM_MESH, fileName=str(self.decomposition), physicsClientId=c
        )
        if col < 0:
            raise ValueError(f"{self.name}: PyBullet could not load {self.decomposition}")
        com = mesh.center_mass if mesh.is_watertight and mesh.volume > 0 else mesh.centroid
        self.com_o = np.asarray(com, dtype=np.float64)
        """Object centre of mass in the object frame (metres)."""
        self.object = pb.createMultiBody(
            baseMass=self.params.object_mass_kg,
            baseCollisionShapeIndex=col,
            baseInertialFramePosition=self.com_o.tolist(),
            physicsClientId=c,
        )
        pb.changeDynamics(
            self.object,
            -1,
            lateralFriction=self.params.object_friction,
            physicsClientId=c,
        )
        self.gripper: GripperModel = load_gripper(self.gripper_spec, client=c)
        self.gripper.attach_mount(max_force_n=MOUNT_FORCE_N)
        self._T_o2com = make_transform(None, self.com_o)
        spec = self.gripper_spec
        q_open = float(spec.width_to_driver_q(spec.model_max_width_m))
        self._flush_q = q_open  # the jaws' pose while the contact cache is flushed (reset)
        if (
            pb.getJointInfo(self.gripper.body, self.gripper.driver_index, c)[2]
            == pb.JOINT_PRISMATIC
        ):
            q_closed = float(spec.width_to_driver_q(0.0))
            self._flush_q = q_open + _FLUSH_OPEN_FACTOR * (q_open - q_closed)
        self._state = pb.saveState(physicsClientId=c)

    # ---- poses -------------------------------------------------------------------------------
    def set_object_pose(self, T_w2o: NDArray[np.float64]) -> None:
        T_w2com = np.asarray(T_w2o, dtype=np.float64) @ self._T_o2com
        pb.resetBasePositionAndOrientation(
            self.object,
            T_w2com[:3, 3].tolist(),
            matrix_to_quat_xyzw(T_w2com[:3, :3]).tolist(),
            physicsClientId=self.client,
        )
        pb.resetBaseVelocity(self.object, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)

    def object_pose(self) -> NDArray[np.float64]:
        """Current ``T_w2o`` (4, 4) of the object frame (not its centre of mass)."""
        pos, orn = pb.getBasePositionAndOrientation(self.object, physicsClientId=self.client)
        T_w2com = make_transform(quat_xyzw_to_matrix(orn), pos)
        T_w2o = T_w2com.copy()
        T_w2o[:3, 3] = T_w2com[:3, 3] - T_w2com[:3, :3] @ self.com_o
        return T_w2o

    def object_speed(self) -> tuple[float, float]:
        """Linear (m/s) and angular (rad/s) speed of the object."""
        v, w = pb.getBaseVelocity(self.object, physicsClientId=self.client)
        return math.hypot(*v), math.hypot(*w)

    # ---- lifecycle ---------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the state saved after building (then pose the bodies for the next trial).

        ``restoreState`` does not restore the contact manifolds of compound (convex
        decomposition) shapes or of the gripper's own links: contacts cached by the previous
        trial would warm-start the next one and change its outcome (bullet3 issue 4387; on the
        YCB-V mug 11 of 60 franka candidates changed result with the trials run before). So the
        pair cache is flushed first: the object parked far away, the jaws opened far apart
        (prismatic drivers; a revolute one only to its widest), one collision pass, and the
        saved state restored again. A trial then gives the result of a freshly built world,
        whatever ran before it.
        """
        c = self.client
        g = self.gripper
        pb.restoreState(self._state, physicsClientId=c)
        g.reset_driver(self._flush_q)
        pb.resetBasePositionAndOrientation(
            self.object, _FLUSH_POS_M.tolist(), [0, 0, 0, 1], physicsClientId=c
        )
        pb.performCollisionDetection(physicsClientId=c)
        pb.restoreState(self._state, physicsClientId=c)
        pb.setGravity(0, 0, 0, physicsClientId=c)

    def close(self) -> None:
        if self.client >= 0:
            pb.disconnect(self.client)
            self.client = -1

    def __enter__(self) -> PhysicsWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            if getattr(self, "client", -1) >= 0 and pb.isConnected(self.client):
                pb.disconnect(self.client)
        except Exception:
            pass


# ---------------------------------------------------------------------------------------------
# World cache: one world per (object mesh, gripper model, physics parameters) per thread
# ---------------------------------------------------------------------------------------------

_LOCAL = threading.local()
"""Per-thread world caches: a world (a PyBullet client) is used by one thread at a time, so the
inspector's thread workers each keep their own, and a worker process has one thread."""
_MAX_WORLDS = 4


def _worlds() -> OrderedDict[tuple[Any, ...], PhysicsWorld]:
    cache = getattr(_LOCAL, "worlds", None)
    if cache is None:
        cache = _LOCAL.worlds = OrderedDict()
    return cache


def _world_key(mesh: trimesh.Trimesh, gripper: GripperSpec, params: PhysicsParams) -> tuple:
    return (
        mesh_content_hash(mesh),
        gripper.name,
        gripper.urdf_path,
        gripper.model_source,
        gripper.T_g2base_flat,
        params,
    )


def get_world(
    mesh: trimesh.Trimesh, gripper: GripperSpec, params: PhysicsParams | None = None
) -> PhysicsWorld:
    """The cached world of (``mesh``, ``gripper``) for the physics ``params`` in this thread
    (built on first use; the cache is per thread, keyed by mesh content, gripper model and
    physics; ``TrialSettings.physics`` gives a trial's params)."""
    params = params or PhysicsParams()
    key = _world_key(mesh, gripper, params)
    worlds = _worlds()
    world = worlds.get(key)
    if world is not None and world.client >= 0:
        worlds.move_to_end(key)
        return world
    world = PhysicsWorld(mesh, gripper, params, name=mesh_name(mesh))
    worlds[key] = world
    while len(worlds) > _MAX_WORLDS:
        _, old = worlds.popitem(last=False)
        old.close()
    return world


def clear_world_cache() -> None:
    """Disconnect every cached world of this thread."""
    worlds = _worlds()
    while worlds:
        _, w = worlds.popitem()
        w.close()
