"""SE(3) helpers in the paper's naming, and the only place quaternions are converted.

``T_a2b`` is the pose of frame ``b`` expressed in frame ``a``: a (4, 4) float64 homogeneous matrix
that maps points from ``b`` coordinates to ``a`` coordinates (``p_a = T_a2b @ p_b``). Frames: ``w``
world, ``c`` camera, ``o`` object, ``g`` gripper tool centre point (TCP). Translations are metres
inside the library (BOP files are converted at the reader boundary).

Quaternion conventions: PyBullet uses ``xyzw``, viser uses ``wxyz``. Convert only with the functions
here.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .tolerances import tol

__all__ = [
    "chain_w2g",
    "check_rotation",
    "check_transform",
    "compose_pq",
    "euler_xyz_deg_to_matrix",
    "invert",
    "invert_pq",
    "make_transform",
    "matrix_to_quat_wxyz",
    "matrix_to_quat_xyzw",
    "orthonormalize",
    "pose_from_pybullet",
    "pose_to_pybullet",
    "quat_wxyz_to_matrix",
    "quat_xyzw_to_matrix",
    "quat_xyzw_to_rows",
    "rotation_about_axis",
    "rotation_angle_deg",
    "wxyz_to_xyzw",
    "xyzw_to_wxyz",
]

Mat3 = NDArray[np.float64]
Mat4 = NDArray[np.float64]


def check_rotation(R: ArrayLike, *, name: str = "R", atol: float | None = None) -> Mat3:
    """Return ``R`` as a (3, 3) float64 rotation or raise ``ValueError`` naming ``name``.

    A rotation must be finite, orthonormal (``R.T @ R == I`` within ``atol``) and proper
    (``det R == +1``).
    """
    atol = tol.rotation_orthonormal if atol is None else atol
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3):
        raise ValueError(f"{name}: expected a 3x3 rotation, got shape {R.shape}")
    if not np.all(np.isfinite(R)):
        raise ValueError(f"{name}: rotation contains NaN or inf: {R.tolist()}")
    dev = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if dev > atol:
        raise ValueError(
            f"{name}: rotation is not orthonormal (max |R^T R - I| = {dev:.3g} > {atol:.3g})"
        )
    det = float(np.linalg.det(R))
    if abs(det - 1.0) > atol * 3:
        raise ValueError(f"{name}: rotation is not proper (det = {det:.6f}, expected +1)")
    return R


def orthonormalize(R: ArrayLike, *, name: str = "R", max_deviation: float | None = None) -> Mat3:
    """Nearest proper rotation to a near-rotation ``R`` (SVD projection). Only call when the
    caller asks for it.

    Refuses (``ValueError`` naming ``name``) what is not a slightly-off rotation: non-finite
    values, ``det R <= 0`` (an all-zero R, a reflection) or ``max |R^T R - I|`` above
    ``max_deviation`` (default ``tol.rotation_repairable``), whose "nearest rotation" would be
    an arbitrary one.
    """
    limit = tol.rotation_repairable if max_deviation is None else max_deviation
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise ValueError(f"{name}: expected a finite 3x3 matrix to orthonormalize")
    det = float(np.linalg.det(R))
    if det <= 0:
        what = "all zero" if not np.any(R) else ("a reflection" if det < 0 else "singular")
        raise ValueError(
            f"{name}: cannot orthonormalize: R is {what} (det = {det:.6g}); only near-rotations "
            "with det > 0 are repaired"
        )
    dev = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if dev > limit:
        raise ValueError(
            f"{name}: cannot orthonormalize: R is far from a rotation (max |R^T R - I| = "
            f"{dev:.3g} > {limit:.3g}); only near-rotations are repaired"
        )
    U, _, Vt = np.linalg.svd(R)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def make_transform(R: ArrayLike | None = None, t: ArrayLike | None = None) -> Mat4:
    """Build a (4, 4) homogeneous transform from a (3, 3) rotation and a (3,) translation."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = np.asarray(R, dtype=np.float64)
    if t is not None:
        T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return T


def check_transform(T: ArrayLike, *, name: str = "T", atol: float | None = None) -> Mat4:
    """Return ``T`` as a (4, 4) float64 rigid transform or raise ``ValueError`` naming ``name``."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"{name}: expected a 4x4 transform, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError(f"{name}: transform contains NaN or inf")
    if float(np.max(np.abs(T[3] - [0.0, 0.0, 0.0, 1.0]))) > tol.homogeneous_last_row:
        raise ValueError(f"{name}: last row must be [0, 0, 0, 1], got {T[3].tolist()}")
    check_rotation(T[:3, :3], name=f"{name} rotation", atol=atol)
    return T


def invert(T_a2b: ArrayLike) -> Mat4:
    """Inverse ``T_b2a`` of a rigid transform ``T_a2b`` (or a stack (..., 4, 4)), exactly."""
    T = np.asarray(T_a2b, dtype=np.float64)
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    out[..., 3, 3] = 1.0
    return out


def chain_w2g(T_w2c: ArrayLike, T_c2o: ArrayLike, T_o2g: ArrayLike) -> Mat4:
    """Gripper pose in the world: ``T_w2g = T_w2c @ T_c2o @ T_o2g``.

    With ``T_c2o`` the true pose this is ``T_w2g_gt``; with the estimate it is ``T_w2g_est``, the
    pose at which the grasp is executed. ``T_o2g`` may be a stack (N, 4, 4).
    """
    T_w2o = np.asarray(T_w2c, dtype=np.float64) @ np.asarray(T_c2o, dtype=np.float64)
    return np.matmul(T_w2o, np.asarray(T_o2g, dtype=np.float64))


def rotation_about_axis(axis: ArrayLike, angle_rad: float) -> Mat3:
    """Rodrigues rotation about ``axis`` (any non-zero length) by ``angle_rad``."""
    a = np.asarray(axis, dtype=np.float64).reshape(3)
    n = float(np.linalg.norm(a))
    if n == 0.0:
        raise ValueError("rotation axis must be non-zero")
    a = a / n
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle_rad) * K + (1.0 - np.cos(angle_rad)) * (K @ K)


def rotation_angle_deg(R: ArrayLike) -> float | NDArray[np.float64]:
    """Rotation angle of ``R`` (or a stack) in degrees, in [0, 180]."""
    R = np.asarray(R, dtype=np.float64)
    tr = np.trace(R, axis1=-2, axis2=-1)
    c = np.clip((tr - 1.0) / 2.0, -1.0, 1.0)
    out = np.degrees(np.arccos(c))
    return float(out) if np.ndim(out) == 0 else out


def euler_xyz_deg_to_matrix(rx_deg: float, ry_deg: float, rz_deg: float) -> Mat3:
    """Rotation from extrinsic x, then y, then z rotations in degrees: ``Rz @ Ry @ Rx``."""
    rx, ry, rz = np.radians([rx_deg, ry_deg, rz_deg])
    return (
        rotation_about_axis([0, 0, 1], rz)
        @ rotation_about_axis([0, 1, 0], ry)
        @ rotation_about_axis([1, 0, 0], rx)
    )


def _quat_wxyz_to_matrix(q: NDArray[np.float64]) -> Mat3:
    n = float(np.linalg.norm(q))
    if not np.isfinite(n) or abs(n - 1.0) > tol.quaternion_norm:
        raise ValueError(f"quaternion must have unit norm, got |q| = {n}")
    w, x, y, z = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _matrix_to_quat_wxyz(R: ArrayLike) -> NDArray[np.float64]:
    R = np.asarray(R, dtype=np.float64)
    m00, m11, m22 = R[0, 0], R[1, 1], R[2, 2]
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif m00 > m11 and m00 > m22:
        s = 2.0 * np.sqrt(1.0 + m00 - m11 - m22)
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif m11 > m22:
        s = 2.0 * np.sqrt(1.0 + m11 - m00 - m22)
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m22 - m00 - m11)
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    qa = np.asarray(q, dtype=np.float64)
    qa /= np.linalg.norm(qa)
    if qa[0] < 0.0:  # canonical hemisphere: w >= 0
        qa = -qa
    return qa


def xyzw_to_wxyz(q_xyzw: ArrayLike) -> NDArray[np.float64]:
    """PyBullet ``(x, y, z, w)`` → viser ``(w, x, y, z)``."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    return np.concatenate([q[..., 3:4], q[..., 0:3]], axis=-1)


def wxyz_to_xyzw(q_wxyz: ArrayLike) -> NDArray[np.float64]:
    """viser ``(w, x, y, z)`` → PyBullet ``(x, y, z, w)``."""
    q = np.asarray(q_wxyz, dtype=np.float64)
    return np.concatenate([q[..., 1:4], q[..., 0:1]], axis=-1)


def quat_wxyz_to_matrix(q_wxyz: ArrayLike) -> Mat3:
    """Unit quaternion ``(w, x, y, z)`` (viser order) → (3, 3) rotation."""
    return _quat_wxyz_to_matrix(np.asarray(q_wxyz, dtype=np.float64).reshape(4))


def quat_xyzw_to_matrix(q_xyzw: ArrayLike) -> Mat3:
    """Unit quaternion ``(x, y, z, w)`` (PyBullet order) → (3, 3) rotation."""
    return _quat_wxyz_to_matrix(xyzw_to_wxyz(np.asarray(q_xyzw, dtype=np.float64).reshape(4)))


def matrix_to_quat_wxyz(R: ArrayLike) -> NDArray[np.float64]:
    """(3, 3) rotation → unit quaternion ``(w, x, y, z)`` for viser, with ``w >= 0``."""
    return _matrix_to_quat_wxyz(R)


def matrix_to_quat_xyzw(R: ArrayLike) -> NDArray[np.float64]:
    """(3, 3) rotation → unit quaternion ``(x, y, z, w)`` for PyBullet, with ``w >= 0``."""
    return wxyz_to_xyzw(_matrix_to_quat_wxyz(R))


def pose_to_pybullet(T: ArrayLike) -> tuple[list[float], list[float]]:
    """(4, 4) pose → PyBullet ``(position, orientation_xyzw)`` lists."""
    T = np.asarray(T, dtype=np.float64)
    return T[:3, 3].tolist(), matrix_to_quat_xyzw(T[:3, :3]).tolist()


def pose_from_pybullet(position: ArrayLike, orientation_xyzw: ArrayLike) -> Mat4:
    """PyBullet ``(position, orientation_xyzw)`` → (4, 4) pose."""
    q = np.asarray(orientation_xyzw, dtype=np.float64)
    q = q / np.linalg.norm(q)
    return make_transform(quat_xyzw_to_matrix(q), position)


# ---------------------------------------------------------------------------------------------
# Poses as (position, xyzw quaternion) tuples of plain floats, for per-step loops: a few
# microseconds where 4x4 numpy matrices cost tens. Double precision throughout (PyBullet's own
# multiplyTransforms / invertTransform round to single precision).
# ---------------------------------------------------------------------------------------------

PosQuat = tuple[tuple[float, float, float], tuple[float, float, float, float]]
"""A rigid transform as ``(position, xyzw quaternion)``, PyBullet's order."""


def _rotate(q: tuple[float, ...], v: tuple[float, ...]) -> tuple[float, float, float]:
    x, y, z, w = q
    vx, vy, vz = v
    # v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    cx, cy, cz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
    return (
        vx + 2.0 * (w * cx + y * cz - z * cy),
        vy + 2.0 * (w * cy + z * cx - x * cz),
        vz + 2.0 * (w * cz + x * cy - y * cx),
    )


def quat_xyzw_to_rows(q: tuple[float, float, float, float]) -> tuple[float, ...]:
    """The rotation of an xyzw quaternion as 9 row-major floats, PyBullet's own conversion
    (``getMatrixFromQuaternion``, double precision): for per-step checks, where a numpy
    matrix costs more than the step."""
    import pybullet as pb  # already loaded wherever a trial runs

    return tuple(pb.getMatrixFromQuaternion(q))


def compose_pq(a: PosQuat, b: PosQuat) -> PosQuat:
    """``a @ b`` for ``(position, xyzw quaternion)`` poses (unit quaternions)."""
    (p1, q1), (p2, q2) = a, b
    x1, y1, z1, w1 = q1
    x2, y2, z2, w2 = q2
    r = _rotate(q1, p2)
    return (
        (p1[0] + r[0], p1[1] + r[1], p1[2] + r[2]),
        (
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ),
    )


def invert_pq(a: PosQuat) -> PosQuat:
    """Inverse of a ``(position, xyzw quaternion)`` pose (unit quaternion)."""
    p, (x, y, z, w) = a
    qi = (-x, -y, -z, w)
    r = _rotate(qi, p)
    return (-r[0], -r[1], -r[2]), qi
