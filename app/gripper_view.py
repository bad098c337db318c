"""Gripper display geometry: decimated per-link meshes and forward kinematics for the replay.

The meshes come from :func:`graspbench_core.grippers.display.display_meshes` (posed in the TCP frame
``g`` at one opening); they are moved into their link frames here once, so a replay frame only
sets each link's pose ``T_g2link`` (computed by PyBullet's forward kinematics of the same URDF in
a private ``DIRECT`` client: kinematics only, the physics is the trial's).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np
import pybullet as pb
import trimesh
from numpy.typing import NDArray

from graspbench_core.grippers import GripperSpec, display_meshes, load_gripper
from graspbench_core.transforms import invert, make_transform, quat_xyzw_to_matrix

__all__ = ["GripperDisplay"]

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
