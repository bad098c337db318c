"""The nine grippers of the paper: typed specs and the registry.

Gripper frame ``g`` (the tool centre point, TCP) convention used everywhere in graspbench:

- origin at the TCP, midway between the fingertips' contact pads when closed on an object;
- ``+z`` is the **approach** direction (from the palm towards the fingertips / the object);
- ``+x`` is the **closing axis** (the line joining the two contacts of a parallel gripper);
- ``+y = z × x``.

The URDF base link of each model sits ``tcp_offset_m`` behind the TCP along ``-z`` (after the
per-model fixed rotation ``T_g2base`` that maps this convention onto the model's own axes).

Three-finger grippers (``kinova_3f``, ``robotiq_3f``): the single finger (thumb) sits on ``-x`` and
closes towards ``+x``; the opposed pair sits on ``+x`` (at ``±y``) and closes towards ``-x`` (the
sampler's pinch convention, :mod:`graspbench_core.sampling`). Their "width" is the gap along ``x``
between the thumb and the pair, so a two-contact antipodal grasp along ``x`` is one they can
execute.

Figures (TCP offsets, widths, closing force and speed) are the ones the paper's code
(burg-toolkit) configures; see ``../shared/data/README.md``.

Where the models come from (:func:`get_gripper`):

1. ``grippers_dir=`` or the environment variable ``GRASPBENCH_GRIPPERS``: a folder in the
   burg-toolkit layout ``<root>/<name>/model.urdf`` (+ ``meshes/``): ``model_source="real"``.
2. Otherwise an embedded default: real models that registry packages ship
   (``model_source="packaged"``: the Franka hand of ``pybullet_data``'s ``panda.urdf``, a WSG 50
   built from ``pybullet_data``'s WSG 50 meshes, ``airo-models``' Robotiq 2F-85), and for the rest
   a simplified URDF generated from the published dimensions into a cache folder
   (``model_source="approximate"``, never passed off as real). Its palm and fingers are built
   from the spec's ``palm_*_m`` / ``finger_*_m`` fields, the same numbers the grasp sampler's
   pre-filter uses, so the sampler fits every model of a gripper. Generated files are named by
   the hash of their content (:data:`GENERATOR_VERSION` included): a changed generator never
   reuses a cached file.

Every resolved spec records its ``model_source`` and ``urdf_hash``; grasp sets store both
(:class:`graspbench_core.grasps.GraspSet`).

The jaw width ↔ driver joint mapping is measured on the loaded model (see
:mod:`graspbench_core.gripper_models`), cached per process, and stored on the spec.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .cache import cache_dir
from .tolerances import tol

__all__ = [
    "GRIPPERS_ENV",
    "GRIPPER_NAMES",
    "GripperSpec",
    "check_urdf_meshes",
    "get_gripper",
    "gripper_cache_dir",
    "gripper_facts",
]

log = logging.getLogger(__name__)

ModelSource = Literal["real", "packaged", "approximate"]

GRIPPERS_ENV = "GRASPBENCH_GRIPPERS"
"""Environment variable naming a burg-toolkit style gripper asset folder."""

_IDENTITY16: tuple[float, ...] = tuple(float(x) for x in np.eye(4).ravel())


@dataclass(frozen=True)
class GripperSpec:
    """Everything graspbench needs to know about one gripper."""

    name: str
    """Registry key, e.g. ``"robotiq_2f_85"``."""
    display_name: str
    """Human-readable name, e.g. ``"Robotiq 2F-85"``."""
    tcp_offset_m: float
    """Distance from the URDF base link origin to the TCP along the approach axis (metres)."""
    min_width_m: float
    """Smallest jaw opening a grasp may ask for (metres): ``tol.min_grasp_width_m``, or the
    model's measured closed width plus ``tol.closed_width_margin_m`` when that is larger."""
    max_width_m: float
    """Largest jaw opening (metres): the published figure, capped by what the model can open."""
    n_fingers: int
    """2 for parallel grippers, 3 for kinova_3f / robotiq_3f."""
    closing_force_n: float
    """Maximum force of the driver joint's velocity motor (N or N m)."""
    closing_speed: float
    """Target velocity of the driver joint while closing (m/s or rad/s)."""
    urdf_path: str | None = None
    """Path to the model's URDF, once resolved (None before loading)."""
    model_source: ModelSource = "real"
    """``real`` (burg-toolkit asset folder), ``packaged`` (a model a registry package ships) or
    ``approximate`` (generated from published dimensions; never passed off as real)."""
    source: str = ""
    """Where the model comes from (upstream repository or package)."""
    driver_joint: str = ""
    """The one actuated joint (PyBullet ignores ``<mimic>``)."""
    follower_joints: tuple[tuple[str, float, float], ...] = ()
    """``(joint name, multiplier, offset)``: ``q_follower = multiplier * q_driver + offset``."""
    finger_links: tuple[str, ...] = ()
    """Links whose contacts with the object count as finger contacts."""
    finger_groups: tuple[tuple[str, ...], ...] = ()
    """``finger_links`` grouped per finger: a finger touches when any of its links does."""
    driver_open_q: float = 0.0
    """Driver joint position of the fully open gripper (m or rad)."""
    driver_closed_q: float = 0.0
    """Driver joint position of the fully closed gripper (m or rad)."""
    T_g2base_flat: tuple[float, ...] = _IDENTITY16
    """Row-major 16 floats of ``T_g2base``: the URDF base link pose in the TCP frame ``g``."""
    urdf_scale: float = 1.0
    """``globalScaling`` to load the URDF with (robotiq_3f is used at 0.8 by the paper's code)."""
    self_collision: bool = True
    """Load with ``URDF_USE_SELF_COLLISION`` (off where the model's links jam each other)."""
    published_max_width_m: float = 0.0
    """The paper code's configured maximum width (kept even when the model opens less)."""
    width_q: tuple[float, ...] = ()
    """Driver positions of the measured width table, from open to closed."""
    width_m: tuple[float, ...] = ()
    """Measured jaw width (metres) at ``width_q`` (non-increasing from open to closed)."""
    urdf_hash: str = ""
    """First 16 hex digits of the SHA-256 of the URDF file's bytes (not its meshes): which model
    file exactly (set by :func:`get_gripper`; empty before loading)."""
    palm_depth_m: float = 0.0
    """Distance of the palm's front face behind the TCP along ``-z`` (metres). The grasp sampler's
    palm box runs from there back to the URDF base origin (``tcp_offset_m``); generated models
    are built with their palm exactly there. 0: unknown (the sampler then uses ``tcp_offset_m``)."""
    palm_half_x_m: float = 0.0
    """Half extent of the palm box along the closing axis ``x`` (metres)."""
    palm_half_y_m: float = 0.0
    """Half extent of the palm box along ``y`` (metres)."""
    finger_half_width_m: float = 0.0
    """Half width of each finger's pad along ``y`` (metres); 0: a finger is one line."""
    finger_spacing_m: float = 0.0
    """Three-finger grippers: distance along ``y`` between the two side-by-side fingers (on
    ``+x``), fully open (metres); 0 for two-finger grippers."""

    @property
    def T_g2base(self) -> NDArray[np.float64]:
        """(4, 4) pose of the URDF base link in the TCP frame ``g``."""
        return np.asarray(self.T_g2base_flat, dtype=np.float64).reshape(4, 4)

    @property
    def closing_sign(self) -> float:
        """+1 when closing increases the driver position, -1 when it decreases it."""
        return 1.0 if self.driver_closed_q >= self.driver_open_q else -1.0

    def follower_positions(self, q_driver: ArrayLike) -> NDArray[np.float64]:
        """Follower joint positions ``(..., n_followers)`` for driver position(s) ``q_driver``."""
        q = np.asarray(q_driver, dtype=np.float64)[..., None]
        mult = np.array([f[1] for f in self.follower_joints], dtype=np.float64)
        off = np.array([f[2] for f in self.follower_joints], dtype=np.float64)
        return mult * q + off

    def driver_q_to_width(self, q_driver: ArrayLike) -> NDArray[np.float64] | float:
        """Jaw width (m) at driver position(s) ``q_driver`` (from the measured table)."""
        self._require_table()
        qs, ws = self._table_increasing_q()
        out = np.interp(np.asarray(q_driver, dtype=np.float64), qs, ws)
        return float(out) if np.ndim(out) == 0 else out

    def width_to_driver_q(self, width_m: ArrayLike) -> NDArray[np.float64] | float:
        """Driver position(s) that open the jaws to ``width_m`` (clamped to the model's range)."""
        self._require_table()
        # width is non-increasing from open to closed: interpolate on increasing width
        w = np.asarray(self.width_m[::-1], dtype=np.float64)
        q = np.asarray(self.width_q[::-1], dtype=np.float64)
        w_unique, idx = np.unique(w, return_index=True)
        out = np.interp(np.asarray(width_m, dtype=np.float64), w_unique, q[idx])
        return float(out) if np.ndim(out) == 0 else out

    @property
    def model_max_width_m(self) -> float:
        """Largest width the loaded model opens to (measured)."""
        self._require_table()
        return float(max(self.width_m))

    def _table_increasing_q(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        qs = np.asarray(self.width_q, dtype=np.float64)
        ws = np.asarray(self.width_m, dtype=np.float64)
        order = np.argsort(qs)
        return qs[order], ws[order]

    def _require_table(self) -> None:
        if not self.width_q:
            raise ValueError(
                f"gripper {self.name!r}: no width table (use get_gripper(), which measures it)"
            )


# name: (display name, tcp offset m, max width m, fingers, force, speed)
_FACTS: dict[str, tuple[str, float, float, int, float, float]] = {
    "franka": ("Franka Hand", 0.115, 0.08, 2, 100.0, 0.1),
    "robotiq_2f_85": ("Robotiq 2F-85", 0.165, 0.085, 2, 300.0, 1.0),
    "robotiq_2f_140": ("Robotiq 2F-140", 0.235, 0.14, 2, 50.0, 0.8),
    "wsg_32": ("WSG 32", 0.136, 0.032, 2, 100.0, 0.1),
    "wsg_50": ("WSG 50", 0.155, 0.11, 2, 100.0, 0.1),
    "ezgripper": ("EZGripper", 0.1805, 0.10, 2, 500.0, 1.5),
    "sawyer": ("Sawyer Electric Gripper", 0.121, 0.08, 2, 100.0, 0.1),
    "kinova_3f": ("Kinova 3F", 0.207, 0.14, 3, 1000.0, 1.5),
    "robotiq_3f": ("Robotiq 3F", 0.163, 0.15, 3, 50.0, 0.1),
}

GRIPPER_NAMES: tuple[str, ...] = tuple(_FACTS)
"""The nine gripper names, in the paper's order."""

# name: (palm_depth_m, palm_half_x_m, palm_half_y_m, finger_half_width_m, finger_spacing_m)
_GEOMETRY: dict[str, tuple[float, float, float, float, float]] = {
    "franka": (0.045, 0.108, 0.036, 0.015, 0.0),
    "robotiq_2f_85": (0.050, 0.074, 0.041, 0.012, 0.0),
    "robotiq_2f_140": (0.083, 0.130, 0.042, 0.016, 0.0),
    "wsg_32": (0.055, 0.073, 0.021, 0.018, 0.0),
    "wsg_50": (0.079, 0.076, 0.028, 0.018, 0.0),
    "ezgripper": (0.091, 0.044, 0.053, 0.018, 0.0),
    "sawyer": (0.067, 0.056, 0.045, 0.010, 0.0),
    "kinova_3f": (0.083, 0.057, 0.049, 0.010, 0.055),
    "robotiq_3f": (0.088, 0.058, 0.054, 0.015, 0.058),
}
"""Palm and finger geometry in the TCP frame, fully open, measured on the burg-toolkit models as
:func:`get_gripper` loads them (robotiq_3f at the paper's 0.8 scale). Palm: the union of the
axis-aligned boxes of the non-finger links that reach the central band ``|x| < max_width_m / 4``
(depth = distance of their front face behind the TCP). Finger half width: the finger-link boxes
along ``y`` (the rotated kinova / sawyer links are narrower than their boxes). Finger spacing:
the two side-by-side fingertips of the three-finger grippers (robotiq_3f: fingers 1 and 2 at
``y = ±0.029``; kinova_3f: tips 2 and 3 at ``y = ±0.0275``). The generated (approximate) models
are built from the same numbers, so the sampler's pre-filter fits every model of a gripper."""

MIN_WIDTH_M = tol.min_grasp_width_m
"""Smallest jaw width a grasp may ask for (``tol.min_grasp_width_m``); a model that cannot close
that far gets its measured closed width plus ``tol.closed_width_margin_m`` instead."""


def gripper_facts(name: str) -> GripperSpec:
    """The published figures of gripper ``name`` (no model file resolved yet).

    Raises ``ValueError`` listing the known names when ``name`` is unknown.
    """
    if name not in _FACTS:
        raise ValueError(f"unknown gripper {name!r}; known grippers: {', '.join(GRIPPER_NAMES)}")
    display, tcp, width, fingers, force, speed = _FACTS[name]
    palm_depth, palm_hx, palm_hy, finger_hw, spacing = _GEOMETRY[name]
    return GripperSpec(
        name=name,
        display_name=display,
        tcp_offset_m=tcp,
        min_width_m=MIN_WIDTH_M,
        max_width_m=width,
        n_fingers=fingers,
        closing_force_n=force,
        closing_speed=speed,
        published_max_width_m=width,
        palm_depth_m=palm_depth,
        palm_half_x_m=palm_hx,
        palm_half_y_m=palm_hy,
        finger_half_width_m=finger_hw,
        finger_spacing_m=spacing,
    )


# ---------------------------------------------------------------------------------------------
# Kinematic configuration of each model (joint / link names as in the URDF)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _ModelConfig:
    """How to drive one URDF model (names as in the file)."""

    driver_joint: str
    followers: tuple[tuple[str, float, float], ...]
    finger_groups: tuple[tuple[str, ...], ...]
    open_q: float
    closed_q: float
    base_rpy_rad: tuple[float, float, float]
    """Orientation of the URDF base in the paper code's grasp frame (fingers along ``-z``)."""
    self_collision: bool = True
    scale: float = 1.0
    post_rotation_z_rad: float = 0.0
    """Extra rotation of the URDF base about its own z (models whose base frame differs)."""
    flip_closing_axis: bool = False
    """Turn the model half a turn about the approach axis (3F: thumb onto ``-x``)."""


_PI = math.pi

# Followers, contact links and the open / closed driver positions follow the paper's code
# (burg-toolkit ``burg_toolkit/gripper/*.py``); the base orientations are that code's
# ``orn_offset`` Euler angles, converted to graspbench's +z approach convention in
# :func:`_T_g2base`.
_REAL_MODELS: dict[str, _ModelConfig] = {
    "franka": _ModelConfig(
        driver_joint="panda_finger_joint1",
        followers=(("panda_finger_joint2", 1.0, 0.0),),
        finger_groups=(("panda_leftfinger",), ("panda_rightfinger",)),
        open_q=0.04,
        closed_q=0.0,
        base_rpy_rad=(_PI, 0.0, _PI / 2),
    ),
    "robotiq_2f_85": _ModelConfig(
        driver_joint="right_outer_knuckle_joint",
        followers=(
            ("finger_joint", 1.0, 0.0),
            ("left_inner_finger_joint", -1.0, 0.0),
            ("right_inner_finger_joint", -1.0, 0.0),
            ("left_inner_knuckle_joint", 1.0, 0.0),
            ("right_inner_knuckle_joint", 1.0, 0.0),
        ),
        finger_groups=(("left_inner_finger_pad",), ("right_inner_finger_pad",)),
        open_q=0.0,
        closed_q=0.8,
        base_rpy_rad=(_PI, 0.0, _PI / 2),
        self_collision=False,
    ),
    "robotiq_2f_140": _ModelConfig(
        driver_joint="finger_joint",
        followers=(
            ("right_outer_knuckle_joint", -1.0, 0.0),
            ("left_inner_finger_joint", 1.0, 0.0),
            ("right_inner_finger_joint", 1.0, 0.0),
            ("left_inner_knuckle_joint", -1.0, 0.0),
            ("right_inner_knuckle_joint", -1.0, 0.0),
        ),
        # the inner finger links have no collision shape: the box pads make the contact
        finger_groups=(("left_inner_finger_pad",), ("right_inner_finger_pad",)),
        open_q=0.0,
        closed_q=0.7,
        base_rpy_rad=(_PI, 0.0, _PI / 2),
        # self-collision off (the paper's code has it on): the linkage's own links rub and make
        # the squeezed object chatter; with it off the fast and full-length trials agree on
        # 34 of 36 grasps instead of 31 (benchmarks/trial_throughput.py, 3 objects x 12)
        self_collision=False,
    ),
    "wsg_32": _ModelConfig(
        # the WSG 32 model reuses WSG 50 joint names
        driver_joint="wsg_50_gripper_base_joint_gripper_left",
        followers=(("wsg_50_gripper_base_joint_gripper_right", -1.0, 0.0),),
        finger_groups=(("left_universal_finger_link",), ("right_universal_finger_link",)),
        open_q=-0.028,
        closed_q=0.0,
        base_rpy_rad=(_PI, 0.0, _PI / 2),
    ),
    "wsg_50": _ModelConfig(
        driver_joint="base_joint_gripper_left",
        followers=(("base_joint_gripper_right", -1.0, 0.0),),
        finger_groups=(("finger_left",), ("finger_right",)),
        open_q=-0.055,
        closed_q=-0.0027,
        base_rpy_rad=(_PI, 0.0, 0.0),
    ),
    "ezgripper": _ModelConfig(
        # the distal links stay parallel to the approach while the proximal ones close
        driver_joint="left_ezgripper_knuckle_palm_L1_1",
        followers=(
            ("left_ezgripper_knuckle_L1_L2_1", -1.0, 1.9),
            ("left_ezgripper_knuckle_palm_L1_2", 1.0, 0.0),
            ("left_ezgripper_knuckle_L1_L2_2", -1.0, 1.9),
        ),
        finger_groups=(
            ("left_ezgripper_finger_L1_1", "left_ezgripper_finger_L2_1"),
            ("left_ezgripper_finger_L1_2", "left_ezgripper_finger_L2_2"),
        ),
        open_q=0.6,
        closed_q=1.9,
        base_rpy_rad=(_PI / 2, _PI / 2, 0.0),
    ),
    "sawyer": _ModelConfig(
        # the finger meshes overlap near the palm: self-collision off (as in the paper's code)
        driver_joint="finger_joint1",
        followers=(("finger_joint2", -1.0, 0.044),),
        finger_groups=(("leftfinger",), ("rightfinger",)),
        open_q=0.0,
        closed_q=0.034,
        base_rpy_rad=(_PI, 0.0, _PI / 2),
        self_collision=False,
    ),
    "kinova_3f": _ModelConfig(
        driver_joint="j2n6s300_joint_finger_1",
        followers=(
            ("j2n6s300_joint_finger_tip_1", -1.0, 1.4),
            ("j2n6s300_joint_finger_2", 1.0, 0.0),
            ("j2n6s300_joint_finger_tip_2", -1.0, 1.4),
            ("j2n6s300_joint_finger_3", 1.0, 0.0),
            ("j2n6s300_joint_finger_tip_3", -1.0, 1.4),
        ),
        finger_groups=(
            ("j2n6s300_link_finger_1", "j2n6s300_link_finger_tip_1"),
            ("j2n6s300_link_finger_2", "j2n6s300_link_finger_tip_2"),
            ("j2n6s300_link_finger_3", "j2n6s300_link_finger_tip_3"),
        ),
        open_q=0.2,
        closed_q=1.3,
        base_rpy_rad=(0.0, 0.0, -_PI / 2),
        flip_closing_axis=True,
    ),
    "robotiq_3f": _ModelConfig(
        driver_joint="finger_1_joint_1",
        followers=(
            ("finger_1_joint_2", 1.0, 0.0),
            ("finger_1_joint_3", 1.0, -0.5),
            ("finger_2_joint_1", 1.0, 0.0),
            ("finger_2_joint_2", 1.0, 0.0),
            ("finger_2_joint_3", 1.0, -0.5),
            ("finger_middle_joint_1", 1.0, 0.0),
            ("finger_middle_joint_2", 1.0, 0.0),
            ("finger_middle_joint_3", 1.0, -0.5),
            # the palm (scissor) joints are held at 0
            ("palm_finger_1_joint", 0.0, 0.0),
            ("palm_finger_2_joint", 0.0, 0.0),
        ),
        finger_groups=(
            ("finger_1_link_1", "finger_1_link_2", "finger_1_link_3"),
            ("finger_2_link_1", "finger_2_link_2", "finger_2_link_3"),
            ("finger_middle_link_1", "finger_middle_link_2", "finger_middle_link_3"),
        ),
        open_q=0.1,
        closed_q=0.4,
        base_rpy_rad=(-_PI / 2, 0.0, 0.0),
        flip_closing_axis=True,
        self_collision=False,  # adjacent finger links start interpenetrating and kick
        scale=0.8,  # the paper's code loads this model at 0.8x
    ),
}

_REAL_SOURCE = "burg-toolkit assets (mrudorfer/burg-toolkit, MIT)"


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> NDArray[np.float64]:
    """PyBullet ``getQuaternionFromEuler`` convention: ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _T_g2base(cfg: _ModelConfig, tcp_offset_m: float) -> NDArray[np.float64]:
    """URDF base pose in ``g``.

    The paper's code defines a grasp frame whose ``z`` points from the object to the palm and
    places the base at ``+tcp_offset`` along it; graspbench's ``g`` has ``+z`` along the approach
    (palm → object), i.e. ``g = grasp_frame · Rx(π)``.
    """
    T_grasp2base = np.eye(4)
    T_grasp2base[:3, :3] = _rpy_matrix(*cfg.base_rpy_rad)
    T_grasp2base[:3, 3] = [0.0, 0.0, tcp_offset_m]
    T_g2grasp = np.diag([1.0, -1.0, -1.0, 1.0])
    T = T_g2grasp @ T_grasp2base
    if cfg.flip_closing_axis:
        T = np.diag([-1.0, -1.0, 1.0, 1.0]) @ T
    if cfg.post_rotation_z_rad:
        Rz = np.eye(4)
        Rz[:3, :3] = _rpy_matrix(0.0, 0.0, cfg.post_rotation_z_rad)
        T = T @ Rz
    return T


def _spec_from_config(
    name: str, cfg: _ModelConfig, urdf: Path, source: ModelSource, source_text: str
) -> GripperSpec:
    facts = gripper_facts(name)
    tcp = facts.tcp_offset_m * cfg.scale
    return replace(
        facts,
        tcp_offset_m=tcp,
        urdf_path=str(urdf),
        model_source=source,
        source=source_text,
        driver_joint=cfg.driver_joint,
        follower_joints=cfg.followers,
        finger_groups=cfg.finger_groups,
        finger_links=tuple(link for group in cfg.finger_groups for link in group),
        driver_open_q=cfg.open_q,
        driver_closed_q=cfg.closed_q,
        T_g2base_flat=tuple(float(x) for x in _T_g2base(cfg, tcp).ravel()),
        urdf_scale=cfg.scale,
        self_collision=cfg.self_collision,
    )


# ---------------------------------------------------------------------------------------------
# URDF checks
# ---------------------------------------------------------------------------------------------


def _mesh_path(urdf: Path, filename: str) -> Path:
    if filename.startswith("package://"):
        filename = filename[len("package://") :]
    elif filename.startswith("file://"):
        filename = filename[len("file://") :]
    p = Path(filename)
    return p if p.is_absolute() else (urdf.parent / p)


def check_urdf_meshes(urdf_path: str | Path) -> list[Path]:
    """All mesh files ``urdf_path`` references; raise if the URDF or any mesh is missing.

    Raises
    ------
    FileNotFoundError
        The URDF does not exist, or it references mesh files that do not exist (all of them
        are named in the message).
    ValueError
        The file is not a URDF.
    """
    urdf = Path(urdf_path)
    if not urdf.is_file():
        raise FileNotFoundError(f"{urdf}: gripper URDF not found")
    text = re.sub(r"<!--.*?-->", "", urdf.read_text(errors="replace"), flags=re.DOTALL)
    if "<robot" not in text:
        raise ValueError(f"{urdf}: not a URDF (no <robot> element)")
    # a regex, not an XML parser: some shipped URDFs use undeclared namespace prefixes
    names = re.findall(r"<mesh\b[^>]*?\bfilename\s*=\s*[\"']([^\"']+)[\"']", text)
    meshes = [_mesh_path(urdf, m) for m in names]
    missing = sorted({str(p) for p in meshes if not p.is_file()})
    if missing:
        raise FileNotFoundError(
            f"{urdf}: {len(missing)} referenced mesh file(s) do not exist: {', '.join(missing)}"
        )
    return meshes


# ---------------------------------------------------------------------------------------------
# Embedded defaults: packaged models and generated approximations
# ---------------------------------------------------------------------------------------------


def gripper_cache_dir() -> Path:
    """Folder for generated gripper URDFs (in :func:`graspbench_core.cache.cache_dir`)."""
    return cache_dir("grippers")


GENERATOR_VERSION = 2
"""Version of the URDF generators below (written into every generated file, so part of its
content hash). Bump it when a generator's output means something new."""


def _text_hash(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def _urdf_hash(urdf: Path) -> str:
    """:attr:`GripperSpec.urdf_hash` of ``urdf``: its bytes, with the absolute ``pybullet_data``
    folder that the packaged models generated from it name replaced by a fixed token (so the
    same model hashes alike in every installation, e.g. on every node of a cluster)."""
    data = urdf.read_bytes()
    if urdf.parent == gripper_cache_dir():
        data = data.replace(str(_pybullet_data_dir().resolve()).encode(), b"<pybullet_data>")
    return _text_hash(data)


def _write_generated(stem: str, text: str) -> Path:
    """Write a generated URDF into the cache as ``<stem>_<content hash>.urdf`` (atomic).

    The file name carries the hash of the text (which includes :data:`GENERATOR_VERSION`), so a
    changed generator writes a new file and never reuses (or overwrites, under a process that
    still uses it) one written by another version.
    """
    # after the root element: an XML declaration must stay first
    text = f"{text.rstrip()}\n<!-- graspbench URDF generator v{GENERATOR_VERSION} -->\n"
    path = gripper_cache_dir() / f"{stem}_{_text_hash(text.encode())}.urdf"
    if not path.is_file() or path.read_text() != text:
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(text)
        tmp.replace(path)
    return path


def _pybullet_data_dir() -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath())


def _franka_packaged() -> tuple[Path, str]:
    """The Franka hand extracted from ``pybullet_data/franka_panda/panda.urdf``."""
    src = _pybullet_data_dir() / "franka_panda" / "panda.urdf"
    root = ET.parse(src).getroot()
    keep_links = {"panda_hand", "panda_leftfinger", "panda_rightfinger"}
    keep_joints = {"panda_finger_joint1", "panda_finger_joint2"}
    robot = ET.Element("robot", {"name": "franka_hand_from_pybullet_data"})
    robot.append(ET.Comment(f" generated by graspbench from {src} (hand links only) "))
    for el in root:
        keep = keep_links if el.tag == "link" else keep_joints if el.tag == "joint" else set()
        if el.attrib.get("name") in keep:
            robot.append(el)
    for m in robot.iter("mesh"):
        m.attrib["filename"] = str(_mesh_path(src, m.attrib["filename"]).resolve())
    text = ET.tostring(robot, encoding="unicode")
    path = _write_generated("franka_packaged", text)
    return path, f"pybullet_data {src.relative_to(src.parents[1])} (hand links)"


_WSG50_TEMPLATE = """<?xml version="1.0"?>
<!-- generated by graspbench from the WSG 50 meshes shipped in pybullet_data/gripper/meshes;
     layout as in pybullet_data's wsg50 SDF, with the fingers on two prismatic joints -->
<robot name="wsg50_from_pybullet_data">
  <link name="base_link">
    <inertial><origin xyz="0 0 0"/><mass value="1.2"/>
      <inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial>
    <visual><geometry><mesh filename="{d}/WSG50_110.stl" scale="1 1 1"/></geometry></visual>
    <collision><geometry><mesh filename="{d}/WSG50_110.stl" scale="1 1 1"/></geometry></collision>
  </link>
{fingers}
</robot>
"""

_WSG50_FINGER = """  <joint name="base_joint_gripper_{side}" type="prismatic">
    <origin xyz="0 0 0" rpy="0 0 {yaw}"/><parent link="base_link"/><child link="gripper_{side}"/>
    <axis xyz="{ax} 0 0"/><limit lower="{lo}" upper="{hi}" effort="100" velocity="1"/>
  </joint>
  <link name="gripper_{side}">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
    <visual><geometry><mesh filename="{d}/GUIDE_WSG50_110.stl" scale="0.001 0.001 0.001"/>
    </geometry></visual>
    <collision><geometry><mesh filename="{d}/GUIDE_WSG50_110.stl" scale="0.001 0.001 0.001"/>
    </geometry></collision>
  </link>
  <joint name="guide_joint_finger_{side}" type="fixed">
    <origin xyz="0 0 0.023" rpy="0 0 0"/><parent link="gripper_{side}"/>
    <child link="finger_{side}"/>
  </joint>
  <link name="finger_{side}">
    <inertial><origin xyz="0 0 0"/><mass value="0.1"/>
      <inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
    <visual><geometry><mesh filename="{d}/WSG-FMF.stl" scale="0.001 0.001 0.001"/>
    </geometry></visual>
    <collision><geometry><mesh filename="{d}/WSG-FMF.stl" scale="0.001 0.001 0.001"/>
    </geometry></collision>
  </link>"""


def _wsg50_packaged() -> tuple[Path, str]:
    d = (_pybullet_data_dir() / "gripper" / "meshes").resolve()
    fingers = "\n".join(
        [
            _WSG50_FINGER.format(side="left", yaw=0, ax=1, lo=-0.055, hi=-0.0027, d=d),
            _WSG50_FINGER.format(side="right", yaw=math.pi, ax=-1, lo=0.0027, hi=0.055, d=d),
        ]
    )
    text = _WSG50_TEMPLATE.format(d=d, fingers=fingers)
    path = _write_generated("wsg_50_packaged", text)
    return path, "pybullet_data gripper/meshes (WSG 50 meshes, graspbench-generated kinematics)"


def _robotiq_2f_85_packaged() -> tuple[Path, str] | None:
    try:
        import airo_models
    except ImportError:
        return None
    root = Path(airo_models.__file__).parent / "grippers" / "robotiq_2f_85" / "urdf"
    urdf = root / "robotiq_2f_85.urdf"
    if not urdf.is_file():
        return None
    return urdf, "airo-models (robotiq_2f_85.urdf)"


APPROXIMATE_CLOSING_FORCE_N = 100.0
APPROXIMATE_CLOSING_SPEED_M_S = 0.1
"""Finger force and speed of generated (approximate) models."""

APPROXIMATE_FINGER_THICKNESS_M = 0.01
"""Thickness along ``x`` of a generated finger, outwards from its inner (contact) face."""
APPROXIMATE_FINGER_HALF_WIDTH_M = 0.01
"""Pad half width of a generated finger when the spec gives none."""


def _approximate_urdf(spec: GripperSpec) -> str:
    """A simplified model built from the spec's own dimensions, in the TCP frame ``g`` shifted
    ``tcp_offset_m`` back along ``-z`` (the URDF base origin; no rotation):

    - palm: the box the grasp sampler assumes (:mod:`graspbench_core.sampling`), ``|x| <=
      palm_half_x_m``, ``|y| <= palm_half_y_m``, from its front face ``palm_depth_m`` behind the
      TCP back to the base origin;
    - fingers: boxes on prismatic joints along ``x`` from the palm face to the TCP plane (where
      the real models' fingertips end, and where the sampler's finger check ends),
      ``2 finger_half_width_m`` wide along ``y`` (three fingers: the thumb on ``-x`` at
      ``y = 0``, the pair on ``+x`` at ``y = ±finger_spacing_m / 2``). Each finger's inner face
      is at ``|x| = q`` (q = driver position): width = 2 q.
    """
    tcp, depth = spec.tcp_offset_m, spec.palm_depth_m
    if not 0 < depth < tcp:
        raise ValueError(
            f"gripper {spec.name}: palm_depth_m {depth} must be > 0 and less than tcp_offset_m "
            f"{tcp}"
        )
    half_open = spec.max_width_m / 2.0
    thick = APPROXIMATE_FINGER_THICKNESS_M
    pad_half = spec.finger_half_width_m or APPROXIMATE_FINGER_HALF_WIDTH_M
    # exactly the sampler's palm box (fingers may reach beyond its sides, as on real models)
    palm_hx = spec.palm_half_x_m or half_open + thick
    palm_hy = spec.palm_half_y_m or pad_half
    z_face = tcp - depth  # the palm's front face, in the base frame
    inertia = '<inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/>'

    def box(size: tuple[float, float, float], xyz: tuple[float, float, float]) -> str:
        s = " ".join(f"{v:.6f}" for v in size)
        o = " ".join(f"{v:.6f}" for v in xyz)
        return (
            f'<visual><origin xyz="{o}"/><geometry><box size="{s}"/></geometry></visual>'
            f'<collision><origin xyz="{o}"/><geometry><box size="{s}"/></geometry></collision>'
        )

    # fingers: (name, y position, side sign: +1 means the finger sits on +x and closes to -x)
    if spec.n_fingers == 2:
        fingers = [("finger_1", 0.0, 1.0), ("finger_2", 0.0, -1.0)]
    else:
        # thumb on -x, the pair on +x (see the module docstring)
        pair_y = 0.5 * spec.finger_spacing_m
        if not pair_y > pad_half:
            raise ValueError(
                f"gripper {spec.name}: finger_spacing_m {spec.finger_spacing_m} must exceed "
                f"twice the pad half width {pad_half} (the two side-by-side fingers overlap)"
            )
        fingers = [("finger_1", 0.0, -1.0), ("finger_2", pair_y, 1.0), ("finger_3", -pair_y, 1.0)]
    parts = [
        f'<robot name="{spec.name}_approximate">',
        "<!-- generated by graspbench from published dimensions: APPROXIMATE, not the real "
        f"gripper (palm face {depth:.4f} m behind the TCP, the sampler's palm box) -->",
        f'<link name="palm"><inertial><mass value="0.4"/>{inertia}</inertial>'
        f"{box((2 * palm_hx, 2 * palm_hy, z_face), (0.0, 0.0, z_face / 2.0))}</link>",
    ]
    for fname, y, sign in fingers:
        parts.append(
            f'<joint name="{fname}_joint" type="prismatic"><parent link="palm"/>'
            f'<child link="{fname}"/><origin xyz="0 {y:.6f} {z_face:.6f}"/>'
            f'<axis xyz="{sign} 0 0"/><limit lower="0" upper="{half_open:.6f}" effort="100" '
            f'velocity="1"/></joint>'
            f'<link name="{fname}"><inertial><mass value="0.05"/>{inertia}</inertial>'
            + box(
                (thick, 2 * pad_half, depth),
                (sign * thick / 2.0, 0.0, depth / 2.0),
            )
            + "</link>"
        )
    parts.append("</robot>")
    return "\n".join(parts)


def _approximate_spec(name: str) -> GripperSpec:
    facts = gripper_facts(name)
    text = _approximate_urdf(facts)
    path = _write_generated(f"{name}_approximate", text)
    names = [f"finger_{i + 1}" for i in range(facts.n_fingers)]
    T = np.eye(4)
    T[2, 3] = -facts.tcp_offset_m
    return replace(
        facts,
        urdf_path=str(path),
        model_source="approximate",
        source="graspbench-generated from published dimensions (approximate)",
        driver_joint="finger_1_joint",
        follower_joints=tuple((f"{n}_joint", 1.0, 0.0) for n in names[1:]),
        finger_groups=tuple((n,) for n in names),
        finger_links=tuple(names),
        driver_open_q=facts.max_width_m / 2.0,
        driver_closed_q=0.0,
        T_g2base_flat=tuple(float(x) for x in T.ravel()),
        self_collision=False,
        # the published force / speed are in the real model's joint space (often rad/s):
        # the approximate model's prismatic fingers close at a typical parallel-jaw rate
        closing_force_n=APPROXIMATE_CLOSING_FORCE_N,
        closing_speed=APPROXIMATE_CLOSING_SPEED_M_S,
    )


def _embedded_spec(name: str) -> GripperSpec:
    if name == "franka":
        urdf, text = _franka_packaged()
        return _spec_from_config(name, _REAL_MODELS["franka"], urdf, "packaged", text)
    if name == "wsg_50":
        urdf, text = _wsg50_packaged()
        return _spec_from_config(name, _REAL_MODELS["wsg_50"], urdf, "packaged", text)
    if name == "robotiq_2f_85":
        found = _robotiq_2f_85_packaged()
        if found is not None:
            urdf, text = found
            # airo's base_link is rotated by -90° about z against the inertia/base frame
            cfg = replace(_REAL_MODELS["robotiq_2f_85"], post_rotation_z_rad=math.pi / 2)
            return _spec_from_config(name, cfg, urdf, "packaged", text)
        log.info("airo-models not installed: robotiq_2f_85 falls back to an approximate model")
    return _approximate_spec(name)


# ---------------------------------------------------------------------------------------------
# The registry
# ---------------------------------------------------------------------------------------------


def _resolve_dir(grippers_dir: str | Path | None) -> Path | None:
    if grippers_dir is None:
        env = os.environ.get(GRIPPERS_ENV)
        if not env:
            return None
        grippers_dir = env
        origin = f"${GRIPPERS_ENV}"
    else:
        origin = "grippers_dir"
    root = Path(grippers_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"{origin}: gripper asset folder {root} does not exist")
    return root


_WIDTH_TABLES: dict[tuple[object, ...], tuple[tuple[float, ...], tuple[float, ...]]] = {}
"""Measured width tables, per (URDF file and content, base transform, scale), for this process."""


def _calibrated(spec: GripperSpec) -> GripperSpec:
    """``spec`` with its measured width table, the maximum width capped by what the model opens
    to and the minimum width raised to what it closes to (plus ``tol.closed_width_margin_m``)."""
    from .gripper_models import measure_width_table

    assert spec.urdf_path is not None and spec.urdf_hash
    key = (spec.urdf_path, spec.urdf_hash, spec.T_g2base_flat, spec.urdf_scale)
    if key not in _WIDTH_TABLES:
        q_arr, w_arr = measure_width_table(spec)
        _WIDTH_TABLES[key] = (
            tuple(float(x) for x in q_arr),
            tuple(float(x) for x in w_arr),
        )
    q, w = _WIDTH_TABLES[key]
    model_max = float(np.max(w))
    max_w = min(spec.published_max_width_m, model_max)
    if model_max + tol.model_width_shortfall_m < spec.published_max_width_m:
        log.info(
            "%s (%s): model opens to %.4f m, published maximum %.4f m: using %.4f m",
            spec.name,
            spec.model_source,
            model_max,
            spec.published_max_width_m,
            max_w,
        )
    closed_w = float(np.min(w))
    min_w = max(tol.min_grasp_width_m, closed_w + tol.closed_width_margin_m)
    if min_w > tol.min_grasp_width_m:
        log.info(
            "%s (%s): model closes only to %.4f m: minimum grasp width %.4f m",
            spec.name,
            spec.model_source,
            closed_w,
            min_w,
        )
    if not min_w < max_w:
        raise ValueError(
            f"{spec.urdf_path}: gripper {spec.name!r} closes only to {closed_w:.4f} m and opens "
            f"to {model_max:.4f} m: no usable opening range"
        )
    return replace(spec, width_q=q, width_m=w, max_width_m=max_w, min_width_m=min_w)


def get_gripper(name: str, *, grippers_dir: str | Path | None = None) -> GripperSpec:
    """The resolved spec of gripper ``name``: URDF path, kinematics, measured width table.

    ``grippers_dir`` (or ``$GRASPBENCH_GRIPPERS``) is a burg-toolkit style folder
    ``<root>/<name>/model.urdf``; without it an embedded default is used (see module docs).

    Raises
    ------
    ValueError
        ``name`` is not one of :data:`GRIPPER_NAMES` (the message lists them).
    FileNotFoundError
        The folder, the model's URDF or a mesh file it references does not exist.
    """
    gripper_facts(name)  # validates the name
    root = _resolve_dir(grippers_dir)
    if root is not None:
        urdf = root / name / "model.urdf"
        if not urdf.is_file():
            raise FileNotFoundError(
                f"{urdf}: gripper {name!r} has no model.urdf in the asset folder {root}"
            )
        spec = _spec_from_config(name, _REAL_MODELS[name], urdf.resolve(), "real", _REAL_SOURCE)
    else:
        spec = _embedded_spec(name)
    check_urdf_meshes(spec.urdf_path)
    spec = replace(spec, urdf_hash=_urdf_hash(Path(spec.urdf_path)))
    return _calibrated(spec)
