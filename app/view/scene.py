"""The 3D scene of one client: pure pose helpers and :class:`SceneView`, which owns the nodes.

Poses follow PROTOCOL.md: ``T_w2o_gt = T_w2c @ T_c2o_gt`` (the physical object, green),
``T_w2o_est = T_w2c @ T_c2o_est`` (the estimate, red, display only), and the gripper at
``T_w2g_est = T_w2o_est @ T_o2g`` (where the grasp is executed) with a faint ghost at
``T_w2g_gt = T_w2o_gt @ T_o2g``. viser quaternions are ``wxyz``; conversions go through
:mod:`graspbench_core.transforms` only.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import trimesh
import viser
from numpy.typing import NDArray

from graspbench_core.grippers.display import GripperDisplay
from graspbench_core.meshes import decimated
from graspbench_core.transforms import (
    invert,
    make_transform,
    matrix_to_quat_wxyz,
    quat_wxyz_to_matrix,
)
from graspbench_core.vocabulary import OUTCOME_COLORS

__all__ = [
    "COLOR_EST",
    "COLOR_GT",
    "GT_STYLES",
    "PARTS",
    "UNTESTED_COLOR",
    "SceneView",
    "batched_wxyz_xyz",
    "distance_rgb",
    "frame_grasp",
    "frustum_fov_aspect",
    "grasp_glyph",
    "hex_to_rgb",
    "outcome_rgb",
    "wxyz_xyz",
]

COLOR_GT = (40, 170, 60)
"""The physical object at its true pose."""
COLOR_EST = (225, 30, 30)
"""The object at the estimated pose (semi-transparent, never collides)."""
COLOR_EST_GRIPPER = (185, 35, 35)
"""The gripper executing the grasp at the estimated pose (a darker red than the EST object)."""
EST_OPACITY = 0.22
"""The estimate's faint fill; its red wireframe (:data:`EST_WIRE_FACES`) keeps it apart from the
GT at any error (a translucent red inside a green object alone blends into brown)."""
EST_WIRE_FACES = 700
"""The estimate's wireframe is drawn on a copy decimated to about this many faces."""
CONTEXT_COLOR = (170, 170, 178)
CONTEXT_OPACITY = 0.18
"""The image's other objects: faded grey, so they never hide the grasp."""
AXES_COLOR = (90, 90, 100)
"""The world axes (off by default): neutral, never the outcome colours."""
GHOST_OPACITY = 0.18
GT_TRANSLUCENT_OPACITY = 0.3
"""The GT object's opacity when drawn translucent (on request, and while the overlay is on)."""
GT_STYLES: tuple[str, ...] = ("solid", "translucent", "wireframe")
"""How the GT object is drawn."""
PARTS: tuple[str, ...] = (
    "gt", "est", "context", "candidates", "ghost", "gripper", "axes",
)  # fmt: skip
"""What the view's toggles show or hide: the GT object, the estimate (object, its label and the
error line), the image's other objects, the grasp candidates, the ghost gripper at the GT pose,
the executing gripper, the world axes."""
PARTS_SHOWN_AT_START: dict[str, bool] = {p: p != "axes" for p in PARTS}
"""Every part but the world axes."""
_PART_NODES: dict[str, tuple[str, ...]] = {
    "gt": ("object_gt", "label_gt", "leader_gt"),
    "est": ("object_est", "object_est_wire", "label_est", "leader_est", "error_line"),
    "context": (),  # every ctx:* node
    "candidates": ("candidates", "selected"),
    "ghost": ("gripper_gt",),
    "gripper": ("gripper_est",),
    "axes": ("world", "world_labels"),
}
ERROR_LINE_COLOR = (20, 20, 20)
CONTACT_COLOR = (255, 140, 0)
"""Contact points of the replay frame shown (orange)."""
PENETRATION_COLOR = (255, 0, 255)
"""The deepest penetration point of a collision (magenta)."""
UNTESTED_COLOR = (150, 150, 160)
"""Grasp candidates without an outcome yet."""
SELECTED_COLOR = (255, 200, 0)
_NO_SHADOW = {"cast_shadow": False, "receive_shadow": False}


def hex_to_rgb(color: str) -> tuple[int, int, int]:
    """``"#2ca02c"`` → ``(44, 160, 44)``."""
    c = color.lstrip("#")
    return (int(c[0:2], 16), int(c[2:4], 16), int(c[4:6], 16))


def outcome_rgb(outcome: str | None) -> tuple[int, int, int]:
    """The figures' colour of ``outcome`` (grey when None / unknown)."""
    if outcome is None or outcome not in OUTCOME_COLORS:
        return UNTESTED_COLOR
    return hex_to_rgb(OUTCOME_COLORS[outcome])


def wxyz_xyz(T: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(4, 4) pose → viser ``(wxyz, position)``."""
    T = np.asarray(T, dtype=np.float64)
    return matrix_to_quat_wxyz(T[:3, :3]), T[:3, 3].copy()


def batched_wxyz_xyz(T: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(N, 4, 4) poses → ``(wxyzs (N, 4), positions (N, 3))``."""
    T = np.asarray(T, dtype=np.float64).reshape(-1, 4, 4)
    wxyzs = np.array([matrix_to_quat_wxyz(R) for R in T[:, :3, :3]]).reshape(-1, 4)
    return wxyzs, T[:, :3, 3].copy()


def frustum_fov_aspect(K: NDArray[np.float64]) -> tuple[float, float]:
    """Vertical field of view (rad) and aspect of a pinhole ``K`` whose principal point is the
    image centre (BOP files carry no image size)."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    h, w = 2.0 * cy, 2.0 * cx
    return float(2.0 * np.arctan2(h / 2.0, fy)), float((w / fx) / (h / fy))


def grasp_glyph(*, depth_m: float = 0.02, bar_m: float = 0.0007) -> tuple[NDArray, NDArray]:
    """A light two-finger glyph in the gripper frame for a **unit** jaw width.

    Fingers at ``x = ±0.5`` (scale the instance's x by the grasp width), running from the TCP
    back along ``-z`` by ``depth_m``, joined by a bar; plus a short approach stem.
    Returns ``(vertices (V, 3) float32, faces (F, 3) uint32)``.
    """
    parts = [
        trimesh.creation.box(
            extents=(0.04, bar_m, depth_m), transform=make_transform(t=(-0.5, 0, -depth_m / 2))
        ),
        trimesh.creation.box(
            extents=(0.04, bar_m, depth_m), transform=make_transform(t=(0.5, 0, -depth_m / 2))
        ),
        trimesh.creation.box(
            extents=(1.04, bar_m, bar_m), transform=make_transform(t=(0, 0, -depth_m))
        ),
        trimesh.creation.box(
            extents=(0.04, bar_m, depth_m), transform=make_transform(t=(0, 0, -1.5 * depth_m))
        ),
    ]
    m = trimesh.util.concatenate(parts)
    assert isinstance(m, trimesh.Trimesh)  # meshes concatenate to a mesh
    return np.asarray(m.vertices, dtype=np.float32), np.asarray(m.faces, dtype=np.uint32)


class SceneView:
    """The nodes of one scene API (a client's ``client.scene``, or an export server's scene).

    Every ``set_*`` method replaces or updates its nodes; :meth:`apply_frame` moves the gripper,
    its links and the physical object for one replay frame (callers wrap it in ``atomic()``).
    """

    def __init__(self, scene: viser.SceneApi) -> None:
        self.scene = scene
        self._nodes: dict[str, Any] = {}
        self._link_nodes: dict[str, list[Any]] = {}
        self._ghost_nodes: dict[str, list[Any]] = {}
        self._gripper_key: Any = None
        self._glyph = grasp_glyph()
        self.gripper_pose: NDArray[np.float64] | None = None
        self.shown: dict[str, bool] = dict(PARTS_SHOWN_AT_START)
        """Which :data:`PARTS` are visible (the view's toggles)."""
        self.gt_style = "solid"
        self._overlay_on = False
        self._gt: tuple[trimesh.Trimesh, NDArray[np.float64]] | None = None
        self._gripper_hidden = True
        self._add_static()

    # ---- static ---------------------------------------------------------------------------
    def _add_static(self) -> None:
        # shadows cost most of a software-rendered frame (headless browsers, VMs): off
        self.scene.configure_default_lights(enabled=True, cast_shadow=False)
        axes = np.stack([np.zeros((3, 3)), 0.1 * np.eye(3)], axis=1)  # (3 axes, 2 ends, xyz)
        self._nodes["world"] = self.scene.add_line_segments(
            "/world_axes",
            axes.astype(np.float32),
            AXES_COLOR,
            thickness=2.0,
            thickness_units="screen",
            visible=self.shown["axes"],
        )
        self._nodes["world_labels"] = self.scene.add_frame(
            "/world_axes_labels", show_axes=False, visible=self.shown["axes"]
        )
        for name, tip in zip("xyz", axes[:, 1], strict=True):
            self.scene.add_label(
                f"/world_axes_labels/{name}", f"world {name}", position=tuple(tip * 1.1)
            )
        self._nodes["grid"] = self.scene.add_grid(
            "/ground", width=1.0, height=1.0, cell_size=0.05, plane="xy"
        )

    def _mesh(self, name: str, vertices: Any, faces: Any, **kwargs: Any) -> Any:
        """``add_mesh_simple`` without shadows."""
        return self.scene.add_mesh_simple(name, vertices, faces, **_NO_SHADOW, **kwargs)

    def _remove(self, key: str) -> None:
        node = self._nodes.pop(key, None)
        if node is not None:
            node.remove()

    # ---- camera and context ---------------------------------------------------------------
    def set_camera(self, T_w2c: NDArray[np.float64], K: NDArray[np.float64]) -> None:
        """The camera as a frustum at ``T_w2c`` (OpenCV convention, as BOP's)."""
        fov, aspect = frustum_fov_aspect(K)
        wxyz, pos = wxyz_xyz(T_w2c)
        self._remove("camera")
        self._nodes["camera"] = self.scene.add_camera_frustum(
            "/camera", fov=fov, aspect=aspect, scale=0.08, thickness=0.002, wxyz=wxyz, position=pos
        )

    def set_context(
        self, meshes: Sequence[tuple[str, trimesh.Trimesh, NDArray[np.float64]]]
    ) -> None:
        """The image's other objects, faded translucent grey and unlabelled, at their GT poses:
        ``(label, mesh, T_w2o)`` each, drawn as the node ``/context/<label>`` (the previous
        context is removed)."""
        for key in [k for k in self._nodes if k.startswith("ctx:")]:
            self._remove(key)
        for label, mesh, T_w2o in meshes:
            wxyz, pos = wxyz_xyz(T_w2o)
            self._nodes[f"ctx:{label}"] = self._mesh(
                f"/context/{label}",
                np.asarray(mesh.vertices, dtype=np.float32),
                np.asarray(mesh.faces, dtype=np.uint32),
                color=CONTEXT_COLOR,
                opacity=CONTEXT_OPACITY,
                wxyz=wxyz,
                position=pos,
                visible=self.shown["context"],
            )

    # ---- objects --------------------------------------------------------------------------
    def set_objects(
        self,
        gt_mesh: trimesh.Trimesh,
        est_mesh: trimesh.Trimesh,
        T_w2o_gt: NDArray[np.float64],
        T_w2o_est: NDArray[np.float64],
    ) -> None:
        """The physical object (green, GT pose) and the estimate (a red wireframe over a faint
        red fill), with their labels offset apart on leader lines."""
        for key in ("label_est", "leader_est", "object_est_wire", "object_est"):
            self._remove(key)  # children of the object node first
        self._gt = (gt_mesh, np.asarray(T_w2o_gt, dtype=np.float64))
        self._draw_gt()
        wxyz, pos = wxyz_xyz(T_w2o_est)
        self._nodes["object_est"] = self._mesh(
            "/object_est",
            np.asarray(est_mesh.vertices, dtype=np.float32),
            np.asarray(est_mesh.faces, dtype=np.uint32),
            color=COLOR_EST,
            opacity=EST_OPACITY,
            wxyz=wxyz,
            position=pos,
            visible=self.shown["est"],
        )
        wire = decimated(est_mesh, EST_WIRE_FACES)
        self._nodes["object_est_wire"] = self._mesh(
            "/object_est/wire",
            np.asarray(wire.vertices, dtype=np.float32),
            np.asarray(wire.faces, dtype=np.uint32),
            color=COLOR_EST,
            wireframe=True,
            visible=self.shown["est"],
        )
        self._size_m = float(np.linalg.norm(gt_mesh.extents))
        self._add_label("est", "EST: estimated pose (red outline)", est_mesh, direction=+1.0)

    def _add_label(self, which: str, text: str, mesh: trimesh.Trimesh, direction: float) -> None:
        """A label of object ``which`` (``gt`` / ``est``, a child of its node) offset up and to
        one side (``direction`` +1 / -1 along the object's x) of its top, on a leader line from
        the top, so the two labels never sit on each other."""
        top = np.array([0.0, 0.0, float(mesh.bounds[1][2])])
        size = float(np.linalg.norm(mesh.extents))
        tip = top + np.array([direction * 0.6 * size, 0.0, 0.5 * size])
        parent = f"/object_{which}"
        self._nodes[f"leader_{which}"] = self.scene.add_line_segments(
            f"{parent}/leader",
            np.array([[top, tip]], dtype=np.float32),
            COLOR_GT if which == "gt" else COLOR_EST,
            thickness=1.5,
            thickness_units="screen",
            visible=self.shown[which],
        )
        self._nodes[f"label_{which}"] = self.scene.add_label(
            f"{parent}/label",
            text,
            position=tuple(tip),
            anchor="bottom-left" if direction > 0 else "bottom-right",
            visible=self.shown[which],
        )

    def _draw_gt(self) -> None:
        """(Re)draw the GT object in the effective style: translucent while the overlay is on
        (unless drawn as wireframe), else :attr:`gt_style`."""
        if self._gt is None:
            return
        mesh, T_w2o = self._gt
        node = self._nodes.get("object_gt")
        if node is not None:  # keep a replay's pose
            T_w2o = make_transform(_wxyz_to_matrix(node.wxyz), np.asarray(node.position))
        self._remove("label_gt")
        self._remove("leader_gt")
        self._remove("object_gt")
        style = self.effective_gt_style()
        wxyz, pos = wxyz_xyz(T_w2o)
        self._nodes["object_gt"] = self._mesh(
            "/object_gt",
            np.asarray(mesh.vertices, dtype=np.float32),
            np.asarray(mesh.faces, dtype=np.uint32),
            color=COLOR_GT,
            wireframe=style == "wireframe",
            opacity=GT_TRANSLUCENT_OPACITY if style == "translucent" else None,
            wxyz=wxyz,
            position=pos,
            visible=self.shown["gt"],
        )
        self._add_label("gt", "GT: true pose (green)", mesh, direction=-1.0)

    def effective_gt_style(self) -> str:
        """The GT object's style as drawn now."""
        if self._overlay_on and self.gt_style == "solid":
            return "translucent"
        return self.gt_style

    def set_gt_style(self, style: str) -> None:
        """Draw the GT object ``solid``, ``translucent`` or as ``wireframe``."""
        if style not in GT_STYLES:
            raise ValueError(f"GT style: expected one of {GT_STYLES}, got {style!r}")
        if style != self.gt_style:
            self.gt_style = style
            self._draw_gt()

    def set_visible(self, part: str, visible: bool) -> None:
        """Show or hide one of :data:`PARTS`."""
        if part not in PARTS:
            raise ValueError(f"part: expected one of {PARTS}, got {part!r}")
        self.shown[part] = bool(visible)
        keys = _PART_NODES[part] or tuple(k for k in self._nodes if k.startswith("ctx:"))
        for key in keys:
            node = self._nodes.get(key)
            if node is not None and not (part in ("ghost", "gripper") and self._gripper_hidden):
                node.visible = bool(visible)
        if part == "est":
            node = self._nodes.get("error_label")
            if node is not None:
                node.visible = bool(visible)

    def set_error_marker(
        self, T_w2o_gt: NDArray[np.float64], T_w2o_est: NDArray[np.float64], text: str
    ) -> None:
        """A line from the GT object's origin to the estimate's, labelled ``text`` (the error)."""
        self.clear_error_marker()
        a = np.asarray(T_w2o_gt, dtype=np.float64)[:3, 3]
        b = np.asarray(T_w2o_est, dtype=np.float64)[:3, 3]
        self._nodes["error_line"] = self.scene.add_line_segments(
            "/error_line",
            np.array([[a, b]], dtype=np.float32),
            ERROR_LINE_COLOR,
            thickness=3.0,
            thickness_units="screen",
            visible=self.shown["est"],
        )
        self._nodes["error_label"] = self.scene.add_label(
            "/error_label",
            text,
            position=(a + b) / 2.0,
            anchor="top-left",
            visible=self.shown["est"],
        )

    def clear_error_marker(self) -> None:
        self._remove("error_line")
        self._remove("error_label")

    def move_est(self, T_w2o_est: NDArray[np.float64]) -> None:
        node = self._nodes.get("object_est")
        if node is not None:
            node.wxyz, node.position = wxyz_xyz(T_w2o_est)

    def move_gt(self, T_w2o_gt: NDArray[np.float64]) -> None:
        node = self._nodes.get("object_gt")
        if node is not None:
            node.wxyz, node.position = wxyz_xyz(T_w2o_gt)

    def set_overlay(
        self,
        mesh: trimesh.Trimesh | None,
        T_w2o: NDArray[np.float64],
        *,
        scale_mm: float = 5.0,
        size_m: float = 0.1,
        auto: bool = False,
    ) -> None:
        """A reconstruction with per-vertex colours (distance to GT) at the GT pose, with its
        colour bar (``0`` to ``scale_mm``; ``auto``: labelled as the 95th percentile) standing
        beside the object, or none. The GT object turns translucent while an overlay is shown
        (unless drawn as wireframe)."""
        self._remove("overlay")
        self._remove("colorbar")
        for key in ("colorbar_low", "colorbar_high"):
            self._remove(key)
        on = mesh is not None
        if on != self._overlay_on:
            self._overlay_on = on
            self._draw_gt()
        if mesh is None:
            return
        wxyz, pos = wxyz_xyz(T_w2o)
        self._nodes["overlay"] = self.scene.add_mesh_trimesh(
            "/recon_overlay", mesh, wxyz=wxyz, position=pos
        )
        self._add_colorbar(np.asarray(T_w2o, dtype=np.float64)[:3, 3], scale_mm, size_m, auto)

    def _add_colorbar(
        self, origin: NDArray[np.float64], scale_mm: float, size_m: float, auto: bool = False
    ) -> None:
        """A vertical bar of :func:`distance_rgb` colours beside ``origin`` (world frame)."""
        n = 16
        u = (np.arange(n) + 0.5) / n
        height = max(size_m, 0.05)
        cell = height / n
        base = origin + np.array([0.6 * height, 0.0, -height / 2.0])
        positions = np.stack(
            [np.full(n, base[0]), np.full(n, base[1]), base[2] + u * height], axis=1
        )
        box = trimesh.creation.box(extents=(cell * 0.6, cell * 0.6, cell))
        self._nodes["colorbar"] = self.scene.add_batched_meshes_simple(
            "/overlay_colorbar",
            np.asarray(box.vertices, dtype=np.float32),
            np.asarray(box.faces, dtype=np.uint32),
            np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)),
            positions,
            batched_colors=distance_rgb(u * scale_mm, scale_mm)[:, :3],
            lod="off",
            cast_shadow=False,
            receive_shadow=False,
        )
        self._nodes["colorbar_low"] = self.scene.add_label(
            "/overlay_colorbar_low",
            "0 mm (on the GT surface)",
            position=positions[0],
            anchor="center-left",
        )
        self._nodes["colorbar_high"] = self.scene.add_label(
            "/overlay_colorbar_high",
            f">= {scale_mm:.1f} mm from GT" + (" (95th percentile)" if auto else ""),
            position=positions[-1],
            anchor="center-left",
        )

    # ---- gripper --------------------------------------------------------------------------
    def set_gripper(
        self,
        display: GripperDisplay | None,
        T_w2g_est: NDArray[np.float64] | None,
        T_w2g_gt: NDArray[np.float64] | None,
        link_poses: Mapping[str, NDArray[np.float64]] | None,
    ) -> None:
        """The gripper at ``T_w2g_est`` and its ghost at ``T_w2g_gt`` (None hides them)."""
        if display is None or T_w2g_est is None or T_w2g_gt is None:
            self._gripper_hidden = True
            for key in ("gripper_est", "gripper_gt"):
                node = self._nodes.get(key)
                if node is not None:
                    node.visible = False
            return
        if self._gripper_key != display.spec.name:
            self._build_gripper(display)
        self._gripper_hidden = False
        self._nodes["gripper_est"].visible = self.shown["gripper"]
        self._nodes["gripper_gt"].visible = self.shown["ghost"]
        self.set_gripper_pose(T_w2g_est, link_poses)
        self._nodes["gripper_gt"].wxyz, self._nodes["gripper_gt"].position = wxyz_xyz(T_w2g_gt)
        if link_poses is not None:
            self._set_links(self._ghost_nodes, link_poses)

    def _build_gripper(self, display: GripperDisplay) -> None:
        for key in ("gripper_est", "gripper_gt"):
            self._remove(key)
        self._link_nodes, self._ghost_nodes = {}, {}
        for root, nodes, opacity, color in (
            # the design's colours: what is executed at the estimate red, the GT ghost green
            ("gripper_est", self._link_nodes, None, COLOR_EST_GRIPPER),
            ("gripper_gt", self._ghost_nodes, GHOST_OPACITY, COLOR_GT),
        ):
            self._nodes[root] = self.scene.add_frame(
                f"/{root}",
                show_axes=False,  # RGB axes would read as outcome colours
            )
            for i, lm in enumerate(display.meshes):
                h = self._mesh(
                    f"/{root}/{lm.link}_{i}",
                    lm.vertices,
                    lm.faces,
                    color=color,
                    opacity=opacity,
                )
                nodes.setdefault(lm.link, []).append(h)
        self._gripper_key = display.spec.name

    def _set_links(
        self, nodes: dict[str, list[Any]], link_poses: Mapping[str, NDArray[np.float64]]
    ) -> None:
        for link, T_g2link in link_poses.items():
            wxyz, pos = wxyz_xyz(T_g2link)
            for h in nodes.get(link, ()):
                h.wxyz, h.position = wxyz, pos

    def set_gripper_pose(
        self,
        T_w2g: NDArray[np.float64],
        link_poses: Mapping[str, NDArray[np.float64]] | None = None,
    ) -> None:
        node = self._nodes.get("gripper_est")
        if node is None:
            return
        node.wxyz, node.position = wxyz_xyz(T_w2g)
        self.gripper_pose = np.asarray(T_w2g, dtype=np.float64)
        if link_poses is not None:
            self._set_links(self._link_nodes, link_poses)

    # ---- candidates -----------------------------------------------------------------------
    def set_candidates(
        self,
        T_w2o: NDArray[np.float64],
        T_o2g: NDArray[np.float64],
        width_m: NDArray[np.float64],
        colors: NDArray[np.uint8],
        *,
        selected: int | None,
        shown: NDArray[np.bool_] | None = None,
    ) -> None:
        """Every candidate as one batched glyph mesh under the object frame ``T_w2o``."""
        self._remove("candidates")
        self._remove("selected")
        wxyz0, pos0 = wxyz_xyz(T_w2o)
        keep = np.ones(len(T_o2g), bool) if shown is None else np.asarray(shown, bool)
        if keep.any():
            wxyzs, positions = batched_wxyz_xyz(T_o2g[keep])
            scales = np.stack(
                [np.maximum(width_m[keep], 0.005), np.ones(keep.sum()), np.ones(keep.sum())],
                axis=1,
            )
            self._nodes["candidates"] = self.scene.add_batched_meshes_simple(
                "/candidates",
                self._glyph[0],
                self._glyph[1],
                wxyzs,
                positions,
                batched_scales=scales,
                batched_colors=np.asarray(colors, dtype=np.uint8)[keep],
                lod="off",
                cast_shadow=False,
                receive_shadow=False,
                wxyz=wxyz0,
                position=pos0,
                visible=self.shown["candidates"],
            )
        if selected is not None and 0 <= selected < len(T_o2g):
            T_w2g = T_w2o @ T_o2g[selected]
            wxyz, pos = wxyz_xyz(T_w2g)
            self._nodes["selected"] = self._mesh(
                "/candidate_selected",
                self._glyph[0],
                self._glyph[1],
                color=SELECTED_COLOR,
                scale=(max(float(width_m[selected]), 0.005), 2.5, 1.3),
                wxyz=wxyz,
                position=pos,
                visible=self.shown["candidates"],
            )

    def clear_candidates(self) -> None:
        self._remove("candidates")
        self._remove("selected")

    # ---- replay ---------------------------------------------------------------------------
    def apply_frame(
        self,
        T_w2g: NDArray[np.float64],
        link_poses: Mapping[str, NDArray[np.float64]] | None,
        T_w2o: NDArray[np.float64] | None,
        contacts_w: NDArray[np.float64] | None = None,
        contact_parts: Sequence[str] = (),
    ) -> None:
        """One replay frame: gripper pose and links, physical object pose, and the frame's
        gripper-object contact points (world frame, m; orange dots labelled with the touching
        part, drawn over the meshes; None or empty: none)."""
        self.set_gripper_pose(T_w2g, link_poses)
        if T_w2o is not None:
            self.move_gt(T_w2o)
        self.set_contacts(contacts_w, contact_parts)

    def set_contacts(
        self, contacts_w: NDArray[np.float64] | None, parts: Sequence[str] = ()
    ) -> None:
        """The contact points of the frame shown (orange dots, each labelled ``● part`` on top
        of the meshes: a point on a finger's inner face is otherwise hidden by the finger), or
        none."""
        pts = None if contacts_w is None else np.asarray(contacts_w, dtype=np.float32)
        pts = None if pts is None else pts.reshape(-1, 3)
        n = 0 if pts is None else len(pts)
        labels = [k for k in self._nodes if k.startswith("contact_label:")]
        for key in labels[n:]:
            self._remove(key)
        if pts is None or not n:
            node = self._nodes.get("contacts")
            if node is not None:
                node.visible = False
            return
        for k, xyz in enumerate(pts):
            text = f"● {parts[k]}" if k < len(parts) else "●"
            key = f"contact_label:{k}"
            node = self._nodes.get(key)
            position = (float(xyz[0]), float(xyz[1]), float(xyz[2]))
            if node is not None and node.text == text:
                node.position = position
                continue
            self._remove(key)
            self._nodes[key] = self.scene.add_label(
                f"/contact_labels/{k}",
                text,
                position=position,
                anchor="center-left",
                font_screen_scale=0.8,
            )
        node = self._nodes.get("contacts")
        if node is not None and len(node.points) == n:
            node.points = pts
            node.visible = True
            return
        self._remove("contacts")
        self._nodes["contacts"] = self.scene.add_point_cloud(
            "/contacts",
            pts,
            CONTACT_COLOR,
            point_size=0.006,
            point_shape="circle",
        )

    def set_penetration(self, point_w: Sequence[float] | None, text: str = "") -> None:
        """Mark a collision's deepest penetration point (magenta, labelled ``text``), or none."""
        self._remove("penetration")
        self._remove("penetration_label")
        if point_w is None:
            return
        p = np.asarray(point_w, dtype=np.float64)
        self._nodes["penetration"] = self.scene.add_icosphere(
            "/penetration",
            radius=0.004,
            color=PENETRATION_COLOR,
            position=p,
            cast_shadow=False,
            receive_shadow=False,
        )
        self._nodes["penetration_label"] = self.scene.add_label(
            "/penetration_label", text, position=p, anchor="bottom-right"
        )

    def node_names(self) -> list[str]:
        """Names of the nodes this view owns (for tests)."""
        return sorted(self._nodes)


def look_from(
    T_w2o: NDArray[np.float64],
    distance_m: float,
    toward_w: NDArray[np.float64] | None = None,
) -> tuple[NDArray, NDArray]:
    """Camera position ``distance_m`` from the object, looking at it: from the direction of
    ``toward_w`` (the image's camera, which saw the object: the other objects rarely hide it
    from there), else from above and in front."""
    target = np.asarray(T_w2o, dtype=np.float64)[:3, 3]
    offset = np.array([0.7, -0.7, 0.6])
    if toward_w is not None:
        d = np.asarray(toward_w, dtype=np.float64) - target
        if np.linalg.norm(d) > 1e-6:
            offset = d
    offset = offset / np.linalg.norm(offset) * distance_m
    return target + offset, target


def invert_pose(T: NDArray[np.float64]) -> NDArray[np.float64]:
    return invert(T)


def frame_grasp(
    T_w2g: NDArray[np.float64], distance_m: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """A camera ``(position, look_at, up)`` that frames a grasp: looking at the TCP across the
    closing direction (along the gripper's y axis), a little from behind the approach."""
    T = np.asarray(T_w2g, dtype=np.float64)
    tcp, y, z = T[:3, 3], T[:3, 1], T[:3, 2]
    direction = y - 0.35 * z
    direction /= np.linalg.norm(direction)
    # the world stays upright unless the camera would look straight down or up
    up = np.array([0.0, 0.0, 1.0]) if abs(direction[2]) < 0.95 else -z
    return tcp + direction * distance_m, tcp.copy(), up


def distance_rgb(d_mm: NDArray[np.float64], scale_mm: float) -> NDArray[np.uint8]:
    """(N, 4) RGBA of distances: blue at 0 to red at ``scale_mm`` (the overlay's colours)."""
    u = np.clip(np.asarray(d_mm, dtype=np.float64) / scale_mm, 0.0, 1.0)
    return np.stack(
        [255 * u, 60 * (1 - np.abs(2 * u - 1)), 255 * (1 - u), np.full_like(u, 255)], axis=1
    ).astype(np.uint8)


def _wxyz_to_matrix(wxyz: Any) -> NDArray[np.float64]:
    return quat_wxyz_to_matrix(np.asarray(wxyz, dtype=np.float64))
