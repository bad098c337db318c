"""A trial's replay as a video (MP4 or GIF), rendered on the CPU without a display.

A small painter's-algorithm renderer (numpy projection, Pillow polygons, flat shading): the GT
object green at its (moving) true pose, the estimate as a red outline at the estimated pose, the
gripper dark red, the contacts of each frame as orange dots, and captions with the outcome and
its reason, the phase and the time, and the legend. It needs nothing but packages from the
registry (Pillow; PyAV, whose wheel carries FFmpeg, for MP4), so it runs on a headless server.

Frames: the recording's samples (60 Hz), each shown once at :data:`FPS` frames per second, so the
video plays at half speed. Frames are in the world frame; meshes in metres.
"""

from __future__ import annotations

import logging
import math
import textwrap
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from numpy.typing import NDArray

from .atomic import atomic_path

__all__ = ["FPS", "VideoScene", "render_frames", "replay_video", "write_video"]

log = logging.getLogger(__name__)

FPS = 30
"""Frames per second of a written video (the recording's 60 Hz samples: half speed)."""
SIZE = (720, 540)
"""Width and height of a rendered frame (pixels; even, as H.264 wants)."""
GT_RGB = (40, 170, 60)
EST_RGB = (225, 30, 30)
GRIPPER_RGB = (185, 35, 35)
CONTACT_RGB = (255, 140, 0)
BACKGROUND_RGB = (248, 248, 250)
FOV_DEG = 40.0


@dataclass(frozen=True)
class VideoScene:
    """What a replay video shows."""

    frames: Sequence[Any]
    """The trial's :class:`~graspbench_core.trial_recording.TrialFrame` list (world frame)."""
    gt_mesh: trimesh.Trimesh
    """The physical object (object frame, metres): drawn at each frame's ``T_w2o``."""
    display: Any
    """A :class:`~graspbench_core.grippers.display.GripperDisplay` of the trial's gripper."""
    est_mesh: trimesh.Trimesh | None = None
    T_w2o_est: NDArray[np.float64] | None = None
    """The estimate (drawn as a red outline), None: no estimate shown."""
    outcome: str = ""
    reason: str = ""
    title: str = ""
    view_from_w: NDArray[np.float64] | None = None
    """A world point the camera looks from the direction of (the image's camera), else across
    the grasp's closing direction."""


def _camera(scene: VideoScene) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(R_c2w rows: right, down, forward; camera position)`` framing the object and gripper."""
    first = scene.frames[0]
    target = np.asarray(first.T_w2o, dtype=np.float64)[:3, 3]
    tcps = np.array([np.asarray(f.T_w2g, dtype=np.float64)[:3, 3] for f in scene.frames])
    spread = float(np.max(np.linalg.norm(tcps - target, axis=1))) if len(tcps) else 0.0
    size = float(np.linalg.norm(scene.gt_mesh.extents))
    distance = max(0.3, 2.4 * max(size, 0.12) + 1.5 * spread)
    # across the closing direction of the final grasp, a little from behind the approach
    # (as the inspector's "Frame the grasp"): both fingers and the object in view
    T_g = np.asarray(scene.frames[-1].T_w2g, dtype=np.float64)
    d = T_g[:3, 1] - 0.35 * T_g[:3, 2] + np.array([0.0, 0.0, 0.25])
    if scene.view_from_w is not None:
        v = np.asarray(scene.view_from_w, dtype=np.float64) - target
        if np.linalg.norm(v) > 1e-6:
            d = v
    d = d / np.linalg.norm(d)
    eye = target + d * distance
    forward = -d
    up = np.array([0.0, 0.0, 1.0])
    if abs(float(forward @ up)) > 0.97:
        up = np.array([0.0, 1.0, 0.0])
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    return np.stack([right, down, forward]), eye


def _faces_2d(
    vertices_w: NDArray[np.float64],
    faces: NDArray[np.int64],
    R: NDArray[np.float64],
    eye: NDArray[np.float64],
    f_px: float,
    center: tuple[float, float],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Projected triangles ``(F, 3, 2)`` px, their depth (F,) and shade (F,) in [0, 1];
    triangles behind the camera are dropped."""
    cam = (vertices_w - eye) @ R.T
    tri = cam[faces]
    keep = (tri[:, :, 2] > 1e-3).all(axis=1)
    tri = tri[keep]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
    light = np.array([0.3, -0.5, -0.8])
    light /= np.linalg.norm(light)
    shade = 0.35 + 0.65 * np.abs(n @ light)
    px = tri[:, :, :2] / tri[:, :, 2:3] * f_px + np.asarray(center)
    return px, tri[:, :, 2].mean(axis=1), shade


def render_frames(scene: VideoScene, *, size: tuple[int, int] = SIZE) -> list[Any]:
    """One Pillow image per frame of ``scene`` (the replay, captions included)."""
    from PIL import Image, ImageDraw, ImageFont

    if not scene.frames:
        raise ValueError("render_frames: the trial has no frames to render")
    w, h = size
    R, eye = _camera(scene)
    f_px = 0.5 * w / math.tan(math.radians(FOV_DEG) / 2)
    center = (w / 2, h / 2 + 20)
    font = ImageFont.load_default(size=15)
    small = ImageFont.load_default(size=13)
    gt_v = np.asarray(scene.gt_mesh.vertices, dtype=np.float64)
    gt_f = np.asarray(scene.gt_mesh.faces, dtype=np.int64)
    est = None
    if scene.est_mesh is not None and scene.T_w2o_est is not None:
        T = np.asarray(scene.T_w2o_est, dtype=np.float64)
        est_v = np.asarray(scene.est_mesh.vertices) @ T[:3, :3].T + T[:3, 3]
        est = _faces_2d(est_v, np.asarray(scene.est_mesh.faces), R, eye, f_px, center)
    links = scene.display.meshes
    caption = f"{scene.outcome}" + (f": {scene.reason}" if scene.reason else "")
    lines = textwrap.wrap(caption, width=88)[:3]
    images = []
    for frame in scene.frames:
        img = Image.new("RGB", (w, h), BACKGROUND_RGB)
        draw = ImageDraw.Draw(img)
        polys: list[tuple[float, NDArray[np.float64], tuple[int, ...] | None, tuple[int, ...]]] = []
        T_o = np.asarray(frame.T_w2o, dtype=np.float64)
        for px, depth, shade in (
            _faces_2d(gt_v @ T_o[:3, :3].T + T_o[:3, 3], gt_f, R, eye, f_px, center),
        ):
            for k in range(len(depth)):
                c = tuple(int(v * shade[k]) for v in GT_RGB)
                polys.append((float(depth[k]), px[k], c, c))
        T_g = np.asarray(frame.T_w2g, dtype=np.float64)
        poses = scene.display.link_poses(frame.joint_q)
        for lm in links:
            T_l = T_g @ poses.get(lm.link, np.eye(4))
            v = np.asarray(lm.vertices, dtype=np.float64) @ T_l[:3, :3].T + T_l[:3, 3]
            px, depth, shade = _faces_2d(v, np.asarray(lm.faces), R, eye, f_px, center)
            for k in range(len(depth)):
                c = tuple(int(x * shade[k]) for x in GRIPPER_RGB)
                polys.append((float(depth[k]), px[k], c, c))
        polys.sort(key=lambda p: -p[0])
        for _, px, fill, _edge in polys:
            draw.polygon([tuple(p) for p in px], fill=fill)
        if est is not None:  # the estimate's outline over everything: never hidden by the GT
            for tri in est[0]:
                draw.polygon([tuple(p) for p in tri], outline=EST_RGB)
        for _, xyz in getattr(frame, "contacts", ()):
            c = (np.asarray(xyz, dtype=np.float64) - eye) @ R.T
            if c[2] > 1e-3:
                u, v = c[:2] / c[2] * f_px + np.asarray(center)
                draw.ellipse([u - 5, v - 5, u + 5, v + 5], fill=CONTACT_RGB, outline=(0, 0, 0))
        top = 8 + 20 * bool(scene.title) + 19 * len(lines) + 20
        draw.rectangle([0, 0, w, top], fill=BACKGROUND_RGB)  # captions over a clear band
        draw.rectangle([0, h - 28, w, h], fill=BACKGROUND_RGB)
        y = 8
        if scene.title:
            draw.text((10, y), scene.title, fill=(20, 20, 20), font=font)
            y += 20
        for line in lines:
            draw.text((10, y), line, fill=(20, 20, 20), font=font)
            y += 19
        draw.text(
            (10, y),
            f"phase: {frame.phase}  ·  t = {frame.t_s:.2f} s",
            fill=(60, 60, 60),
            font=small,
        )
        x = 10
        for rgb, label in (
            (GT_RGB, "GT object (true pose)"),
            (EST_RGB, "estimate (red outline)"),
            (GRIPPER_RGB, "gripper at the estimate"),
            (CONTACT_RGB, "contact"),
        ):
            draw.rectangle([x, h - 22, x + 12, h - 10], fill=rgb)
            draw.text((x + 16, h - 24), label, fill=(40, 40, 40), font=small)
            x += 30 + int(draw.textlength(label, font=small))
        images.append(img)
    return images


def write_video(images: Sequence[Any], path: str | Path, *, fps: int = FPS) -> Path:
    """Write ``images`` as ``path``: ``.mp4`` (H.264, MPEG-4 part 2 where the FFmpeg build has
    no H.264 encoder) or ``.gif``. The file appears complete or not at all."""
    path = Path(path)
    if not images:
        raise ValueError(f"{path}: no frames to write")
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise ValueError(f"{path}: expected a .mp4 or .gif file name")
    with atomic_path(path, fsync=False) as tmp:
        if suffix == ".gif":
            images[0].save(
                tmp,
                save_all=True,
                append_images=list(images[1:]),
                duration=round(1000 / fps),
                loop=0,
                optimize=False,
            )
        else:
            _write_mp4(images, tmp, fps)
    return path


def _write_mp4(images: Sequence[Any], path: Path, fps: int) -> None:
    import av
    from av.codec.codec import UnknownCodecError
    from av.error import FFmpegError

    container = av.open(str(path), mode="w")
    try:
        try:
            stream = container.add_stream("libx264", rate=fps)
        except (FFmpegError, ValueError, UnknownCodecError):
            stream = container.add_stream("mpeg4", rate=fps)
        w, h = images[0].size
        stream.width, stream.height = w - w % 2, h - h % 2
        stream.pix_fmt = "yuv420p"
        for img in images:
            frame = av.VideoFrame.from_image(img.crop((0, 0, stream.width, stream.height)))
            for packet in stream.encode(frame):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    finally:
        container.close()


def replay_video(scene: VideoScene, path: str | Path, *, fps: int = FPS) -> Path:
    """Render ``scene`` and write it to ``path`` (``.mp4`` or ``.gif``)."""
    images = render_frames(scene)
    out = write_video(images, path, fps=fps)
    log.info("video: %d frames to %s", len(images), out)
    return out
