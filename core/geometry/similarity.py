"""Similarity of grasps and of grasp sets (docs/design.md §10), and grasp centering.

All poses here are **object_T_gripper**: the g_ref frame (TCP, +z approach, +x closing axis) in
object coordinates, i.e. what a robot commands and what isaac_grasp / MultiGripperGrasp store.

Similarity of two grasps a, b (d = ‖p_a − p_b‖ in metres, q wxyz unit quaternions):

    S = 0.7 · (1 − min(d, 0.08) / 0.08) + 0.3 · (1 − (1 − ⟨q_a, q_b⟩²))

For a symmetric two-finger gripper the grasp b and its twin turned 180° about its own approach
axis (g_ref +z) are the same grasp, so the better of the two counts. S is symmetric in a and b,
1 for identical grasps and 0 for grasps 8 cm or more apart whose orientations differ by a half turn
(⟨q_a, q_b⟩ = 0); the term 1 − (1 − ⟨q_a, q_b⟩²) is ⟨q_a, q_b⟩² = cos²(θ/2) for a turn of θ.

Over sets (ground truth G, system grasps H):
coverage = mean over g ∈ G of max over h ∈ H of S(g, h) (are the hand-made grasps found?);
precision = mean over h ∈ H of max over g ∈ G of S(g, h) (are the found grasps like hand-made ones?).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from graspstudio.core.transforms import Pose, quat_multiply, quat_normalize

POSITION_WEIGHT = 0.7
ORIENTATION_WEIGHT = 0.3
DISTANCE_CAP_M = 0.08
FLIP_ABOUT_APPROACH = np.array([0.0, 0.0, 0.0, 1.0])
"""wxyz quaternion of a 180° turn about g_ref +z (the approach axis)."""


@dataclass(frozen=True, eq=False)
class GraspPoses:
    """A set of grasps as arrays: object_T_gripper positions (n, 3) in m and wxyz quaternions (n, 4)."""

    positions: np.ndarray
    quats: np.ndarray
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    """Grasp ids, for reports (default 0..n-1)."""

    def __post_init__(self) -> None:
        positions = np.asarray(self.positions, dtype=float).reshape(-1, 3)
        quats = (
            quat_normalize(np.asarray(self.quats, dtype=float).reshape(-1, 4)) if len(self.quats) else np.zeros((0, 4))
        )
        if len(positions) != len(quats):
            raise ValueError(f"{len(positions)} positions but {len(quats)} quaternions")
        ids = np.asarray(self.ids, dtype=int).reshape(-1)
        if len(ids) == 0:
            ids = np.arange(len(positions))
        if len(ids) != len(positions):
            raise ValueError(f"{len(ids)} ids for {len(positions)} grasps")
        object.__setattr__(self, "positions", positions)
        object.__setattr__(self, "quats", quats)
        object.__setattr__(self, "ids", ids)

    def __len__(self) -> int:
        return len(self.positions)

    @staticmethod
    def from_poses(object_T_gripper: Iterable[Pose], ids: Sequence[int] | None = None) -> "GraspPoses":
        """From Pose objects (each object_T_gripper)."""
        poses = list(object_T_gripper)
        return GraspPoses(
            np.array([p.pos for p in poses], dtype=float).reshape(-1, 3),
            np.array([p.quat for p in poses], dtype=float).reshape(-1, 4),
            np.asarray([] if ids is None else list(ids), dtype=int),
        )

    @property
    def closing_axes(self) -> np.ndarray:
        """(n, 3) unit closing axes (g_ref +x) in object coordinates."""
        return _rotate(self.quats, np.array([1.0, 0.0, 0.0]))

    @property
    def approach_axes(self) -> np.ndarray:
        """(n, 3) unit approach axes (g_ref +z) in object coordinates."""
        return _rotate(self.quats, np.array([0.0, 0.0, 1.0]))


def _rotate(quats: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """Rotate one vector by each wxyz quaternion (n, 4) -> (n, 3)."""
    if len(quats) == 0:
        return np.zeros((0, 3))
    return Rotation.from_quat(quats, scalar_first=True).apply(vector)


def flipped(quats: np.ndarray) -> np.ndarray:
    """The orientation(s) turned 180° about their own approach axis (g_ref +z): q ⊗ (0, 0, 0, 1)."""
    return quat_multiply(np.asarray(quats, dtype=float), FLIP_ABOUT_APPROACH)


def _orientation_term(qa: np.ndarray, qb: np.ndarray, symmetric: bool) -> np.ndarray:
    """⟨q_a, q_b⟩² (the better of q_b and its flipped twin when symmetric), broadcasting over leading axes."""
    dot = np.sum(qa * qb, axis=-1) ** 2
    if symmetric:
        dot = np.maximum(dot, np.sum(qa * flipped(qb), axis=-1) ** 2)
    return np.clip(dot, 0.0, 1.0)


def similarity(
    pos_a: np.ndarray, quat_a: np.ndarray, pos_b: np.ndarray, quat_b: np.ndarray, *, symmetric: bool = True
) -> np.ndarray:
    """S of grasp(s) a and b (object_T_gripper positions in m, wxyz quaternions), broadcasting."""
    pos_a, pos_b = np.asarray(pos_a, dtype=float), np.asarray(pos_b, dtype=float)
    qa, qb = quat_normalize(np.asarray(quat_a, dtype=float)), quat_normalize(np.asarray(quat_b, dtype=float))
    d = np.linalg.norm(pos_a - pos_b, axis=-1)
    return POSITION_WEIGHT * (1.0 - np.minimum(d, DISTANCE_CAP_M) / DISTANCE_CAP_M) + ORIENTATION_WEIGHT * (
        1.0 - (1.0 - _orientation_term(qa, qb, symmetric))
    )


def pose_similarity(a: Pose, b: Pose, *, symmetric: bool = True) -> float:
    """S of two object_T_gripper poses."""
    return float(similarity(np.array(a.pos), np.array(a.quat), np.array(b.pos), np.array(b.quat), symmetric=symmetric))


def similarity_matrix(a: GraspPoses, b: GraspPoses, *, symmetric: bool = True) -> np.ndarray:
    """(len(a), len(b)) matrix of S between every grasp of a and every grasp of b."""
    if len(a) == 0 or len(b) == 0:
        return np.zeros((len(a), len(b)))
    d = np.linalg.norm(a.positions[:, None, :] - b.positions[None, :, :], axis=-1)
    dot = (a.quats @ b.quats.T) ** 2
    if symmetric:
        dot = np.maximum(dot, (a.quats @ flipped(b.quats).T) ** 2)
    rot = np.clip(dot, 0.0, 1.0)
    return POSITION_WEIGHT * (1.0 - np.minimum(d, DISTANCE_CAP_M) / DISTANCE_CAP_M) + ORIENTATION_WEIGHT * rot


def best_similarity(truth: GraspPoses, system: GraspPoses, *, symmetric: bool = True) -> np.ndarray:
    """(len(system),) the best S of each system grasp against the ground truth (zeros when it is empty)."""
    if len(truth) == 0:
        return np.zeros(len(system))
    return similarity_matrix(truth, system, symmetric=symmetric).max(axis=0)


def most_similar(grasps: GraspPoses, index: int, count: int, *, symmetric: bool = True) -> np.ndarray:
    """Indices of the `count` grasps most similar (S) to grasp `index`, itself excluded, best first."""
    if not 0 <= index < len(grasps):
        raise IndexError(f"no grasp {index} (there are {len(grasps)})")
    s = similarity(grasps.positions[index], grasps.quats[index], grasps.positions, grasps.quats, symmetric=symmetric)
    s[index] = -np.inf
    count = max(0, min(int(count), len(grasps) - 1))
    if count == 0:
        return np.zeros(0, dtype=np.int64)
    top = np.argpartition(-s, count - 1)[:count]
    return top[np.argsort(-s[top], kind="stable")].astype(np.int64)


def orientation_distance_rad(a: GraspPoses, b: GraspPoses, *, symmetric: bool = True) -> np.ndarray:
    """(len(a), len(b)) angles between orientations (rad), the smaller of b and its twin when symmetric."""
    dot = np.abs(a.quats @ b.quats.T)
    if symmetric:
        dot = np.maximum(dot, np.abs(a.quats @ flipped(b.quats).T))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


@dataclass(frozen=True, eq=False)
class BestMatch:
    """The best system grasp for one ground-truth grasp."""

    truth_id: int
    system_id: int | None
    similarity: float
    distance_m: float | None
    angle_rad: float | None


@dataclass(frozen=True, eq=False)
class SetSimilarity:
    """Coverage and precision of a system's grasps against ground truth, and the matrix behind them."""

    coverage: float
    """Mean over ground-truth grasps of the best S among the system's grasps (0 when the system has none)."""
    precision: float | None
    """Mean over the system's grasps of the best S among the ground truth (None when the system has none)."""
    matrix: np.ndarray
    """(n_truth, n_system) S."""
    best_for_truth: np.ndarray
    """(n_truth,) best S per ground-truth grasp (the samples of coverage)."""
    best_for_system: np.ndarray
    """(n_system,) best S per system grasp (the samples of precision)."""
    matches: tuple[BestMatch, ...]
    """Per ground-truth grasp, its best-matching system grasp."""
    symmetric: bool = True


def compare_sets(truth: GraspPoses, system: GraspPoses, *, symmetric: bool = True) -> SetSimilarity:
    """Coverage, precision and best-matching pairs of `system` against `truth` (ValueError if truth is empty)."""
    if len(truth) == 0:
        raise ValueError("the ground truth has no grasps")
    matrix = similarity_matrix(truth, system, symmetric=symmetric)
    if len(system) == 0:
        best_truth = np.zeros(len(truth))
        matches = tuple(BestMatch(int(t), None, 0.0, None, None) for t in truth.ids)
        return SetSimilarity(0.0, None, matrix, best_truth, np.zeros(0), matches, symmetric)
    best_truth = matrix.max(axis=1)
    best_system = matrix.max(axis=0)
    arg = matrix.argmax(axis=1)
    angles = orientation_distance_rad(truth, system, symmetric=symmetric)
    matches = tuple(
        BestMatch(
            truth_id=int(truth.ids[i]),
            system_id=int(system.ids[j]),
            similarity=float(best_truth[i]),
            distance_m=float(np.linalg.norm(truth.positions[i] - system.positions[j])),
            angle_rad=float(angles[i, j]),
        )
        for i, j in enumerate(arg)
    )
    return SetSimilarity(
        coverage=float(best_truth.mean()),
        precision=float(best_system.mean()),
        matrix=matrix,
        best_for_truth=best_truth,
        best_for_system=best_system,
        matches=matches,
        symmetric=symmetric,
    )


# ----------------------------------------------------------------------------------------- centering


def closing_line_distance(grasps: GraspPoses, point: np.ndarray) -> np.ndarray:
    """(n,) distance (m) from `point` (object coordinates) to each grasp's closing line.

    The closing line passes through the TCP (g_ref origin) along the closing axis (g_ref +x).
    """
    if len(grasps) == 0:
        return np.zeros(0)
    offset = np.asarray(point, dtype=float).reshape(1, 3) - grasps.positions
    axis = grasps.closing_axes
    along = np.sum(offset * axis, axis=1, keepdims=True)
    return np.linalg.norm(offset - along * axis, axis=1)


@dataclass(frozen=True, eq=False)
class Centering:
    """How far validated grasps' closing lines pass from the centre of mass."""

    distances_m: np.ndarray
    size_m: float
    """The object's size (largest bounding-box extent), the unit of the relative values."""

    @property
    def distances_mm(self) -> np.ndarray:
        """Distances in mm."""
        return self.distances_m * 1000.0

    @property
    def relative(self) -> np.ndarray:
        """Distances as a fraction of the object's size."""
        return self.distances_m / self.size_m if self.size_m > 0 else np.full_like(self.distances_m, np.nan)

    def stats(self) -> dict[str, float | int | None]:
        """count, mean/median/p90/max in mm and mean/median relative to size (None when there are no grasps)."""
        n = len(self.distances_m)
        if n == 0:
            return {
                "count": 0,
                "mean_mm": None,
                "median_mm": None,
                "p90_mm": None,
                "max_mm": None,
                "mean_relative": None,
                "median_relative": None,
            }
        mm, rel = self.distances_mm, self.relative
        return {
            "count": n,
            "mean_mm": float(mm.mean()),
            "median_mm": float(np.median(mm)),
            "p90_mm": float(np.percentile(mm, 90)),
            "max_mm": float(mm.max()),
            "mean_relative": float(rel.mean()),
            "median_relative": float(np.median(rel)),
        }


def centering(grasps: GraspPoses, com_m: np.ndarray, size_m: float) -> Centering:
    """Centering of each grasp: distance from the centre of mass to its closing line, and the object size."""
    return Centering(closing_line_distance(grasps, com_m), float(size_m))
