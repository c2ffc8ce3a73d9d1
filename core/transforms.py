"""SE(3) and quaternion helpers on scipy's `Rotation`. Quaternions are wxyz, unit norm; transforms are named `a_T_b`.

`a_T_b` maps coordinates in frame b to frame a (so `world_T_object @ p_object = p_world`).
Functions take and return plain numpy arrays and broadcast over leading dimensions; `Pose`
wraps one rigid transform for code that passes poses around. Rotations go through
`scipy.spatial.transform.Rotation` (`scalar_first=True` for the wxyz order); every 4x4 homogeneous
transform is built by `rigid_matrix`, and `Pose` composes and inverts through those matrices.

`quat_angle` keeps the closed form 2·acos(|⟨q1, q2⟩|) rather than `Rotation.magnitude()`: the trial's
rotation score and drift are defined with it, and the (more accurate, atan2-based) scipy angle moves
scores by up to ~2e-7. `RigidTransform` is not used: it re-orthonormalises matrices, which moves the
last bits of every stored pose.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

QUAT_NORM_TOLERANCE = 1e-3


def _rotation(quat: ArrayLike) -> Rotation:
    """scipy Rotation(s) from wxyz quaternion(s) (normalised by scipy)."""
    return Rotation.from_quat(np.asarray(quat, dtype=float), scalar_first=True)


def quat_normalize(quat: ArrayLike) -> np.ndarray:
    """Unit quaternion(s) with non-negative w (a canonical sign)."""
    q = np.asarray(quat, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_multiply(q1: ArrayLike, q2: ArrayLike) -> np.ndarray:
    """Hamilton product q1 ⊗ q2 (wxyz) of unit quaternions: rotate by q2, then by q1."""
    return (_rotation(q1) * _rotation(q2)).as_quat(scalar_first=True)


def quat_to_matrix(quat: ArrayLike) -> np.ndarray:
    """3x3 rotation matrix (or matrices) from wxyz quaternion(s)."""
    return _rotation(quat).as_matrix()


def matrix_to_quat(rotation: ArrayLike) -> np.ndarray:
    """wxyz quaternion(s) with w >= 0 from 3x3 rotation matrix (or matrices)."""
    return quat_normalize(Rotation.from_matrix(np.asarray(rotation, dtype=float)).as_quat(scalar_first=True))


def quat_from_axis_angle(axis: ArrayLike, angle_rad: float | ArrayLike) -> np.ndarray:
    """wxyz quaternion for a rotation of `angle_rad` about `axis`."""
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    return Rotation.from_rotvec(axis * np.asarray(angle_rad, dtype=float)[..., None]).as_quat(scalar_first=True)


def quat_from_rpy_deg(rpy_deg: ArrayLike) -> np.ndarray:
    """wxyz quaternion of roll, pitch, yaw in degrees: R = Rz(yaw) · Ry(pitch) · Rx(roll) (fixed axes x, y, z)."""
    return Rotation.from_euler("xyz", np.asarray(rpy_deg, dtype=float), degrees=True).as_quat(scalar_first=True)


def quat_to_rpy_deg(quat: ArrayLike) -> np.ndarray:
    """Roll, pitch, yaw in degrees of a wxyz quaternion (the inverse of `quat_from_rpy_deg`)."""
    return _rotation(quat).as_euler("xyz", degrees=True)


def quat_angle(q1: ArrayLike, q2: ArrayLike) -> np.ndarray:
    """Angle in rad between two orientations: 2·acos(|⟨q1, q2⟩|)."""
    # The closed form on purpose: the trial's scores are defined with it (see the module docstring).
    dot = np.abs(np.sum(np.asarray(q1, dtype=float) * np.asarray(q2, dtype=float), axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def quat_angle_float(q1: Sequence[float], q2: Sequence[float]) -> float:
    """`quat_angle` of two plain wxyz sequences (the trial's per-tick checks, where numpy's per-call cost
    is most of the work); the same closed form, summed in the same order."""
    dot = abs(q1[0] * q2[0] + q1[1] * q2[1] + q1[2] * q2[2] + q1[3] * q2[3])
    return 2.0 * math.acos(min(dot, 1.0))


def rigid_matrix(rotation: ArrayLike, position: ArrayLike) -> np.ndarray:
    """4x4 homogeneous transform(s) from 3x3 rotation(s) and position(s): the one place 4x4s are built."""
    rot = np.asarray(rotation, dtype=float)
    out = np.zeros(rot.shape[:-2] + (4, 4))
    out[..., :3, :3] = rot
    out[..., :3, 3] = np.asarray(position, dtype=float)
    out[..., 3, 3] = 1.0
    return out


def pose_to_matrix(pos: ArrayLike, quat: ArrayLike) -> np.ndarray:
    """4x4 homogeneous transform(s) from position(s) and wxyz quaternion(s)."""
    return rigid_matrix(quat_to_matrix(quat), pos)


def matrix_to_pose(matrix: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """(position, wxyz quaternion) from 4x4 homogeneous transform(s)."""
    m = np.asarray(matrix, dtype=float)
    return m[..., :3, 3].copy(), matrix_to_quat(m[..., :3, :3])


def invert_transform(a_T_b: ArrayLike) -> np.ndarray:
    """b_T_a from a_T_b (4x4, broadcasting)."""
    m = np.asarray(a_T_b, dtype=float)
    rot_t = np.swapaxes(m[..., :3, :3], -1, -2)
    return rigid_matrix(rot_t, -np.einsum("...ij,...j->...i", rot_t, m[..., :3, 3]))


def invert_pose_arrays(pos: ArrayLike, quat: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """(positions, wxyz quaternions) of b_T_a for arrays of a_T_b's, vectorised (`Pose.inverse`'s values)."""
    inverse = invert_transform(pose_to_matrix(pos, quat))
    return inverse[..., :3, 3].copy(), matrix_to_quat(inverse[..., :3, :3])


def transform_points(a_T_b: ArrayLike, points_b: ArrayLike) -> np.ndarray:
    """Points given in frame b, expressed in frame a."""
    m = np.asarray(a_T_b, dtype=float)
    return np.asarray(points_b, dtype=float) @ m[:3, :3].T + m[:3, 3]


@dataclass(frozen=True)
class Pose:
    """One rigid transform `a_T_b`: position (m) and wxyz unit quaternion."""

    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)

    @staticmethod
    def from_arrays(pos: ArrayLike, quat: ArrayLike) -> Pose:
        """A Pose from array-likes; the quaternion is normalised to w >= 0."""
        q = quat_normalize(np.asarray(quat, dtype=float))
        return Pose(tuple(float(v) for v in np.asarray(pos, dtype=float)), tuple(float(v) for v in q))

    @staticmethod
    def from_matrix(matrix: ArrayLike) -> Pose:
        """A Pose from a 4x4 homogeneous transform."""
        pos, quat = matrix_to_pose(matrix)
        return Pose.from_arrays(pos, quat)

    @property
    def matrix(self) -> np.ndarray:
        """The 4x4 homogeneous transform (a fresh array: callers may change it)."""
        return self._matrix.copy()

    @functools.cached_property
    def _matrix(self) -> np.ndarray:
        # Computed once per pose: every trial composes the fixed WORLD_T_GRIPPER_REST with its candidate.
        return pose_to_matrix(np.array(self.pos), np.array(self.quat))

    def inverse(self) -> Pose:
        """b_T_a for this a_T_b."""
        return Pose.from_matrix(invert_transform(self.matrix))

    def __matmul__(self, other: Pose) -> Pose:
        """Composition: (a_T_b @ b_T_c) = a_T_c."""
        return Pose.from_matrix(self.matrix @ other.matrix)

    def to_dict(self) -> dict[str, list[float]]:
        """JSON form: {"pos": [x, y, z], "quat": [w, x, y, z]}."""
        return {"pos": list(self.pos), "quat": list(self.quat)}


def inverted(poses: Sequence[Pose]) -> list[Pose]:
    """Every pose's inverse in one vectorised pass (the values of each one's `inverse()`)."""
    if not poses:
        return []
    pos, quat = invert_pose_arrays([p.pos for p in poses], [p.quat for p in poses])
    return [Pose.from_arrays(p, q) for p, q in zip(pos, quat, strict=True)]
