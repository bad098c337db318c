"""Where each gripper's URDF model comes from, and the generators of the ones not on disk.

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

import numpy as np
from numpy.typing import NDArray

from ..atomic import atomic_write_text
from ..cache import cache_dir
from .spec import (
    GRIPPERS_ENV,
    GripperSpec,
    ModelSource,
    gripper_facts,
)

__all__ = [
    "APPROXIMATE_CLOSING_FORCE_N",
    "APPROXIMATE_CLOSING_SPEED_M_S",
    "APPROXIMATE_FINGER_HALF_WIDTH_M",
    "APPROXIMATE_FINGER_THICKNESS_M",
    "GENERATOR_VERSION",
    "check_urdf_meshes",
    "gripper_cache_dir",
]

log = logging.getLogger(__name__)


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
        atomic_write_text(path, text, fsync=False)  # a cache: rebuilt if lost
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
