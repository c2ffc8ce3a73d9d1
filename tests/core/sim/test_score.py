"""The score arithmetic of docs/design.md §6."""

from __future__ import annotations

import numpy as np
import pytest

from graspstudio.core.config import ScoreConfig
from graspstudio.core.sim.score import classify, score_motion
from graspstudio.core.transforms import quat_from_axis_angle
from graspstudio.core.vocabulary import Outcome

DT = 0.02


def _records(n: int, *, slip_m: float = 0.0, turn_rad: float = 0.0):
    s = np.linspace(0.0, 1.0, n)
    times = np.arange(n) * DT
    positions = np.stack([s * slip_m, np.zeros(n), np.zeros(n)], axis=1)
    quats = quat_from_axis_angle(np.tile([0.0, 0.0, 1.0], (n, 1)), s * turn_rad)
    return times, positions, quats


def test_still_object_scores_one():
    motion = score_motion(*_records(100), ScoreConfig())
    assert motion.score == pytest.approx(1.0)


def test_25_degree_turn_over_2_3_s_is_not_good():
    times, positions, quats = _records(116, turn_rad=np.radians(25))  # 115 intervals x 20 ms = 2.3 s
    motion = score_motion(times, positions, quats, ScoreConfig())
    assert motion.angular_speed_rad_s == pytest.approx(0.19, abs=0.005)
    assert motion.score < ScoreConfig().tau_good


def test_1_cm_slip_gives_about_4_mm_per_s():
    times, positions, quats = _records(116, slip_m=0.01)
    motion = score_motion(times, positions, quats, ScoreConfig())
    assert motion.speed_m_s == pytest.approx(0.0043, abs=0.0002)
    assert motion.translation_score == pytest.approx(1 - 0.0043 / 0.01, abs=0.02)


def test_weights_combine_translation_and_rotation():
    config = ScoreConfig(weight_translation=0.25)
    times, positions, quats = _records(51, slip_m=0.005 * 1.0)  # v = 0.005 m/s -> S_t = 0.5
    motion = score_motion(times, positions, quats, config)
    assert motion.score == pytest.approx(0.25 * motion.translation_score + 0.75 * motion.rotation_score)


def test_classification_thresholds():
    config = ScoreConfig()
    still = score_motion(*_records(50), config)
    turned = score_motion(*_records(116, turn_rad=np.radians(25)), config)
    assert classify(still, still, config) == Outcome.GOOD
    assert classify(turned, still, config) == Outcome.DISCOVERY
    assert classify(turned, turned, config) == Outcome.BAD


def test_fewer_than_two_records_score_zero():
    assert score_motion(np.zeros(1), np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]), ScoreConfig()).score == 0.0
