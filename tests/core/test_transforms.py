"""SE(3) helpers: wxyz quaternions and frame-named transforms."""

from __future__ import annotations

import numpy as np

from graspstudio.core.transforms import (
    Pose,
    invert_transform,
    inverted,
    matrix_to_pose,
    matrix_to_quat,
    pose_to_matrix,
    quat_angle,
    quat_from_axis_angle,
    quat_multiply,
    quat_to_matrix,
)


def test_quaternion_order_is_wxyz():
    quat = quat_from_axis_angle(np.array([0, 0, 1.0]), np.pi / 2)
    assert np.allclose(quat, [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    assert np.allclose(quat_to_matrix(quat) @ [1, 0, 0], [0, 1, 0])


def test_matrix_quat_round_trip_and_multiply():
    rng = np.random.default_rng(0)
    q1, q2 = (q / np.linalg.norm(q) for q in rng.normal(size=(2, 4)))
    assert np.allclose(quat_to_matrix(quat_multiply(q1, q2)), quat_to_matrix(q1) @ quat_to_matrix(q2))
    assert quat_angle(matrix_to_quat(quat_to_matrix(q1)), q1) < 1e-6


def test_pose_composition_and_inverse():
    a_T_b = Pose.from_arrays([0.1, 0, 0], quat_from_axis_angle(np.array([0, 0, 1.0]), 0.3))
    b_T_c = Pose.from_arrays([0, 0.2, 0], quat_from_axis_angle(np.array([1.0, 0, 0]), -0.7))
    assert np.allclose((a_T_b @ b_T_c).matrix, a_T_b.matrix @ b_T_c.matrix)
    assert np.allclose((a_T_b @ a_T_b.inverse()).matrix, np.eye(4), atol=1e-12)
    assert np.allclose(invert_transform(a_T_b.matrix), a_T_b.inverse().matrix)


def test_inverting_many_poses_at_once_gives_each_ones_inverse_exactly():
    # grasps.xml writes every grasp's object_T_gripper in one pass: the same doubles as Pose.inverse.
    rng = np.random.default_rng(2)
    quats = rng.normal(size=(500, 4))
    poses = [Pose.from_arrays(p, q) for p, q in zip(rng.uniform(-0.1, 0.1, size=(500, 3)), quats, strict=True)]
    assert inverted(poses) == [p.inverse() for p in poses]
    assert inverted([]) == []


def test_quat_angle_ignores_sign():
    q = quat_from_axis_angle(np.array([0, 1.0, 0]), 0.5)
    assert abs(quat_angle(q, -q)) < 1e-7
    assert abs(quat_angle(q, np.array([1.0, 0, 0, 0])) - 0.5) < 1e-9


def test_quat_multiply_is_the_hamilton_product():
    q1 = quat_from_axis_angle(np.array([0, 0, 1.0]), np.pi / 2)
    q2 = quat_from_axis_angle(np.array([1.0, 0, 0]), np.pi / 2)
    w1, v1, w2, v2 = q1[0], q1[1:], q2[0], q2[1:]
    expected = np.concatenate([[w1 * w2 - v1 @ v2], w1 * v2 + w2 * v1 + np.cross(v1, v2)])
    assert np.allclose(quat_multiply(q1, q2), expected, atol=1e-15)


def test_stacks_of_transforms_broadcast():
    rng = np.random.default_rng(1)
    quats = rng.normal(size=(2, 3, 4))
    quats /= np.linalg.norm(quats, axis=-1, keepdims=True)
    positions = rng.normal(size=(2, 3, 3))
    a_T_b = pose_to_matrix(positions, quats)
    assert a_T_b.shape == (2, 3, 4, 4)
    assert np.allclose(invert_transform(a_T_b) @ a_T_b, np.eye(4), atol=1e-12)
    pos, quat = matrix_to_pose(a_T_b)
    assert np.allclose(pos, positions) and np.all(quat[..., 0] >= 0)
    assert np.allclose(np.abs(np.sum(quat * quats, axis=-1)), 1.0)


def test_rpy_in_degrees_round_trips_and_is_fixed_axis_xyz():
    from graspstudio.core.transforms import quat_from_rpy_deg, quat_to_matrix, quat_to_rpy_deg

    rpy = np.array([10.0, -35.0, 120.0])
    q = quat_from_rpy_deg(rpy)
    assert np.allclose(quat_to_rpy_deg(q), rpy)
    r, p, y = np.radians(rpy)
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    assert np.allclose(quat_to_matrix(q), rz @ ry @ rx)  # R = Rz(yaw) Ry(pitch) Rx(roll)
