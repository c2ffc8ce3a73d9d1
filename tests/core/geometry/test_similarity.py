"""Grasp similarity S, coverage/precision and centering (docs/design.md §10), against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graspstudio.core.geometry.similarity import (
    GraspPoses,
    centering,
    closing_line_distance,
    compare_sets,
    flipped,
    pose_similarity,
    similarity,
    similarity_matrix,
)
from graspstudio.core.transforms import Pose, quat_from_axis_angle, quat_multiply

X, Y, Z = np.eye(3)


def turn(axis, degrees):
    return quat_from_axis_angle(np.asarray(axis, dtype=float), math.radians(degrees))


def random_grasps(n, seed):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    return GraspPoses(rng.uniform(-0.05, 0.05, size=(n, 3)), q / np.linalg.norm(q, axis=1, keepdims=True))


def test_identical_grasps_have_similarity_one():
    g = random_grasps(5, 0)
    assert np.allclose(np.diag(similarity_matrix(g, g)), 1.0)
    assert np.allclose(similarity(g.positions, g.quats, g.positions, g.quats, symmetric=False), 1.0)


def test_similarity_is_symmetric_in_its_arguments():
    a, b = random_grasps(7, 1), random_grasps(4, 2)
    for symmetric in (True, False):
        assert np.allclose(similarity_matrix(a, b, symmetric=symmetric), similarity_matrix(b, a, symmetric=symmetric).T)
        assert np.allclose(
            similarity(a.positions[:4], a.quats[:4], b.positions, b.quats, symmetric=symmetric),
            similarity(b.positions, b.quats, a.positions[:4], a.quats[:4], symmetric=symmetric),
        )


def test_a_grasp_and_its_180_degree_twin_about_the_approach_axis_are_the_same():
    g = random_grasps(6, 3)
    twin = GraspPoses(g.positions, quat_multiply(g.quats, turn(Z, 180.0)))
    assert np.allclose(np.diag(similarity_matrix(g, twin)), 1.0)
    assert np.allclose(flipped(g.quats), quat_multiply(g.quats, turn(Z, 180.0)))
    # Without the symmetry the twin is half a turn away: the orientation term is cos²(90°) = 0.
    assert np.allclose(np.diag(similarity_matrix(g, twin, symmetric=False)), 0.7)
    # A half turn about the closing axis is a different grasp (approach reversed).
    other = GraspPoses(g.positions, quat_multiply(g.quats, turn(X, 180.0)))
    assert np.allclose(np.diag(similarity_matrix(g, other)), 0.7)


@pytest.mark.parametrize("axis", [X, Y, Z])
def test_a_pair_4_cm_and_90_degrees_apart(axis):
    # 0.7·(1 − 0.04/0.08) + 0.3·cos²(45°) = 0.35 + 0.15; the 180° twin is also 90° away.
    a = Pose((0.01, 0.02, 0.03), tuple(turn([1, 2, 3], 40.0)))
    b = Pose((0.01, 0.02 + 0.04, 0.03), tuple(quat_multiply(np.array(a.quat), turn(axis, 90.0))))
    assert pose_similarity(a, b) == pytest.approx(0.5, abs=1e-12)
    assert pose_similarity(b, a) == pytest.approx(0.5, abs=1e-12)


def test_distance_is_capped_at_8_cm():
    a, b = Pose((0, 0, 0)), Pose((0.1, 0, 0))
    assert pose_similarity(a, b) == pytest.approx(0.3)
    assert pose_similarity(a, Pose((0.08, 0, 0))) == pytest.approx(0.3)
    assert pose_similarity(a, Pose((0.02, 0, 0))) == pytest.approx(0.7 * 0.75 + 0.3)


def test_coverage_and_precision_on_a_hand_made_set():
    truth = GraspPoses([[0, 0, 0], [0.1, 0, 0]], [[1, 0, 0, 0], [1, 0, 0, 0]], ids=[10, 11])
    # A' is 2 cm from A (same orientation); C is far away and upside down (approach reversed).
    system = GraspPoses([[0.02, 0, 0], [0, 0.5, 0]], [[1, 0, 0, 0], [0, 1, 0, 0]], ids=[0, 1])
    # S(A, A') = 0.7·0.75 + 0.3 = 0.825; S(B, A') = 0.7·0 + 0.3 = 0.3 (8 cm); S(·, C) = 0.
    result = compare_sets(truth, system)
    assert np.allclose(result.matrix, [[0.825, 0.0], [0.3, 0.0]])
    assert result.coverage == pytest.approx((0.825 + 0.3) / 2)
    assert result.precision == pytest.approx((0.825 + 0.0) / 2)
    assert [(m.truth_id, m.system_id) for m in result.matches] == [(10, 0), (11, 0)]
    assert result.matches[0].distance_m == pytest.approx(0.02)
    assert result.matches[0].angle_rad == pytest.approx(0.0, abs=1e-6)


def test_an_empty_system_covers_nothing():
    truth = random_grasps(3, 4)
    result = compare_sets(truth, GraspPoses(np.zeros((0, 3)), np.zeros((0, 4))))
    assert result.coverage == 0.0 and result.precision is None
    with pytest.raises(ValueError):
        compare_sets(GraspPoses(np.zeros((0, 3)), np.zeros((0, 4))), truth)


def test_centering_is_zero_through_the_centre_of_mass_and_the_offset_when_shifted():
    com = np.array([0.01, -0.02, 0.005])
    tilted = turn([1, 1, 0], 35.0)
    x_axis = GraspPoses([com], [tilted]).closing_axes[0]
    normal = np.cross(x_axis, GraspPoses([com], [tilted]).approach_axes[0])  # ⟂ to the closing axis
    grasps = GraspPoses(
        [com, com + 0.03 * x_axis, com + 0.007 * normal, com + 0.007 * normal + 0.02 * x_axis],
        [tilted] * 4,
    )
    d = closing_line_distance(grasps, com)
    assert d[0] == pytest.approx(0.0, abs=1e-12)
    assert d[1] == pytest.approx(0.0, abs=1e-12)  # slid along its own closing line: still centred
    assert d[2] == pytest.approx(0.007, abs=1e-12)
    assert d[3] == pytest.approx(0.007, abs=1e-12)
    c = centering(grasps, com, size_m=0.07)
    assert c.distances_mm[2] == pytest.approx(7.0)
    assert c.relative[2] == pytest.approx(0.1)
    stats = c.stats()
    assert stats["count"] == 4 and stats["mean_mm"] == pytest.approx(3.5) and stats["max_mm"] == pytest.approx(7.0)


def test_centering_of_a_grasp_closing_along_the_object_z_axis():
    # Closing axis = object z: the distance is the offset in x/y only.
    quat = turn(Y, -90.0)  # g_ref +x -> object +z
    g = GraspPoses([[0.003, 0.004, 0.05]], [quat])
    assert np.allclose(g.closing_axes[0], Z)
    assert closing_line_distance(g, np.zeros(3))[0] == pytest.approx(0.005)


def test_most_similar_ranks_by_s_and_leaves_the_grasp_itself_out():
    from graspstudio.core.geometry.similarity import GraspPoses, most_similar, similarity

    rng = np.random.default_rng(3)
    grasps = GraspPoses(rng.normal(scale=0.03, size=(50, 3)), rng.normal(size=(50, 4)))
    top = most_similar(grasps, 7, 5)
    s = similarity(grasps.positions[7], grasps.quats[7], grasps.positions, grasps.quats)
    others = np.delete(np.arange(50), 7)
    expected = others[np.argsort(-s[others], kind="stable")][:5]
    assert list(top) == list(expected) and 7 not in top
    assert len(most_similar(grasps, 0, 500)) == 49 and len(most_similar(grasps, 0, 0)) == 0


def test_best_similarity_is_the_column_maximum_and_zero_without_truth():
    from graspstudio.core.geometry.similarity import GraspPoses, best_similarity, similarity_matrix

    rng = np.random.default_rng(4)
    truth = GraspPoses(rng.normal(scale=0.03, size=(3, 3)), rng.normal(size=(3, 4)))
    system = GraspPoses(rng.normal(scale=0.03, size=(8, 3)), rng.normal(size=(8, 4)))
    assert np.allclose(best_similarity(truth, system), similarity_matrix(truth, system).max(axis=0))
    empty = GraspPoses(np.zeros((0, 3)), np.zeros((0, 4)))
    assert np.array_equal(best_similarity(empty, system), np.zeros(8))
