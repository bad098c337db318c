"""Gripper specs and the facts of the nine grippers of the paper (the registry's data).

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
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..tolerances import tol

__all__ = [
    "GRIPPERS_ENV",
    "GRIPPER_NAMES",
    "MIN_WIDTH_M",
    "GripperSpec",
    "ModelSource",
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
