"""Stored grasps: selecting and ranking them by load margin and robustness (core/vocabulary/grasp.py)."""

from __future__ import annotations

import pytest

from graspstudio.core.transforms import Pose
from graspstudio.core.vocabulary import Grasp, grasp_figure, select_grasps


def grasp(grasp_id: int, *, margin: float | None = None, robustness: float | None = None, score: float = 0.9):
    extra = {}
    if margin is not None:
        extra["load_margin_g"] = repr(margin)
    if robustness is not None:
        extra["robustness"] = repr(robustness)
    return Grasp(grasp_id, "validated", "outer", Pose((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)), score=score, extra=extra)


GRASPS = [grasp(0, margin=1.2, robustness=1.0), grasp(1, margin=6.5, robustness=0.75), grasp(2, margin=3.0), grasp(3)]


def test_a_grasps_figures_come_from_its_attributes():
    assert grasp_figure(GRASPS[1], "load_margin_g") == 6.5 and grasp_figure(GRASPS[1], "robustness") == 0.75
    assert grasp_figure(GRASPS[3], "load_margin_g") is None


def test_grasps_below_the_margin_or_robustness_asked_for_or_without_it_are_left_out():
    assert [g.id for g in select_grasps(GRASPS, min_load_margin_g=2.0)] == [1, 2]
    assert [g.id for g in select_grasps(GRASPS, min_robustness=0.8)] == [0]
    assert [g.id for g in select_grasps(GRASPS)] == [0, 1, 2, 3]


def test_grasps_rank_best_first_by_margin_or_robustness_those_without_last():
    assert [g.id for g in select_grasps(GRASPS, rank_by="margin")] == [1, 2, 0, 3]
    assert [g.id for g in select_grasps(GRASPS, rank_by="robustness")] == [0, 1, 2, 3]
    with pytest.raises(ValueError, match="rank_by"):
        select_grasps(GRASPS, rank_by="height")
