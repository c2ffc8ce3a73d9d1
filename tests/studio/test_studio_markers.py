"""graspstudio.studio.markers: the candidate set as arrays, outcome colours, filters (vectorised)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import bar_candidate

from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Candidate, TrialResult
from graspstudio.studio.markers import (
    CATEGORIES,
    COLOURS,
    FAILURES,
    NOT_VALIDATED,
    CandidateSet,
    Filter,
    category_code,
)


def _result(cid: int, outcome: str, score: float = 0.0) -> TrialResult:
    return TrialResult(candidate_id=cid, mode="outer", outcome=outcome, reason="", score=score)


def _set() -> CandidateSet:
    candidates = [bar_candidate([0.001 * i, 0.0, -0.015], id=10 + i) for i in range(5)]
    candidates.append(
        Candidate(id=99, mode="inner", gripper_T_object=Pose.from_arrays([0, 0, 0.01], [1, 0, 0, 0]), opening_m=0.02)
    )
    return CandidateSet.build(candidates, [_result(10, "good", 0.95), _result(11, "bad", 0.5), _result(12, "fall")])


def test_build_positions_are_object_T_gripper():
    cs = _set()
    assert len(cs) == 6 and cs.row_of_id[99] == 5
    for row, candidate in enumerate(cs.candidates):
        expected = candidate.object_T_gripper
        assert np.allclose(cs.positions[row], expected.pos)
        assert np.allclose(Pose.from_arrays(cs.positions[row], cs.wxyzs[row]).matrix, expected.matrix, atol=1e-12)
    assert list(cs.inner) == [False] * 5 + [True]


def test_outcome_colours_and_counts():
    cs = _set()
    colours = cs.colours()
    assert tuple(colours[0]) == COLOURS["good"] and tuple(colours[1]) == COLOURS["bad"]
    assert tuple(colours[2]) == COLOURS["fall"] and tuple(colours[3]) == COLOURS[NOT_VALIDATED]
    assert COLOURS["collision"] == COLOURS["no_contact"]  # both purple
    counts = cs.counts()
    assert counts == {**{name: 0 for name in CATEGORIES}, "good": 1, "bad": 1, "fall": 1, NOT_VALIDATED: 3}
    assert "not_validated" not in cs.outcome_counts()
    assert category_code(None) == category_code("nonsense") == 0


def test_failures_are_the_validated_candidates_that_do_not_hold():
    cs = _set()  # good, bad, fall, then three not validated
    assert list(cs.failed()) == [False, True, True, False, False, False]
    assert list(cs.failed(np.array([2, 0]))) == [True, False]
    assert set(FAILURES) == {"bad", "fall", "collision", "no_contact", "unstable", "squeezed_out"}


def test_robustness_colours_run_from_red_to_green_and_grey_when_unknown():
    candidates = [bar_candidate([0.001 * i, 0.0, -0.015], id=i) for i in range(3)]
    cs = CandidateSet.build(candidates, [_result(0, "good", 0.95), _result(1, "good", 0.9)], {0: 1.0, 1: 0.0, 7: 0.5})
    colours = cs.colours(by="robustness")
    assert tuple(colours[0]) == COLOURS["good"]  # robustness 1: green
    assert tuple(colours[1]) == COLOURS["fall"]  # robustness 0: red
    assert tuple(colours[2]) == COLOURS[NOT_VALIDATED]  # not measured: grey
    assert np.isnan(cs.robustness[2])
    assert tuple(cs.colours(by="outcome")[1]) == COLOURS["good"]


def test_filters_by_outcome_mode_and_score():
    cs = _set()
    assert list(cs.rows(Filter())) == list(range(6))
    assert list(cs.rows(Filter(outcomes=frozenset({"good", "bad"})))) == [0, 1]
    assert list(cs.rows(Filter(mode="inner"))) == [5]
    assert list(cs.rows(Filter(mode="outer", outcomes=frozenset({NOT_VALIDATED})))) == [3, 4]
    assert list(cs.rows(Filter(min_score=0.6))) == [0]  # no score yet: hidden above 0
    with pytest.raises(ValueError):
        Filter(outcomes=frozenset({"great"}))
    with pytest.raises(ValueError):
        Filter(mode="sideways")


def test_results_arrive_and_clear():
    cs = _set()
    assert cs.set_result(_result(99, "collision")) == 5
    assert cs.set_result(_result(12345, "good")) is None
    assert cs.counts()["collision"] == 1
    cs.clear_results()
    assert cs.counts()[NOT_VALIDATED] == 6 and np.isnan(cs.scores).all()


def test_instance_scales_follow_the_opening():
    cs = _set()
    scales = cs.instance_scales(np.array([0, 5]), 0.085)
    assert scales[0].tolist() == [1.0, 1.0, 1.0]  # no opening known: the reference
    assert scales[1][0] == pytest.approx(0.02 / 0.085) and scales[1][1] == 1.0


def test_ten_thousand_markers_build_and_filter():
    rng = np.random.default_rng(0)
    poses = [Pose.from_arrays(rng.normal(size=3) * 0.05, rng.normal(size=4)) for _ in range(10_000)]
    candidates = [Candidate(id=i, mode="outer", gripper_T_object=p, opening_m=0.03) for i, p in enumerate(poses)]
    cs = CandidateSet.build(candidates)
    for i in range(0, 10_000, 3):
        cs.set_result(_result(i, "good", 0.9))
    rows = cs.rows(Filter(outcomes=frozenset({"good"}), min_score=0.5))
    colours, scales = cs.colours(rows), cs.instance_scales(rows, 0.085)
    assert len(rows) == 3334 and colours.shape == (3334, 3) and scales.shape == (3334, 3)
