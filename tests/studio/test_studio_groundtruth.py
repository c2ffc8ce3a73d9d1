"""graspstudio.studio.groundtruth: manual grasps with add, delete, undo; saved as a valid grasps.xml (kind manual)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import bar_candidate

from graspstudio.core.config import Config
from graspstudio.core.formats.grasp_file import read_grasps
from graspstudio.studio.groundtruth import GroundTruth


def test_add_delete_undo():
    gt = GroundTruth()
    assert not gt.can_undo and not gt.undo()
    a = gt.add(bar_candidate([0, 0, -0.015]).gripper_T_object, opening_m=0.02, score=0.9)
    gt.add(bar_candidate([0.01, 0, -0.015]).gripper_T_object, mode="inner")
    assert len(gt) == 2 and a.kind == "manual"
    gt.delete(0)
    assert len(gt) == 1 and gt.grasps[0].mode == "inner"
    assert gt.undo() and len(gt) == 2 and gt.grasps[0].score == 0.9
    assert gt.undo() and len(gt) == 1
    gt.clear()
    assert len(gt) == 0 and gt.undo() and len(gt) == 1
    with pytest.raises(IndexError):
        gt.delete(5)


def test_save_and_load_round_trip(tmp_path, bar_object):
    gt = GroundTruth()
    poses = [bar_candidate([0.001 * i, 0, -0.015], yaw_deg=5 * i).gripper_T_object for i in range(3)]
    for pose in poses:
        gt.add(pose, opening_m=0.021)
    gt.delete(1)
    path = gt.save(tmp_path / "ground_truth.xml", prepared=bar_object, gripper_name="parallel_jaw", config=Config())
    grasp_set = read_grasps(path)
    assert [g.id for g in grasp_set.grasps] == [0, 1]
    assert all(g.kind == "manual" for g in grasp_set.grasps)
    assert np.allclose(grasp_set.grasps[1].gripper_T_object.matrix, poses[2].matrix)
    assert grasp_set.object_sha256 == bar_object.sha256
    other = GroundTruth()
    assert other.load(path) == 2 and other.can_undo
    other.undo()
    assert len(other) == 0
