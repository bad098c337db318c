"""Export a replay as a ``.viser`` recording plus a static page that plays it.

The scene is rebuilt with the same :class:`~app.scene.SceneView` code on a private, local viser
server with no clients, whose scene serializer records the frames with their timing
(``insert_sleep``). The folder gets ``recording.viser``, viser's static client ``index.html``
(copied from the installed viser package: the offline equivalent of ``viser-build-client``) and
``open.html`` from the repository's ``static/`` folder, which opens the client on the recording.
"""

from __future__ import annotations

import json
import logging
import shutil
import time
from importlib import resources
from pathlib import Path

import numpy as np
import viser

from graspbench_core.trial import TrialFrame

from .data import InspectorData, safe_name
from .gripper_view import GripperDisplay
from .scene import SceneView, outcome_rgb
from .state import Resolved

__all__ = ["STATIC_PACKAGE", "export_replay", "static_file", "viser_client_build"]

log = logging.getLogger(__name__)

STATIC_PACKAGE = "graspbench_static"
"""The repository's ``static/`` folder, installed as this package (files copied into every
export), read with :mod:`importlib.resources` so an installed wheel exports too."""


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
) -> Path:
    """Write ``<out_root>/<name>/`` with ``recording.viser``, ``index.html``, ``open.html`` and
    ``replay.json`` (what was exported); returns the folder."""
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
        from .scene import look_from

        diameter = data.dataset.info(inst.obj_id).diameter_m if data.dataset else 0.15
        cam_pos, target = look_from(r.poses.T_w2o_gt, max(0.35, 3.5 * diameter))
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
        (out / "recording.viser").write_bytes(ser.serialize())
    finally:
        server.stop()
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
    (out / "replay.json").write_text(json.dumps(meta, indent=2))
    log.info("exported replay to %s", out)
    return out
