"""Export a replay as a self-contained player page, a ``.viser`` recording and a zip of both.

The scene is rebuilt with the same :class:`~app.view.scene.SceneView` code on a private, local viser
server with no clients, whose scene serializer records the frames with their timing
(``insert_sleep``). The folder gets

- ``replay.html``: viser's static client with the recording embedded (opens from disk, by a
  double click, or from any static host; no server, no network);
- ``recording.viser``, viser's static client ``index.html`` (copied from the installed viser
  package: the offline equivalent of ``viser-build-client``) and ``open.html`` from the
  repository's ``static/`` folder, which opens the client on the recording (needs HTTP);
- ``replay.mp4`` and ``replay.gif``: the replay rendered on this machine's CPU
  (:mod:`graspbench_core.video`: GT green, estimate red outline, gripper, outcome and phase as
  captions);
- ``replay.json`` (what was exported) and ``README.txt`` (how to open it);

and ``<folder>.zip`` holds all of them (what a remote user downloads).

Exports go under :func:`default_export_root` (the per-user cache) unless the server was given
``--export-dir``: never into the server's working directory.
"""

from __future__ import annotations

import base64
import html
import json
import logging
import shutil
import time
import zipfile
from importlib import resources
from pathlib import Path
from typing import BinaryIO

import numpy as np
import viser

from app.model.data import InspectorData, safe_name
from app.model.state import Resolved
from app.view.scene import SceneView, outcome_rgb
from graspbench_core.grippers.display import GripperDisplay
from graspbench_core.meshes import decimated
from graspbench_core.trial_recording import TrialFrame
from graspbench_core.vocabulary import OUTCOME_COLORS

__all__ = [
    "STATIC_PACKAGE",
    "default_export_root",
    "embedded_player_html",
    "export_replay",
    "static_file",
    "viser_client_build",
    "zip_export",
]

log = logging.getLogger(__name__)

STATIC_PACKAGE = "graspbench_static"
"""The repository's ``static/`` folder, installed as this package (files copied into every
export), read with :mod:`importlib.resources` so an installed wheel exports too."""


README_TEXT = """graspbench replay: {title}

replay.mp4 / replay.gif: the replay as a video (to share or put on a slide).
Open replay.html in a browser (double click: it holds the recording and the player; no server
or network needed). Or serve this folder with any static host, e.g.
    python -m http.server -d .
and open http://localhost:8000/open.html (the player on recording.viser).
replay.json says what was exported (instance, gripper, estimator, grasp, outcome).
"""


def default_export_root() -> Path:
    """Where exports go without ``--export-dir``: ``<per-user cache>/exports``."""
    from graspbench_core.cache import cache_dir

    return cache_dir("exports")


def zip_export(folder: Path) -> Path:
    """``<folder>.zip`` with every file of ``folder`` under ``<folder name>/`` (written
    atomically); returns its path."""
    from graspbench_core.atomic import atomic_write

    out = folder.with_suffix(".zip")

    def write(fh: BinaryIO) -> None:
        with zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED) as z:
            for p in sorted(folder.iterdir()):
                if p.is_file():
                    z.write(p, f"{folder.name}/{p.name}")

    return atomic_write(out, write, fsync=False)


def caption_html(title: str, outcome: str, reason: str) -> str:
    """The replay page's caption: what was run, the outcome in its colour with the reason, and
    the legend of the view's colours (``data-caption``), fixed over the player."""
    from app.view.panels.view import compact_legend_html

    color = OUTCOME_COLORS.get(outcome, "#000000")
    return (
        '<div data-caption="1" style="position:fixed;left:12px;bottom:12px;max-width:560px;'
        "z-index:1000;background:rgba(255,255,255,0.92);padding:8px 10px;border-radius:6px;"
        'font:13px sans-serif;box-shadow:0 1px 4px rgba(0,0,0,0.2)">'
        f"<div>{html.escape(title)}</div>"
        f'<div>Outcome: <b style="color:{color}">{html.escape(outcome)}</b>'
        + (f" · {html.escape(reason)}" if reason else "")
        + "</div>"
        + compact_legend_html()
        + "</div>"
    )


def embedded_player_html(recording: bytes, caption: str = "") -> str:
    """viser's static client with ``recording`` embedded (``window.__VISER_EMBED_DATA__``, the
    client's own embedding, as ``StateSerializer.as_html`` writes it): one file that plays the
    replay from disk; ``caption`` (HTML) is shown over it."""
    client = (viser_client_build() / "index.html").read_text(encoding="utf-8")
    data = base64.b64encode(recording).decode("ascii")
    inject = (
        f'<script>window.__VISER_EMBED_DATA__="{data}";'
        "window.__VISER_EMBED_CONFIG__={darkMode:false};</script>"
    )
    head_end = client.index("</head>")
    page = client[:head_end] + inject + client[head_end:]
    if caption:
        body_end = page.rindex("</body>")
        page = page[:body_end] + caption + page[body_end:]
    return page


def static_file(name: str) -> bytes:
    """The bytes of ``static/<name>`` (from the source tree or the installed package)."""
    return resources.files(STATIC_PACKAGE).joinpath(name).read_bytes()


def viser_client_build() -> Path:
    """Folder of the installed viser's prebuilt static client (contains ``index.html``)."""
    build = Path(viser.__file__).resolve().parent / "client" / "build"
    if not (build / "index.html").is_file():
        raise FileNotFoundError(
            f"{build}: the installed viser has no prebuilt client; run "
            "`viser-build-client --out-dir DIR` (needs node) and copy it there"
        )
    return build


def export_replay(
    out_root: str | Path,
    *,
    data: InspectorData,
    resolved: Resolved,
    frames: list[TrialFrame],
    display: GripperDisplay,
    outcome: str,
    reason: str = "",
    video: bool = True,
) -> Path:
    """Write ``<out_root>/<name>/`` (``replay.html`` with the outcome, its ``reason`` and the
    legend, ``recording.viser``, ``index.html``, ``open.html``, ``replay.mp4`` and
    ``replay.gif`` rendered on this machine (``video``), ``replay.json``, ``README.txt``) and
    ``<out_root>/<name>.zip``; returns the folder."""
    r = resolved
    if r.instance is None or r.poses is None or not frames:
        raise ValueError("nothing to export: no instance, pose or replay frames")
    inst, s = r.instance, r.selection
    name = safe_name(
        f"replay_s{inst.scene_id}_i{inst.im_id}_{inst.inst}_{s.gripper}_{s.estimator}"
        f"_g{s.grasp}_{outcome}_{time.strftime('%Y%m%d-%H%M%S')}"
    )
    out = Path(out_root) / name
    out.mkdir(parents=True, exist_ok=True)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        server.scene.set_up_direction("+z")
        from app.view.scene import look_from

        diameter = data.dataset.info(inst.obj_id).diameter_m if data.dataset else 0.15
        cam_pos, target = look_from(
            r.poses.T_w2o_gt, max(0.35, 3.5 * diameter), np.asarray(inst.T_w2c)[:3, 3]
        )
        try:  # the page opens looking at the object (if this viser records it)
            server.initial_camera.position = cam_pos
            server.initial_camera.look_at = target
            server.initial_camera.up = (0.0, 0.0, 1.0)
        except Exception:
            log.debug("initial camera not set", exc_info=True)
        view = SceneView(server.scene)
        view.set_camera(inst.T_w2c, inst.K)
        gt = data.display_mesh("gt", inst.obj_id)
        try:
            est = data.display_mesh(r.est_mesh, inst.obj_id)
        except (FileNotFoundError, ValueError):
            est = gt
        view.set_objects(gt, est, r.poses.T_w2o_gt, r.poses.T_w2o_est)
        if r.errors is not None:
            view.set_error_marker(
                r.poses.T_w2o_gt,
                r.poses.T_w2o_est,
                f"error: {r.errors.te_mm:.1f} mm, {r.errors.re_deg:.1f} deg",
            )
        first = frames[0]
        view.set_gripper(display, first.T_w2g, r.poses.T_w2g_gt, display.link_poses(first.joint_q))
        server.scene.add_label(
            "/label",
            f"{s.gripper} · grasp {s.grasp} · {outcome}",
            position=tuple(target + np.array([0.0, 0.0, 0.12])),
        )
        if r.grasps is not None and r.T_o2g is not None:
            view.set_candidates(
                r.poses.T_w2o_est,
                r.grasps.T_o2g[[s.grasp]],
                r.grasps.width_m[[s.grasp]],
                np.array([outcome_rgb(outcome)], dtype=np.uint8),
                selected=None,
            )
        ser = server.get_scene_serializer()
        prev_t = first.t_s
        for f in frames:
            ser.insert_sleep(max(f.t_s - prev_t, 0.0))
            prev_t = f.t_s
            with server.atomic():
                view.apply_frame(f.T_w2g, display.link_poses(f.joint_q), f.T_w2o)
        ser.insert_sleep(1.0)
        recording = ser.serialize()  # once: viser's serializer refuses a second call
        (out / "recording.viser").write_bytes(recording)
        title = f"{s.gripper}, grasp {s.grasp} ({s.estimator}, {s.condition})"
        (out / "replay.html").write_text(
            embedded_player_html(recording, caption_html(title, outcome, reason)),
            encoding="utf-8",
        )
    finally:
        server.stop()
    if video:
        from graspbench_core.video import VideoScene, render_frames, write_video

        est_mesh = data.display_mesh(r.est_mesh if r.est_mesh else "gt", inst.obj_id)
        scene = VideoScene(
            frames=frames,
            gt_mesh=decimated(data.display_mesh("gt", inst.obj_id), 1500),
            display=display,
            est_mesh=decimated(est_mesh, 400),
            T_w2o_est=r.poses.T_w2o_est,
            outcome=outcome,
            reason=reason,
            title=f"scene {inst.scene_id} image {inst.im_id} #{inst.inst} obj {inst.obj_id} · "
            f"{s.gripper} · grasp {s.grasp} · {s.estimator}",
            view_from_w=np.asarray(inst.T_w2c)[:3, 3],
        )
        images = render_frames(scene)
        write_video(images, out / "replay.mp4")
        small = [im.resize((im.width // 2, im.height // 2)) for im in images[::2]]
        write_video(small, out / "replay.gif", fps=15)
    shutil.copy2(viser_client_build() / "index.html", out / "index.html")
    (out / "open.html").write_bytes(static_file("open.html"))
    meta = {
        "scene_id": inst.scene_id,
        "im_id": inst.im_id,
        "inst": inst.inst,
        "obj_id": inst.obj_id,
        "gripper": s.gripper,
        "estimator": s.estimator,
        "condition": s.condition,
        "grasp_id": s.grasp,
        "execute_at": s.execute_at,
        "outcome": outcome,
        "n_frames": len(frames),
        "duration_s": frames[-1].t_s - frames[0].t_s,
        "viser_version": viser.__version__,
        "dataset": str(data.dataset_root),
    }
    meta["reason"] = reason
    (out / "replay.json").write_text(json.dumps(meta, indent=2))
    title = f"{s.gripper}, grasp {s.grasp}, {outcome} ({s.estimator}, {s.condition})"
    (out / "README.txt").write_text(README_TEXT.format(title=title))
    zip_export(out)
    log.info("exported replay to %s", out)
    return out
