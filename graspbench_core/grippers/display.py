"""Display meshes of a gripper model (the inspector's 3D view, rendered videos): its visual (or
collision) geometry, decimated to a face budget, posed in the TCP frame per link.

:class:`GripperDisplay` moves the meshes into their link frames once, so a replay frame only sets
each link's pose ``T_g2link`` (PyBullet's forward kinematics of the same URDF in a private
``DIRECT`` client: kinematics only, the physics is the trial's)."""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pybullet as pb
import trimesh
from numpy.typing import NDArray

from ..transforms import invert, make_transform, quat_xyzw_to_matrix
from .pybullet_model import _joint_maps, load_gripper
from .spec import GripperSpec

__all__ = [
    "GripperDisplay",
    "LinkMesh",
    "display_meshes",
]

log = logging.getLogger(__name__)


@lru_cache(maxsize=256)
def _load_visual_mesh(path: str, scale: tuple[float, float, float]) -> trimesh.Trimesh:
    loaded = trimesh.load(path, force="mesh", process=False)
    assert isinstance(loaded, trimesh.Trimesh)  # force="mesh"
    mesh = trimesh.Trimesh(vertices=loaded.vertices, faces=loaded.faces, process=True)
    mesh.apply_scale(np.asarray(scale))
    return mesh


def _primitive(geom_type: int, dims: tuple[float, ...]) -> trimesh.Trimesh | None:
    if geom_type == pb.GEOM_BOX:
        return trimesh.creation.box(extents=np.asarray(dims[:3]))
    if geom_type == pb.GEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=2, radius=dims[0])
    if geom_type in (pb.GEOM_CYLINDER, pb.GEOM_CAPSULE):
        height, radius = dims[0], dims[1]
        if geom_type == pb.GEOM_CAPSULE:
            return trimesh.creation.capsule(height=height, radius=radius)
        return trimesh.creation.cylinder(radius=radius, height=height, sections=24)
    return None


def _decimate(mesh: trimesh.Trimesh, target_faces: int) -> trimesh.Trimesh:
    if len(mesh.faces) <= target_faces:
        return mesh
    from ..meshes import simplify_arrays

    v = np.asarray(mesh.vertices, dtype=np.float32)
    f = np.asarray(mesh.faces)
    for _ in range(4):  # the simplifier undershoots its reduction on multi-part meshes: repeat
        if len(f) <= target_faces:
            break
        reduction = min(0.99, 1.0 - target_faces / len(f))
        v, f = simplify_arrays(v, f, reduction)
    return trimesh.Trimesh(vertices=np.asarray(v, dtype=np.float64), faces=f, process=True)


def _face_budgets(n_faces: list[int], max_faces: int) -> list[int]:
    """Water-filling: parts smaller than their fair share stay whole, big ones share the rest
    (decimating small convex pieces hard would shrink them visibly)."""
    budgets = [0] * len(n_faces)
    remaining = max_faces
    todo = sorted(range(len(n_faces)), key=lambda i: n_faces[i])
    while todo:
        share = remaining // len(todo)
        i = todo[0]
        if n_faces[i] <= share:
            budgets[i] = n_faces[i]
            remaining -= n_faces[i]
            todo.pop(0)
        else:
            for j in todo:
                budgets[j] = max(12, share)
            break
    return budgets


def display_meshes(
    spec: GripperSpec,
    *,
    width_m: float | None = None,
    max_faces: int = 3000,
) -> list[tuple[str, trimesh.Trimesh]]:
    """The gripper's visual meshes posed for jaw opening ``width_m``, in the TCP frame ``g``.

    Returns ``(link name, mesh)`` pairs (a link may have several), metres, with about
    ``max_faces`` faces in total (up to ~1.6x: the simplifier stops early on convex-part meshes)
    (decimated with fast-simplification in proportion to each part's size). The joint
    configuration comes from the spec (driver + followers), the forward kinematics from
    PyBullet, so the picture is the configuration the trial simulates.
    """
    client = pb.connect(pb.DIRECT)
    try:
        model = load_gripper(spec, client=client, configure_dynamics=False)
        if width_m is not None:
            model.reset_width(width_m)
        _, links = _joint_maps(model.body, client)
        link_names = {v: k for k, v in links.items()}
        parts: list[tuple[str, trimesh.Trimesh, NDArray[np.float64]]] = []
        for vis in pb.getVisualShapeData(model.body, physicsClientId=client):
            link, geom_type, dims, filename, lpos, lorn = (
                vis[1],
                vis[2],
                vis[3],
                vis[4],
                vis[5],
                vis[6],
            )
            if geom_type == pb.GEOM_MESH:
                path = filename.decode()
                if not Path(path).is_file():
                    raise FileNotFoundError(f"{spec.urdf_path}: visual mesh {path} not found")
                mesh = _load_visual_mesh(path, tuple(float(d) for d in dims[:3]))
            else:
                mesh = _primitive(geom_type, tuple(dims))
                if mesh is None:
                    continue
                if spec.urdf_scale != 1.0:
                    mesh = mesh.copy()
                    mesh.apply_scale(spec.urdf_scale)
            if link == -1:
                pos, orn = pb.getBasePositionAndOrientation(model.body, physicsClientId=client)
                T_w2link = make_transform(quat_xyzw_to_matrix(orn), pos) @ invert(model.T_base2com)
            else:
                st = pb.getLinkState(model.body, link, physicsClientId=client)
                T_w2link = make_transform(quat_xyzw_to_matrix(st[5]), st[4])
            T_link2vis = make_transform(quat_xyzw_to_matrix(lorn), lpos)
            parts.append((link_names.get(link, str(link)), mesh, T_w2link @ T_link2vis))
    finally:
        pb.disconnect(client)
    budgets = _face_budgets([len(m.faces) for _, m, _ in parts], max_faces)
    out = []
    for (name, mesh, T_g2vis), budget in zip(parts, budgets, strict=True):
        # world == g: the model was loaded with its TCP at identity
        m = _decimate(mesh, budget).copy()
        m.apply_transform(T_g2vis)
        out.append((name, m))
    return out


_PB_LOCK = threading.Lock()
"""PyBullet's Python module is not re-entrant across threads for one client: the display client
is used under this lock."""


@dataclass(frozen=True)
class LinkMesh:
    """One visual mesh of one link, in that link's frame (metres)."""

    link: str
    vertices: NDArray[np.float32]
    faces: NDArray[np.uint32]


class GripperDisplay:
    """Per-link display meshes of one gripper and the link poses for joint configurations.

    Parameters
    ----------
    spec
        A resolved gripper (``get_gripper``).
    max_faces
        Face budget of all the display meshes together.
    """

    def __init__(self, spec: GripperSpec, *, max_faces: int = 3000) -> None:
        self.spec = spec
        width0 = float(spec.max_width_m)
        posed = display_meshes(spec, width_m=width0, max_faces=max_faces)
        self._client = pb.connect(pb.DIRECT)
        with _PB_LOCK:
            self._model = load_gripper(spec, client=self._client, configure_dynamics=False)
            self._model.reset_width(width0)
            self._link_index: dict[str, int] = {}
            body = self._model.body
            for j in range(pb.getNumJoints(body, physicsClientId=self._client)):
                info = pb.getJointInfo(body, j, physicsClientId=self._client)
                self._link_index[info[12].decode()] = j
            base = pb.getBodyInfo(body, physicsClientId=self._client)[0].decode()
            self._link_index[base] = -1
            T_g2link0 = self._link_poses_locked()
        self.links: tuple[str, ...] = tuple(sorted({n for n, _ in posed}, key=self._order))
        meshes = []
        for name, mesh in posed:
            m: trimesh.Trimesh = mesh.copy()
            if name in T_g2link0:
                m.apply_transform(invert(T_g2link0[name]))
            meshes.append(
                LinkMesh(
                    name,
                    np.asarray(m.vertices, dtype=np.float32),
                    np.asarray(m.faces, dtype=np.uint32),
                )
            )
        self.meshes: tuple[LinkMesh, ...] = tuple(meshes)

    def _order(self, link: str) -> int:
        return self._link_index.get(link, 10_000)

    @property
    def n_joints(self) -> int:
        """Length of a joint vector: the driver then the followers, in spec order."""
        return 1 + len(self.spec.follower_joints)

    def _link_poses_locked(self) -> dict[str, NDArray[np.float64]]:
        body, cid = self._model.body, self._client
        T_w2base = self._model.tcp_pose() @ self.spec.T_g2base  # TCP stays at identity
        out: dict[str, NDArray[np.float64]] = {}
        movable = [i for i in self._link_index.values() if i >= 0]
        states = (
            pb.getLinkStates(body, movable, computeForwardKinematics=1, physicsClientId=cid)
            if movable
            else []
        )
        by_index = dict(zip(movable, states, strict=True))
        for name, idx in self._link_index.items():
            if idx < 0:
                out[name] = T_w2base
            else:
                st = by_index[idx]
                out[name] = make_transform(quat_xyzw_to_matrix(st[5]), st[4])
        return out

    def link_poses(self, joint_q: NDArray[np.float64] | None = None) -> dict[str, NDArray]:
        """``T_g2link`` (4, 4) of every displayed link for joint positions ``joint_q``.

        ``joint_q`` is the driver then the followers (as ``GripperModel.joint_positions``);
        a shorter vector sets the driver and slaves the followers; None: fully open.
        """
        with _PB_LOCK:
            m = self._model
            if joint_q is None:
                m.reset_width(float(self.spec.max_width_m))
            else:
                q = np.asarray(joint_q, dtype=np.float64).ravel()
                if len(q) == self.n_joints:
                    idx = [m.driver_index, *m.follower_indices.tolist()]
                    for j, qj in zip(idx, q.tolist(), strict=True):
                        pb.resetJointState(m.body, j, qj, 0.0, self._client)
                else:
                    m.reset_driver(float(q[0]))
            poses = self._link_poses_locked()
        return {name: poses[name] for name in self.links if name in poses}

    def link_poses_for_width(self, width_m: float) -> dict[str, NDArray]:
        """Link poses with the jaws opened to ``width_m``."""
        q = float(self.spec.width_to_driver_q(width_m))
        return self.link_poses(np.array([q]))

    def close(self) -> None:
        with _PB_LOCK:
            if self._client >= 0:
                pb.disconnect(self._client)
                self._client = -1
