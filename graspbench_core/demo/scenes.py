"""Demo table scenes: 3-6 proxies dropped on a plane and settled in PyBullet, seen by cameras.

World frame: the table is the plane ``z = 0``, gravity ``-z``. Objects are dropped from random
orientations at separated spots and simulated until they rest (no rolling friction; whatever
still rolls after 5 s is damped, then every pose must stay put for 1 s undamped, else the scene
is dropped again), so their poses are physically plausible and non-penetrating. Collision
shapes are each object's convex hull: exact for resting on the plane (plane contact only
involves the hull) and conservative between objects (a hull contains its mesh, so hulls that do
not overlap mean meshes that do not either).

Cameras use the YCB-V intrinsics (640 x 480) and look at the scene from a ring of viewpoints.
Visibility statistics (``scene_gt_info``) come from PyBullet's TinyRenderer segmentation masks.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pybullet
import trimesh
from scipy import ndimage

from ..tolerances import tol
from ..transforms import invert, make_transform, pose_from_pybullet, pose_to_pybullet
from .objects import ProxyObject

__all__ = [
    "CAMERA_K",
    "IMAGE_SIZE",
    "DemoScene",
    "SceneObject",
    "VisibilityStats",
    "look_at_T_w2c",
    "make_scenes",
    "penetration_depth_m",
    "settle_drift_m",
]

log = logging.getLogger(__name__)

CAMERA_K = np.array([[1066.778, 0.0, 312.9869], [0.0, 1067.487, 241.3109], [0.0, 0.0, 1.0]])
"""YCB-V camera intrinsics (pixels)."""
IMAGE_SIZE = (640, 480)
"""Image width, height (pixels)."""

_DT = 1.0 / 240.0
_DENSITY_KG_M3 = 400.0


@dataclass(frozen=True)
class SceneObject:
    """One settled object of a scene."""

    obj_id: int
    T_w2o: np.ndarray
    """(4, 4) object pose in the world (table) frame, metres."""


@dataclass(frozen=True)
class VisibilityStats:
    """Visibility of one object in one image (BOP ``scene_gt_info`` fields, pixels)."""

    bbox_obj: tuple[int, int, int, int]
    bbox_visib: tuple[int, int, int, int]
    px_count_all: int
    px_count_visib: int

    @property
    def visib_fract(self) -> float:
        return self.px_count_visib / self.px_count_all if self.px_count_all else 0.0


@dataclass(frozen=True)
class DemoScene:
    """A settled scene and its cameras."""

    scene_id: int
    objects: tuple[SceneObject, ...]
    T_w2c: tuple[np.ndarray, ...]
    """Camera poses in the world, one per image (image ids 1..n)."""
    visibility: tuple[tuple[VisibilityStats, ...], ...]
    """Per image, per object (same order as ``objects``)."""
    max_penetration_m: float
    """Deepest hull-hull or hull-table penetration after settling (metres, >= 0)."""


def look_at_T_w2c(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Camera pose in the world (OpenCV axes: z forward, x right, y down), z up in the world."""
    z = np.asarray(target, dtype=np.float64) - np.asarray(eye, dtype=np.float64)
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_transform(np.column_stack([x, y, z]), eye)


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return pose_from_pybullet([0, 0, 0], q)[:3, :3]


def _assign_objects(ids: list[int], n_scenes: int, rng: np.random.Generator) -> list[list[int]]:
    counts = np.minimum(rng.integers(3, 7, size=n_scenes), len(ids))
    order = list(rng.permutation(ids))
    scenes: list[list[int]] = [[] for _ in range(n_scenes)]
    k = 0
    while order:  # every object appears at least once (while there is room)
        if len(scenes[k % n_scenes]) < counts[k % n_scenes]:
            scenes[k % n_scenes].append(int(order.pop()))
        elif all(len(s) >= c for s, c in zip(scenes, counts, strict=True)):
            break
        k += 1
    for s, c in zip(scenes, counts, strict=True):
        while len(s) < c:
            cand = int(rng.choice(ids))
            if cand not in s:
                s.append(cand)
    return scenes


def penetration_depth_m(client: int, bodies: list[int], plane: int | None = None) -> float:
    """Deepest penetration between any two of ``bodies`` (and the plane), metres (>= 0)."""
    deepest = 0.0
    others = [*bodies, plane] if plane is not None else list(bodies)
    for i, a in enumerate(bodies):
        for b in others[i + 1 :]:
            for c in pybullet.getClosestPoints(a, b, 0.0, physicsClientId=client):
                deepest = max(deepest, -float(c[8]))
    return deepest


def _projection(K: np.ndarray, width: int, height: int, near: float, far: float) -> list[float]:
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    P = np.array(
        [
            [2 * fx / width, 0.0, 1.0 - 2 * cx / width, 0.0],
            [0.0, 2 * fy / height, 2 * cy / height - 1.0, 0.0],
            [0.0, 0.0, -(far + near) / (far - near), -2 * far * near / (far - near)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )
    return P.T.ravel().tolist()


def _view(T_w2c: np.ndarray) -> list[float]:
    V = np.diag([1.0, -1.0, -1.0, 1.0]) @ invert(T_w2c)
    return V.T.ravel().tolist()


def _bbox(mask: np.ndarray, scale: int) -> tuple[int, int, int, int]:
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return (-1, -1, -1, -1)
    x0, y0 = int(xs.min()) * scale, int(ys.min()) * scale
    return (x0, y0, (int(xs.max()) + 1) * scale - x0, (int(ys.max()) + 1) * scale - y0)


def _render_seg(client: int, T_w2c: np.ndarray, downscale: int) -> np.ndarray:
    w, h = IMAGE_SIZE[0] // downscale, IMAGE_SIZE[1] // downscale
    K = CAMERA_K.copy()
    K[:2] /= downscale
    out = pybullet.getCameraImage(
        w,
        h,
        viewMatrix=_view(T_w2c),
        projectionMatrix=_projection(K, w, h, 0.05, 5.0),
        renderer=pybullet.ER_TINY_RENDERER,
        physicsClientId=client,
    )
    return np.asarray(out[4], dtype=np.int64).reshape(h, w)


_ROLLING_FRICTION = 0.0
"""Rolling friction (PyBullet's is a lever arm, metres): none, PyBullet's default.

A real one is about 1e-4 m at most; 0.01 (used before) held objects in poses that are not at
rest (a bottle tilted with its centre of mass outside its support)."""
_SPINNING_FRICTION = 0.0
_CHECK_EVERY = 60
"""Rest checks every 0.25 s (``tol.demo_rest_move_m`` of movement at most)."""
_SETTLE_DAMPING = 0.9
_LINEAR_DAMPING = 0.05
_ANGULAR_DAMPING = 0.2
_FREE_STEPS = 1200
"""5 s of free settling per drop."""
_DAMPED_STEPS = 480
"""Then up to 2 s with strong damping (velocities x 0.1 per second) for whatever still rolls."""
_CHECK_STEPS = 240
"""Then 1 s undamped: the pose must stay at rest on its own (``tol.demo_rest_drift_m``)."""
_MAX_DROPS = 3
"""Drops (new random orientations) tried before a scene that will not come to rest is kept."""


def _add_plane(client: int) -> int:
    pybullet.resetSimulation(physicsClientId=client)
    pybullet.setGravity(0, 0, -9.81, physicsClientId=client)
    pybullet.setTimeStep(_DT, physicsClientId=client)
    plane_shape = pybullet.createCollisionShape(pybullet.GEOM_PLANE, physicsClientId=client)
    plane = pybullet.createMultiBody(0.0, plane_shape, physicsClientId=client)
    pybullet.changeDynamics(plane, -1, lateralFriction=0.8, physicsClientId=client)
    return plane


def _add_body(
    client: int, proxy: ProxyObject, T_w2o: np.ndarray, *, rolling_friction: float
) -> int:
    """The proxy (convex-hull collision shape, mesh visual) with its model frame at ``T_w2o``."""
    mesh = proxy.mesh
    col = pybullet.createCollisionShape(
        pybullet.GEOM_MESH, vertices=mesh.convex_hull.vertices.tolist(), physicsClientId=client
    )
    vis = pybullet.createVisualShape(
        pybullet.GEOM_MESH,
        vertices=mesh.vertices.tolist(),
        indices=mesh.faces.ravel().tolist(),
        physicsClientId=client,
    )
    pos, orn = pose_to_pybullet(T_w2o)
    body = pybullet.createMultiBody(
        baseMass=max(0.02, mesh.volume * _DENSITY_KG_M3),
        baseCollisionShapeIndex=col,
        baseVisualShapeIndex=vis,
        basePosition=pos,
        baseOrientation=orn,
        baseInertialFramePosition=mesh.center_mass.tolist(),
        physicsClientId=client,
    )
    pybullet.changeDynamics(
        body,
        -1,
        lateralFriction=0.7,
        rollingFriction=rolling_friction,
        spinningFriction=_SPINNING_FRICTION,
        restitution=0.0,
        linearDamping=_LINEAR_DAMPING,
        angularDamping=_ANGULAR_DAMPING,
        physicsClientId=client,
    )
    return body


def _model_poses(
    client: int, proxies: Mapping[int, ProxyObject], ids: list[int], bodies: list[int]
) -> list[np.ndarray]:
    poses = []
    for b, i in zip(bodies, ids, strict=True):
        # PyBullet reports the pose of the inertial frame (centre of mass), not the link frame
        pos, orn = pybullet.getBasePositionAndOrientation(b, physicsClientId=client)
        T_w2com = pose_from_pybullet(pos, orn)
        poses.append(T_w2com @ make_transform(None, -proxies[i].mesh.center_mass))
    return poses


def _corners_w(client: int, bodies: list[int], corners_com: list[np.ndarray]) -> np.ndarray:
    """(N, 8, 3) world positions of each body's bounding-box corners."""
    out = []
    for body, c in zip(bodies, corners_com, strict=True):
        pos, orn = pybullet.getBasePositionAndOrientation(body, physicsClientId=client)
        T = pose_from_pybullet(pos, orn)
        out.append(c @ T[:3, :3].T + T[:3, 3])
    return np.asarray(out)


def _drop(
    client: int,
    proxies: Mapping[int, ProxyObject],
    ids: list[int],
    rng: np.random.Generator,
) -> tuple[list[int], int, bool]:
    """Drop ``ids`` at separated spots and settle them; returns bodies, plane, at rest."""
    plane = _add_plane(client)
    radii = [proxies[i].diameter_m / 2.0 for i in ids]
    spots: list[np.ndarray] = []
    area = 0.6 * float(np.sqrt(np.sum(np.square(radii))))  # grows below when crowded
    for r in radii:
        xy = np.zeros(2)  # for the type checker: the first try below replaces it
        for attempt in range(400):
            xy = rng.uniform(-area, area, size=2)
            if all(
                np.linalg.norm(xy - s) > r + rs + 0.01 for s, rs in zip(spots, radii, strict=False)
            ):
                break
            if attempt % 50 == 49:
                area *= 1.15
        spots.append(xy)
    bodies = []
    for i, xy, r in zip(ids, spots, radii, strict=True):
        T = make_transform(_random_rotation(rng), [xy[0], xy[1], r + 0.005])
        bodies.append(_add_body(client, proxies[i], T, rolling_friction=_ROLLING_FRICTION))
    corners_com = [
        trimesh.bounds.corners(proxies[i].mesh.bounds) - proxies[i].mesh.center_mass for i in ids
    ]
    if not _run_until_rest(client, bodies, corners_com, _FREE_STEPS, min_steps=240):
        # still rolling or rocking: damp the motion away (a can on its side stops where it is)
        for body in bodies:
            pybullet.changeDynamics(
                body,
                -1,
                linearDamping=_SETTLE_DAMPING,
                angularDamping=_SETTLE_DAMPING,
                physicsClientId=client,
            )
        _run_until_rest(client, bodies, corners_com, _DAMPED_STEPS, min_steps=0)
        for body in bodies:
            pybullet.changeDynamics(
                body,
                -1,
                linearDamping=_LINEAR_DAMPING,
                angularDamping=_ANGULAR_DAMPING,
                physicsClientId=client,
            )
    # the pose must be a real rest, not one held by damping: 1 s more, undamped
    before = _corners_w(client, bodies, corners_com)
    for _ in range(_CHECK_STEPS):
        pybullet.stepSimulation(physicsClientId=client)
    moved = float(np.max(np.linalg.norm(_corners_w(client, bodies, corners_com) - before, axis=-1)))
    return bodies, plane, moved < tol.demo_rest_drift_m


def _run_until_rest(
    client: int, bodies: list[int], corners_com: list[np.ndarray], max_steps: int, *, min_steps: int
) -> bool:
    """Step until no bounding-box corner of any body moves more than ``tol.demo_rest_move_m``
    between two checks ``_CHECK_EVERY`` steps apart, twice in a row. Displacement over a window,
    not the instantaneous velocity: the engine's contacts jitter by mm per second in place."""
    resting, prev = 0, _corners_w(client, bodies, corners_com)
    for step in range(1, max_steps + 1):
        pybullet.stepSimulation(physicsClientId=client)
        if step % _CHECK_EVERY == 0:
            now = _corners_w(client, bodies, corners_com)
            moved = float(np.max(np.linalg.norm(now - prev, axis=-1)))
            prev = now
            resting = resting + 1 if moved < tol.demo_rest_move_m and step >= min_steps else 0
            if resting >= 2:
                return True
    return False


def _settle_scene(
    client: int,
    proxies: Mapping[int, ProxyObject],
    ids: list[int],
    rng: np.random.Generator,
    scene_id: int,
) -> tuple[list[int], list[np.ndarray], float]:
    bodies: list[int] = []  # for the type checker: the first drop below replaces them
    plane = -1
    for attempt in range(1, _MAX_DROPS + 1):
        bodies, plane, at_rest = _drop(client, proxies, ids, rng)
        if at_rest:
            log.debug("scene %d: at rest (drop %d)", scene_id, attempt)
            break
        log.info("scene %d: drop %d did not come to rest; dropping again", scene_id, attempt)
    else:
        log.warning(
            "scene %d (objects %s): not at rest after %d drops; keeping the last",
            scene_id,
            ids,
            _MAX_DROPS,
        )
    poses = _model_poses(client, proxies, ids, bodies)
    depth = penetration_depth_m(client, bodies, plane)
    return bodies, poses, depth


def settle_drift_m(
    proxies: Mapping[int, ProxyObject],
    objects: Sequence[SceneObject],
    *,
    seconds: float = 1.0,
    rolling_friction: float = 0.0,
) -> np.ndarray:
    """How far (metres) each of ``objects`` moves when its scene is simulated for ``seconds``.

    The objects are placed at their poses on the table with ``rolling_friction`` (0: PyBullet's
    default); returns, per object, the largest displacement of its bounding-box corners, (N,).
    Settled scenes should barely move.
    """
    client = pybullet.connect(pybullet.DIRECT)
    try:
        _add_plane(client)
        ids = [o.obj_id for o in objects]
        bodies = [
            _add_body(client, proxies[o.obj_id], o.T_w2o, rolling_friction=rolling_friction)
            for o in objects
        ]
        for b, o in zip(bodies, objects, strict=True):  # exactly there (reset: the COM pose)
            T_w2com = o.T_w2o @ make_transform(None, proxies[o.obj_id].mesh.center_mass)
            pos, orn = pose_to_pybullet(T_w2com)
            pybullet.resetBasePositionAndOrientation(b, pos, orn, physicsClientId=client)
        for _ in range(round(seconds / _DT)):
            pybullet.stepSimulation(physicsClientId=client)
        after = _model_poses(client, proxies, ids, bodies)
        drift = []
        for o, T in zip(objects, after, strict=True):
            corners = trimesh.bounds.corners(proxies[o.obj_id].mesh.bounds)
            a = corners @ o.T_w2o[:3, :3].T + o.T_w2o[:3, 3]
            b = corners @ T[:3, :3].T + T[:3, 3]
            drift.append(float(np.max(np.linalg.norm(a - b, axis=1))))
        return np.asarray(drift)
    finally:
        pybullet.disconnect(physicsClientId=client)


def make_scenes(
    proxies: Mapping[int, ProxyObject],
    *,
    n_scenes: int = 8,
    n_images: int = 5,
    seed: int = 0,
    render_downscale: int = 4,
) -> list[DemoScene]:
    """Settle ``n_scenes`` scenes (ids 1..n) of 3-6 of ``proxies`` each and place cameras.

    Deterministic for the same proxies, counts and seed. ``render_downscale`` renders the
    visibility masks at 1/k resolution (pixel counts are scaled back up).
    """
    if len(proxies) < 3:
        raise ValueError(f"a demo scene needs at least 3 objects, got {len(proxies)}")
    rng = np.random.default_rng([seed, 7])
    ids = sorted(proxies)
    client = pybullet.connect(pybullet.DIRECT)
    try:
        scenes = []
        for s, scene_ids in enumerate(_assign_objects(ids, n_scenes, rng), start=1):
            bodies, poses, depth = _settle_scene(client, proxies, scene_ids, rng, s)
            centre = np.mean([T[:2, 3] for T in poses], axis=0)
            reach = max(
                np.linalg.norm(T[:2, 3] - centre) + proxies[i].diameter_m / 2
                for i, T in zip(scene_ids, poses, strict=True)
            )
            vfov_half = np.arctan(IMAGE_SIZE[1] / 2 / CAMERA_K[1, 1])
            dist = max(0.6, 0.95 * reach / np.tan(vfov_half))
            az0 = rng.uniform(0, 2 * np.pi)
            cams, vis = [], []
            target = np.array([centre[0], centre[1], 0.03])
            for k in range(n_images):
                az = az0 + 2 * np.pi * k / n_images + rng.uniform(-0.2, 0.2)
                el = np.radians(rng.uniform(35.0, 60.0))
                eye = target + dist * np.array(
                    [np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]
                )
                T_w2c = look_at_T_w2c(eye, target)
                cams.append(T_w2c)
                poses_com = [
                    T @ make_transform(None, proxies[i].mesh.center_mass)
                    for i, T in zip(scene_ids, poses, strict=True)
                ]
                vis.append(_visibility(client, bodies, poses_com, T_w2c, render_downscale))
            objects = tuple(SceneObject(i, T) for i, T in zip(scene_ids, poses, strict=True))
            scenes.append(DemoScene(s, objects, tuple(cams), tuple(vis), depth))
            log.debug("scene %d: objects %s, max penetration %.2g m", s, scene_ids, depth)
        return scenes
    finally:
        pybullet.disconnect(physicsClientId=client)


def _visibility(
    client: int, bodies: list[int], poses_com: list[np.ndarray], T_w2c: np.ndarray, downscale: int
) -> tuple[VisibilityStats, ...]:
    """Visibility of each body; ``poses_com`` are the bodies' centre-of-mass poses."""
    s2 = downscale * downscale
    seg = _render_seg(client, T_w2c, downscale)
    far = [0.0, 0.0, -100.0]
    stats = []
    for b in bodies:
        visib = seg == b
        grown = ndimage.binary_dilation(visib, iterations=1)
        if np.any(np.isin(seg[grown & ~visib], [o for o in bodies if o != b])):
            # possibly occluded: render the object alone (the others moved out of view)
            for o in bodies:
                if o != b:
                    pybullet.resetBasePositionAndOrientation(
                        o, far, [0, 0, 0, 1], physicsClientId=client
                    )
            alone = (_render_seg(client, T_w2c, downscale) == b) | visib
            for o, T in zip(bodies, poses_com, strict=True):
                if o != b:
                    pos, orn = pose_to_pybullet(T)
                    pybullet.resetBasePositionAndOrientation(o, pos, orn, physicsClientId=client)
        else:
            alone = visib
        stats.append(
            VisibilityStats(
                bbox_obj=_bbox(alone, downscale),
                bbox_visib=_bbox(visib, downscale),
                px_count_all=int(alone.sum()) * s2,
                px_count_visib=int(visib.sum()) * s2,
            )
        )
    return tuple(stats)
