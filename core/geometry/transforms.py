"""SE(3) and quaternion helpers. Quaternions are wxyz, unit norm; transforms are named `a_T_b`.

`a_T_b` maps coordinates in frame b to frame a (so `world_T_object @ p_object = p_world`).
Functions take and return plain numpy arrays and broadcast over leading dimensions; `Pose`
wraps one rigid transform for code that passes poses around.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

QUAT_NORM_TOLERANCE = 1e-3


def quat_normalize(quat: np.ndarray) -> np.ndarray:
    """Unit quaternion(s) with non-negative w (a canonical sign)."""
    q = np.asarray(quat, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_multiply(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Hamilton product q1 ⊗ q2 (wxyz): rotate by q2, then by q1."""
    w1, x1, y1, z1 = np.moveaxis(np.asarray(q1, dtype=float), -1, 0)
    w2, x2, y2, z2 = np.moveaxis(np.asarray(q2, dtype=float), -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def quat_conjugate(quat: np.ndarray) -> np.ndarray:
    """Inverse of unit quaternion(s)."""
    q = np.array(quat, dtype=float)
    q[..., 1:] *= -1.0
    return q


def quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix (or matrices) from wxyz quaternion(s)."""
    q = np.asarray(quat, dtype=float)
    return Rotation.from_quat(q[..., [1, 2, 3, 0]].reshape(-1, 4)).as_matrix().reshape(q.shape[:-1] + (3, 3))


def matrix_to_quat(rotation: np.ndarray) -> np.ndarray:
    """wxyz quaternion(s) with w >= 0 from 3x3 rotation matrix (or matrices)."""
    r = np.asarray(rotation, dtype=float)
    xyzw = Rotation.from_matrix(r.reshape(-1, 3, 3)).as_quat()
    return quat_normalize(xyzw[:, [3, 0, 1, 2]].reshape(r.shape[:-2] + (4,)))


def quat_from_axis_angle(axis: np.ndarray, angle_rad: float | np.ndarray) -> np.ndarray:
    """wxyz quaternion for a rotation of `angle_rad` about `axis`."""
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * np.asarray(angle_rad, dtype=float)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * axis], axis=-1)


def quat_angle(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Angle in rad between two orientations: 2·acos(|⟨q1, q2⟩|)."""
    dot = np.abs(np.sum(np.asarray(q1, dtype=float) * np.asarray(q2, dtype=float), axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def pose_to_matrix(pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """4x4 homogeneous transform(s) from position(s) and wxyz quaternion(s)."""
    pos = np.asarray(pos, dtype=float)
    rot = quat_to_matrix(quat)
    out = np.zeros(rot.shape[:-2] + (4, 4))
    out[..., :3, :3] = rot
    out[..., :3, 3] = pos
    out[..., 3, 3] = 1.0
    return out


def matrix_to_pose(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position, wxyz quaternion) from 4x4 homogeneous transform(s)."""
    m = np.asarray(matrix, dtype=float)
    return m[..., :3, 3].copy(), matrix_to_quat(m[..., :3, :3])


def invert_transform(a_T_b: np.ndarray) -> np.ndarray:
    """b_T_a from a_T_b (4x4, broadcasting)."""
    m = np.asarray(a_T_b, dtype=float)
    out = np.zeros_like(m)
    rot_t = np.swapaxes(m[..., :3, :3], -1, -2)
    out[..., :3, :3] = rot_t
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rot_t, m[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def transform_points(a_T_b: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """Points given in frame b, expressed in frame a."""
    m = np.asarray(a_T_b, dtype=float)
    return np.asarray(points_b, dtype=float) @ m[:3, :3].T + m[:3, 3]


@dataclass(frozen=True)
class Pose:
    """One rigid transform `a_T_b`: position (m) and wxyz unit quaternion."""

    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)

    @staticmethod
    def from_arrays(pos: Any, quat: Any) -> "Pose":
        """A Pose from array-likes; the quaternion is normalised to w >= 0."""
        q = quat_normalize(np.asarray(quat, dtype=float))
        return Pose(tuple(float(v) for v in np.asarray(pos, dtype=float)), tuple(float(v) for v in q))

    @staticmethod
    def from_matrix(matrix: np.ndarray) -> "Pose":
        """A Pose from a 4x4 homogeneous transform."""
        pos, quat = matrix_to_pose(matrix)
        return Pose.from_arrays(pos, quat)

    @property
    def matrix(self) -> np.ndarray:
        """The 4x4 homogeneous transform."""
        return pose_to_matrix(np.array(self.pos), np.array(self.quat))

    def inverse(self) -> "Pose":
        """b_T_a for this a_T_b."""
        return Pose.from_matrix(invert_transform(self.matrix))

    def __matmul__(self, other: "Pose") -> "Pose":
        """Composition: (a_T_b @ b_T_c) = a_T_c."""
        return Pose.from_matrix(self.matrix @ other.matrix)

    def to_dict(self) -> dict[str, list[float]]:
        """JSON form: {"pos": [x, y, z], "quat": [w, x, y, z]}."""
        return {"pos": list(self.pos), "quat": list(self.quat)}

    @staticmethod
    def identity() -> "Pose":
        """The identity transform."""
        return Pose()
