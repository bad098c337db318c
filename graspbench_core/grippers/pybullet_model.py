"""Gripper models in PyBullet: loading, driving (driver + slaved followers), finger contacts,
the measured jaw-width table, and the measured jaw-width table.

PyBullet ignores ``<mimic>``: :meth:`GripperModel.slave_followers` sets every follower joint's
position target to ``multiplier * q_driver + offset`` and must be called before every
``stepSimulation`` (the trial does).

Poses: the model is placed by its TCP pose ``T_w2g``; the URDF base link then sits at
``T_w2g @ spec.T_g2base``. PyBullet's ``resetBasePositionAndOrientation`` moves the base's
*inertial* frame, so the base's local inertial offset is applied here, once.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from ..native_output import native_stdout_to_log
from ..tolerances import tol
from ..transforms import invert, make_transform, matrix_to_quat_xyzw, quat_xyzw_to_matrix
from .spec import GripperSpec

__all__ = [
    "FOLLOWER_FORCE_FACTOR",
    "FOLLOWER_POSITION_GAIN",
    "GRIPPER_BASE_MASS_KG",
    "GRIPPER_FINGERS_MASS_KG",
    "GRIPPER_LATERAL_FRICTION",
    "GRIPPER_ROLLING_FRICTION",
    "GRIPPER_SPINNING_FRICTION",
    "GripperModel",
    "load_gripper",
    "measure_width_table",
]

log = logging.getLogger(__name__)


FOLLOWER_POSITION_GAIN = 0.5
"""Position gain of the follower joints' motors. The paper's code uses 1.0-1.8; with the
followers' force at twice the driver's, 0.5 still tracks within 0.02 (rad or m) in free motion
(tests/test_grippers.py) and makes prismatic jaws squeezing an object chatter far less (object
position std ~0.4 mm at 1.5 → ~0.06-0.14 mm)."""


FOLLOWER_FORCE_FACTOR = 2.0
"""Follower motors get this multiple of the driver's force, so the driver (velocity-controlled,
pushing the object) cannot push a follower off its target: the jaws close symmetrically."""


GRIPPER_LATERAL_FRICTION = 1.0


GRIPPER_SPINNING_FRICTION = 1.0


GRIPPER_ROLLING_FRICTION = 1e-4


GRIPPER_BASE_MASS_KG = 0.4


GRIPPER_FINGERS_MASS_KG = 0.1
"""Uniform gripper masses, as in the paper's code (so one controller suits all grippers)."""


_WIDTH_SAMPLES = 25


_RAY_Z_M = np.linspace(-0.045, 0.0, 10)


_RAY_Y_M = np.array([-0.02, -0.01, 0.0, 0.01, 0.02])


_RAY_REACH_M = 0.25


def _pose_pb(T: NDArray[np.float64]) -> tuple[list[float], list[float]]:
    return T[:3, 3].tolist(), matrix_to_quat_xyzw(T[:3, :3]).tolist()


@dataclass
class GripperModel:
    """One gripper loaded into a PyBullet client (mutable handle, not a value)."""

    spec: GripperSpec
    client: int
    body: int
    driver_index: int
    follower_indices: NDArray[np.int64]
    follower_mult: NDArray[np.float64]
    follower_offset: NDArray[np.float64]
    finger_link_groups: tuple[tuple[int, ...], ...]
    link_to_finger: dict[int, int]
    T_base2com: NDArray[np.float64]
    """Base link frame → base inertial frame (what PyBullet's base pose refers to)."""
    T_g2com: NDArray[np.float64]
    """TCP frame → base inertial frame."""
    mount: int = -1
    """Id of the constraint that holds the base (-1 before :meth:`attach_mount`)."""
    _follower_args: tuple[list[int], list[tuple[float, float]], list[float], list[float]] | None = (
        field(default=None, init=False, repr=False)
    )
    """Follower indices, (mult, offset) pairs, forces and gains for :meth:`slave_followers`,
    built on its first call (``follower_*`` are fixed once the model is loaded)."""

    # ---- poses ---------------------------------------------------------------------------
    def com_pose_for(self, T_w2g: NDArray[np.float64]) -> tuple[list[float], list[float]]:
        """PyBullet base (inertial-frame) position and xyzw orientation for TCP pose ``T_w2g``."""
        return _pose_pb(np.asarray(T_w2g, dtype=np.float64) @ self.T_g2com)

    def set_tcp_pose(self, T_w2g: NDArray[np.float64]) -> None:
        """Teleport the gripper so its TCP is at ``T_w2g`` (zero velocity)."""
        pos, orn = self.com_pose_for(T_w2g)
        pb.resetBasePositionAndOrientation(self.body, pos, orn, physicsClientId=self.client)
        pb.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)

    def tcp_pose(self) -> NDArray[np.float64]:
        """Current TCP pose ``T_w2g`` (4, 4)."""
        pos, orn = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        T_w2com = make_transform(quat_xyzw_to_matrix(orn), pos)
        return T_w2com @ invert(self.T_g2com)

    def attach_mount(self, *, max_force_n: float = 1000.0) -> int:
        """A fixed constraint holding the base where it is (the free-floating gripper's "arm")."""
        pos, orn = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        cid = pb.createConstraint(
            self.body,
            -1,
            -1,
            -1,
            pb.JOINT_FIXED,
            [0, 0, 0],
            [0, 0, 0],
            pos,
            childFrameOrientation=orn,
            physicsClientId=self.client,
        )
        pb.changeConstraint(cid, pos, orn, maxForce=max_force_n, physicsClientId=self.client)
        self.mount = cid
        return cid

    def move_mount(self, T_w2g: NDArray[np.float64], *, max_force_n: float = 1000.0) -> None:
        """Target pose of the mount constraint: the TCP is driven towards ``T_w2g``."""
        pos, orn = self.com_pose_for(T_w2g)
        pb.changeConstraint(self.mount, pos, orn, maxForce=max_force_n, physicsClientId=self.client)

    # ---- joints --------------------------------------------------------------------------
    def driver_q(self) -> float:
        return float(pb.getJointState(self.body, self.driver_index, physicsClientId=self.client)[0])

    def joint_positions(self) -> NDArray[np.float64]:
        """Positions of the driver then the followers, in spec order."""
        idx = [self.driver_index, *self.follower_indices.tolist()]
        states = pb.getJointStates(self.body, idx, physicsClientId=self.client)
        return np.array([s[0] for s in states], dtype=np.float64)

    def reset_driver(self, q_driver: float) -> None:
        """Set the driver and every follower to the configuration of ``q_driver`` (no motion)."""
        pb.resetJointState(self.body, self.driver_index, float(q_driver), 0.0, self.client)
        targets = self.follower_mult * float(q_driver) + self.follower_offset
        for j, q in zip(self.follower_indices.tolist(), targets.tolist(), strict=True):
            pb.resetJointState(self.body, j, q, 0.0, self.client)

    def reset_width(self, width_m: float) -> float:
        """Open the jaws to ``width_m`` (clamped to the model's range); returns the driver q."""
        q = float(self.spec.width_to_driver_q(width_m))
        self.reset_driver(q)
        return q

    def slave_followers(self) -> None:
        """Position targets for every follower from the driver's current position.

        (A velocity feed-forward of the driver's measured speed tracks free motion more tightly
        but makes squeezing jaws chatter 4x more: the measured speed is noise in contact.)"""
        if not len(self.follower_indices):
            return
        if self._follower_args is None:  # built once: this runs before every physics step
            n = len(self.follower_indices)
            self._follower_args = (
                self.follower_indices.tolist(),
                list(zip(self.follower_mult.tolist(), self.follower_offset.tolist(), strict=True)),
                [FOLLOWER_FORCE_FACTOR * self.spec.closing_force_n] * n,
                [FOLLOWER_POSITION_GAIN] * n,
            )
        indices, mult_offset, forces, gains = self._follower_args
        q = pb.getJointState(self.body, self.driver_index, physicsClientId=self.client)[0]
        pb.setJointMotorControlArray(
            self.body,
            indices,
            pb.POSITION_CONTROL,
            targetPositions=[m * q + o for m, o in mult_offset],
            forces=forces,
            positionGains=gains,
            physicsClientId=self.client,
        )

    def hold_driver(self, q_driver: float | None = None) -> None:
        """Position-control the driver at ``q_driver`` (default: where it is)."""
        q = self.driver_q() if q_driver is None else float(q_driver)
        pb.setJointMotorControl2(
            self.body,
            self.driver_index,
            pb.POSITION_CONTROL,
            targetPosition=q,
            force=self.spec.closing_force_n,
            physicsClientId=self.client,
        )

    def drive_close(self) -> None:
        """Velocity-control the driver towards closed with the spec's speed and force."""
        pb.setJointMotorControl2(
            self.body,
            self.driver_index,
            pb.VELOCITY_CONTROL,
            targetVelocity=self.spec.closing_sign * self.spec.closing_speed,
            force=self.spec.closing_force_n,
            physicsClientId=self.client,
        )

    # ---- contacts ------------------------------------------------------------------------
    def fingers_in_contact(
        self, other_body: int, *, distance_m: float | None = None
    ) -> frozenset[int]:
        """Indices of the fingers (spec ``finger_groups`` order) touching ``other_body``.

        Touching means closer than ``distance_m`` (default ``tol.contact_distance_m``), from one
        closest-point query: unlike the solver's contact list it does not flicker while a
        squeezed object chatters.
        """
        d = tol.contact_distance_m if distance_m is None else distance_m
        pts = pb.getClosestPoints(self.body, other_body, d, physicsClientId=self.client)
        return frozenset(self.link_to_finger[c[3]] for c in pts if c[3] in self.link_to_finger)

    def non_finger_contact(self, other_body: int) -> bool:
        """True when a link that is not a finger (palm, knuckles) touches ``other_body``."""
        pts = pb.getContactPoints(self.body, other_body, physicsClientId=self.client)
        return any(c[3] not in self.link_to_finger for c in pts)

    def remove(self) -> None:
        pb.removeBody(self.body, physicsClientId=self.client)


def _joint_maps(body: int, client: int) -> tuple[dict[str, int], dict[str, int]]:
    joints: dict[str, int] = {}
    links: dict[str, int] = {}
    for j in range(pb.getNumJoints(body, physicsClientId=client)):
        info = pb.getJointInfo(body, j, physicsClientId=client)
        joints[info[1].decode()] = j
        links[info[12].decode()] = j
    base_name = pb.getBodyInfo(body, physicsClientId=client)[0].decode()
    links[base_name] = -1
    return joints, links


def load_gripper(
    spec: GripperSpec,
    *,
    client: int,
    T_w2g: NDArray[np.float64] | None = None,
    width_m: float | None = None,
    configure_dynamics: bool = True,
) -> GripperModel:
    """Load ``spec``'s URDF into PyBullet ``client`` with its TCP at ``T_w2g`` (default identity).

    The jaws are opened to ``width_m`` (default: fully open). With ``configure_dynamics`` the
    links get the paper code's uniform masses and friction. Raises ``ValueError`` naming the
    joint or link that the spec lists but the URDF lacks.
    """
    if spec.urdf_path is None:
        raise ValueError(f"gripper {spec.name!r}: spec has no URDF (use get_gripper())")
    T_w2g = np.eye(4) if T_w2g is None else np.asarray(T_w2g, dtype=np.float64)
    flags = pb.URDF_USE_SELF_COLLISION if spec.self_collision else 0
    pos, orn = _pose_pb(T_w2g @ spec.T_g2base)
    with native_stdout_to_log(spec.urdf_path):  # PyBullet's per-link inertia warnings
        try:
            body = pb.loadURDF(
                spec.urdf_path,
                pos,
                orn,
                globalScaling=spec.urdf_scale,
                flags=flags,
                physicsClientId=client,
            )
        except pb.error as exc:  # malformed XML, a link without geometry, a bad mesh ...
            raise ValueError(
                f"{spec.urdf_path}: PyBullet could not load the URDF ({exc}); check that it is "
                "well-formed URDF XML"
            ) from exc
    if body < 0:
        raise ValueError(f"{spec.urdf_path}: PyBullet could not load the URDF")
    joints, links = _joint_maps(body, client)

    def joint(name: str) -> int:
        if name not in joints:
            raise ValueError(
                f"{spec.urdf_path}: gripper {spec.name!r} expects joint {name!r}; the URDF "
                f"has {sorted(joints)}"
            )
        return joints[name]

    groups: list[tuple[int, ...]] = []
    for group in spec.finger_groups:
        idx = []
        for link in group:
            if link not in links:
                raise ValueError(
                    f"{spec.urdf_path}: gripper {spec.name!r} expects finger link {link!r}; "
                    f"the URDF has {sorted(links)}"
                )
            idx.append(links[link])
        groups.append(tuple(idx))
    local_pos, local_orn = pb.getDynamicsInfo(body, -1, physicsClientId=client)[3:5]
    T_base2com = make_transform(quat_xyzw_to_matrix(local_orn), local_pos)
    model = GripperModel(
        spec=spec,
        client=client,
        body=body,
        driver_index=joint(spec.driver_joint),
        follower_indices=np.array([joint(f[0]) for f in spec.follower_joints], dtype=np.int64),
        follower_mult=np.array([f[1] for f in spec.follower_joints], dtype=np.float64),
        follower_offset=np.array([f[2] for f in spec.follower_joints], dtype=np.float64),
        finger_link_groups=tuple(groups),
        link_to_finger={link: i for i, g in enumerate(groups) for link in g},
        T_base2com=T_base2com,
        T_g2com=spec.T_g2base @ T_base2com,
    )
    n_joints = pb.getNumJoints(body, physicsClientId=client)
    # free every joint motor first (PyBullet's default velocity motors act as brakes)
    pb.setJointMotorControlArray(
        body,
        list(range(n_joints)),
        pb.VELOCITY_CONTROL,
        targetVelocities=[0.0] * n_joints,
        forces=[0.0] * n_joints,
        physicsClientId=client,
    )
    if configure_dynamics:
        pb.changeDynamics(body, -1, mass=GRIPPER_BASE_MASS_KG, physicsClientId=client)
        for j in range(n_joints):
            pb.changeDynamics(
                body,
                j,
                mass=GRIPPER_FINGERS_MASS_KG / max(n_joints, 1),
                lateralFriction=GRIPPER_LATERAL_FRICTION,
                spinningFriction=GRIPPER_SPINNING_FRICTION,
                rollingFriction=GRIPPER_ROLLING_FRICTION,
                frictionAnchor=True,
                physicsClientId=client,
            )
    if spec.width_q:
        model.reset_width(spec.max_width_m if width_m is None else width_m)
    else:
        model.reset_driver(spec.driver_open_q)
    return model


def _jaw_gap(model: GripperModel) -> float:
    """Free gap along ``x`` between the finger(s) on +x and those on -x, near the TCP.

    Rays start on the TCP's ``x = 0`` plane (several ``y`` and ``z`` within 4.5 cm behind the
    TCP) and go outwards along ``±x``; the first finger hit on each side bounds the gap. The
    gripper sits with its TCP at the world origin. NaN when a side has no hit.
    """
    zz, yy = np.meshgrid(_RAY_Z_M, _RAY_Y_M, indexing="ij")
    starts = np.stack([np.zeros_like(zz), yy, zz], axis=-1).reshape(-1, 3)
    best = np.inf
    sides = {}
    for sign in (1.0, -1.0):
        ends = starts.copy()
        ends[:, 0] = sign * _RAY_REACH_M
        hits = pb.rayTestBatch(starts.tolist(), ends.tolist(), physicsClientId=model.client)
        dist = np.full(len(starts), np.inf)
        for i, h in enumerate(hits):
            if h[0] == model.body and h[1] in model.link_to_finger:
                dist[i] = h[2] * _RAY_REACH_M
        sides[sign] = dist.reshape(zz.shape).min(axis=1)  # per z line
    gap_per_z = sides[1.0] + sides[-1.0]
    finite = gap_per_z[np.isfinite(gap_per_z)]
    if finite.size:
        best = float(finite.min())
    return best if np.isfinite(best) else float("nan")


def measure_width_table(spec: GripperSpec) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Measured jaw width at driver positions from open to closed (in a private DIRECT client).

    Returns ``(q, width_m)``, both (25,): ``q`` evenly spaced from ``driver_open_q`` to
    ``driver_closed_q``; ``width_m`` non-increasing (0 where the fingers meet or overlap).
    """
    client = pb.connect(pb.DIRECT)
    try:
        model = load_gripper(spec, client=client, configure_dynamics=False)
        qs = np.linspace(spec.driver_open_q, spec.driver_closed_q, _WIDTH_SAMPLES)
        widths = np.empty_like(qs)
        for i, q in enumerate(qs):
            model.reset_driver(float(q))
            pb.performCollisionDetection(physicsClientId=client)
            widths[i] = _jaw_gap(model)
    finally:
        pb.disconnect(client)
    if np.isnan(widths[0]):
        raise ValueError(
            f"{spec.urdf_path}: could not measure the open jaw width of {spec.name!r} "
            "(no finger found on both sides of the TCP along x: check T_g2base)"
        )
    widths = np.where(np.isnan(widths), 0.0, widths)
    widths = np.maximum(np.minimum.accumulate(widths), 0.0)
    return qs, widths
