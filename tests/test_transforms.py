"""Frames: SE(3) helpers and the quaternion conventions (property tests)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from graspbench_core import transforms as tf
from graspbench_core.tolerances import tol

finite = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
angles = st.floats(-np.pi, np.pi, allow_nan=False)


@st.composite
def rigid(draw) -> np.ndarray:
    axis = np.array([draw(finite), draw(finite), draw(finite)])
    if np.linalg.norm(axis) < 1e-3:
        axis = np.array([0.0, 0.0, 1.0])
    R = tf.rotation_about_axis(axis, draw(angles))
    return tf.make_transform(R, [draw(finite), draw(finite), draw(finite)])


@settings(max_examples=200, deadline=None)
@given(rigid())
def test_inverse_composes_to_identity(T_a2b: np.ndarray) -> None:
    np.testing.assert_allclose(T_a2b @ tf.invert(T_a2b), np.eye(4), atol=1e-9)
    np.testing.assert_allclose(tf.invert(T_a2b) @ T_a2b, np.eye(4), atol=1e-9)
    np.testing.assert_allclose(tf.invert(tf.invert(T_a2b)), T_a2b, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(rigid(), rigid(), rigid())
def test_chain_is_matrix_composition_and_maps_points(T_w2c, T_c2o, T_o2g) -> None:
    T_w2g = tf.chain_w2g(T_w2c, T_c2o, T_o2g)
    np.testing.assert_allclose(T_w2g, T_w2c @ T_c2o @ T_o2g, atol=1e-9)
    # A point given in g maps to world coordinates through each link in turn.
    p_g = np.array([0.1, -0.2, 0.3, 1.0])
    np.testing.assert_allclose(T_w2g @ p_g, T_w2c @ (T_c2o @ (T_o2g @ p_g)), atol=1e-9)
    # Inverse of the chain is the reversed chain of inverses.
    np.testing.assert_allclose(
        tf.invert(T_w2g), tf.invert(T_o2g) @ tf.invert(T_c2o) @ tf.invert(T_w2c), atol=1e-8
    )
    tf.check_transform(T_w2g)


@settings(max_examples=100, deadline=None)
@given(rigid())
def test_identity_is_neutral(T: np.ndarray) -> None:
    np.testing.assert_allclose(tf.chain_w2g(np.eye(4), T, np.eye(4)), T, atol=1e-12)
    np.testing.assert_allclose(tf.invert(np.eye(4)), np.eye(4))


def test_chain_accepts_a_stack_of_grasps() -> None:
    T_o2g = np.stack([tf.make_transform(t=[i, 0, 0]) for i in range(5)])
    T_w2c = tf.make_transform(t=[0, 0, 1])
    out = tf.chain_w2g(T_w2c, np.eye(4), T_o2g)
    assert out.shape == (5, 4, 4)
    np.testing.assert_allclose(out[:, :3, 3], [[i, 0, 1] for i in range(5)])


@settings(max_examples=200, deadline=None)
@given(rigid())
def test_quaternion_round_trips_and_conventions(T: np.ndarray) -> None:
    R = T[:3, :3]
    q_wxyz = tf.matrix_to_quat_wxyz(R)
    q_xyzw = tf.matrix_to_quat_xyzw(R)
    assert q_wxyz[0] >= 0.0
    np.testing.assert_allclose(q_xyzw, tf.wxyz_to_xyzw(q_wxyz))
    np.testing.assert_allclose(q_wxyz, tf.xyzw_to_wxyz(q_xyzw))
    np.testing.assert_allclose(tf.quat_wxyz_to_matrix(q_wxyz), R, atol=1e-9)
    np.testing.assert_allclose(tf.quat_xyzw_to_matrix(q_xyzw), R, atol=1e-9)
    pos, orn = tf.pose_to_pybullet(T)
    np.testing.assert_allclose(tf.pose_from_pybullet(pos, orn), T, atol=1e-9)


def test_quaternion_orders_on_a_known_rotation() -> None:
    # 90 degrees about z: w = cos 45, z = sin 45.
    R = tf.rotation_about_axis([0, 0, 1], np.pi / 2)
    s = np.sqrt(0.5)
    np.testing.assert_allclose(tf.matrix_to_quat_wxyz(R), [s, 0, 0, s], atol=1e-12)
    np.testing.assert_allclose(tf.matrix_to_quat_xyzw(R), [0, 0, s, s], atol=1e-12)
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_pybullet_agrees_on_quaternion_order() -> None:
    pybullet = pytest.importorskip("pybullet")
    R = tf.euler_xyz_deg_to_matrix(10.0, -35.0, 120.0)
    q = tf.matrix_to_quat_xyzw(R)
    R_pb = np.array(pybullet.getMatrixFromQuaternion(q.tolist())).reshape(3, 3)
    np.testing.assert_allclose(R_pb, R, atol=1e-9)


def test_non_orthonormal_rotation_is_refused_unless_asked() -> None:
    R = tf.rotation_about_axis([1, 2, 3], 0.7)
    bad = R * 1.01
    with pytest.raises(ValueError, match="not orthonormal"):
        tf.check_rotation(bad, name="cam_R_m2c")
    fixed = tf.orthonormalize(bad)
    np.testing.assert_allclose(fixed, R, atol=1e-9)
    tf.check_rotation(fixed)
    # Within the tolerance, accepted as is.
    tf.check_rotation(R + tol.rotation_orthonormal / 10)


def test_reflection_and_bad_shapes_are_refused() -> None:
    with pytest.raises(ValueError, match="not proper"):
        tf.check_rotation(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="3x3"):
        tf.check_rotation(np.eye(4))
    with pytest.raises(ValueError, match="NaN"):
        tf.check_transform(np.full((4, 4), np.nan))
    T = np.eye(4)
    T[3, 0] = 1.0
    with pytest.raises(ValueError, match="last row"):
        tf.check_transform(T)
    with pytest.raises(ValueError, match="unit norm"):
        tf.quat_wxyz_to_matrix([2.0, 0, 0, 0])


def test_pose_tuples_compose_and_invert_like_matrices():
    rng = np.random.default_rng(3)
    for _ in range(20):
        A = tf.make_transform(
            tf.rotation_about_axis(rng.normal(size=3), rng.uniform(-3, 3)), rng.normal(size=3)
        )
        B = tf.make_transform(
            tf.rotation_about_axis(rng.normal(size=3), rng.uniform(-3, 3)), rng.normal(size=3)
        )
        a = tuple(map(tuple, tf.pose_to_pybullet(A)))
        b = tuple(map(tuple, tf.pose_to_pybullet(B)))
        np.testing.assert_allclose(tf.pose_from_pybullet(*tf.compose_pq(a, b)), A @ B, atol=1e-12)
        np.testing.assert_allclose(
            tf.pose_from_pybullet(*tf.invert_pq(a)), tf.invert(A), atol=1e-12
        )
    # double precision, unlike PyBullet's own multiplyTransforms (single precision)
    p, _ = tf.compose_pq(
        ((0.1, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)), ((0.2, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    )
    assert p[0] == 0.1 + 0.2
